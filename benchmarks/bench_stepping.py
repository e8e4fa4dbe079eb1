"""
Benchmark the offline stepping engine against scipy.signal.dlsim on the same discrete system.

Also the cost of the internal substeps (issue 12): the live path (``push_sample``, one ORE
sample at a time, 250 km/h, 0.25 m, as the node) and the bulk call (``push`` of a whole run,
as ``process``; the same bits)
per output step at 1 kHz with the default substeps against substeps 1, interleaved in the same
run; the live ratio projects the node's CPU from the last bench_lossless figure.

A 100 km route at 300 km/h stepped at 1 kHz is 1.2 million steps with four outputs. Both run in
this one process on the same Tustin-discretised 32-state model and the same input; the figure
of merit is the ratio of their step rates (absolute times drift on a shared machine). dlsim is
timed on a slice and its per-step cost scaled, because it is a Python loop over steps whose cost
per step does not depend on the length. The results are checked to agree to 1e-9 relative.

Usage: python benchmarks/bench_stepping.py [--steps N] [--dlsim-steps N] [--json PATH]
"""

import argparse
import json
import os
import sys
import time

# Both paths single-threaded, as the package sets it when imported first, before numpy loads:
# with numpy first, OpenBLAS starts one thread per core, which slows the engine's small block
# products by half on 2 cores (measured) and would make the ratio depend on import order.
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
import numpy as np  # noqa: E402 - after the thread setting
from scipy.signal import dlsim  # noqa: E402

from vt_dynamics.engine import DEFAULT_SUBSTEPS, DiscreteForceModel, StreamingEngine  # noqa: E402
from vt_dynamics.model.irregularity import synthesise_ore_profile  # noqa: E402
from vt_dynamics.model.parameters import VehicleTrackParameters  # noqa: E402


def best_of(repeats, function):
    """Return the smallest wall time of ``repeats`` runs of ``function`` [s] and its result."""
    best, result = None, None
    for _ in range(repeats):
        started = time.perf_counter()
        result = function()
        elapsed = time.perf_counter() - started
        best = elapsed if best is None else min(best, elapsed)
    return best, result


#: The node's CPU at real time with substeps 1 (bench_lossless, 2026-12-15 23:03 UTC) [%].
NODE_CPU_SUBSTEPS_1_PERCENT = 12.7
#: The issue's budget for the node's CPU at real time [%].
NODE_CPU_BUDGET_PERCENT = 15.0


def substep_costs(length_m=2000.0, repeats=3):
    """
    Return {substeps: (live us per output step, batch us per output step)}, best of repeats.

    ORE low, 250 km/h, 0.25 m spacing (the source's defaults), 1 kHz of output; the first 200
    samples (the start) are fed before the clock starts.
    """
    params = VehicleTrackParameters()
    speed = 250.0 / 3.6
    chainage, z_up = synthesise_ore_profile(length_m, seed=1).sample_uniform(0.25, length_m)
    stamps = np.round(chainage / speed * 1e9).astype(np.int64)
    samples = list(zip(stamps.tolist(), chainage.tolist(), z_up.tolist()))
    best = {}
    for _ in range(repeats):
        for substeps in (1, DEFAULT_SUBSTEPS):  # interleaved: the same load for both
            engine = StreamingEngine(params, substeps=substeps)
            for sample in samples[:200]:
                engine.push_sample(*sample)
            before = engine.output_count
            started = time.perf_counter()
            for sample in samples[200:]:
                engine.push_sample(*sample)
            live = (time.perf_counter() - started) / (engine.output_count - before) * 1e6
            engine = StreamingEngine(params, substeps=substeps)
            started = time.perf_counter()
            steps = engine.push(stamps, chainage, z_up).stamps_ns.size
            batch = (time.perf_counter() - started) / steps * 1e6
            old = best.get(substeps, (np.inf, np.inf))
            best[substeps] = (min(old[0], live), min(old[1], batch))
    return best


def main():
    """Run the benchmark and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--steps', type=int, default=1_200_000,
                        help='steps of the engine run (default: 100 km at 300 km/h, 1 kHz)')
    parser.add_argument('--dlsim-steps', type=int, default=100_000,
                        help='steps of the dlsim slice')
    parser.add_argument('--json', metavar='PATH', help='also write the figures as JSON')
    args = parser.parse_args()

    params = VehicleTrackParameters()
    model = DiscreteForceModel(params, 1e-3)
    discrete = model.discrete
    rng = np.random.default_rng(0)
    eta = rng.standard_normal((args.steps, 4)) * 1e-3

    def engine_run():
        model.reset()
        return model.run(eta)

    engine_s, engine_forces = best_of(3, engine_run)
    system = (discrete.a, discrete.b, discrete.c, discrete.d, discrete.dt_s)
    slice_steps = min(args.dlsim_steps, args.steps)
    dlsim_s, (_, dlsim_forces, _) = best_of(1, lambda: dlsim(system, eta[:slice_steps]))
    agreement = float(np.max(np.abs(engine_forces[:slice_steps] - dlsim_forces))
                      / np.max(np.abs(dlsim_forces)))

    # The arithmetic the dense state update needs: (32 + 4) x 36 multiply-adds per step.
    n_states = model.n_states
    dense_macs = (n_states + 4) * (n_states + 4)
    engine_rate = args.steps / engine_s
    dlsim_rate = slice_steps / dlsim_s
    # A floor for the arithmetic: one BLAS matrix product of the same size, per step.
    stacked = np.block([[discrete.c, discrete.d], [discrete.a, discrete.b]])
    joint = rng.standard_normal((args.steps, n_states + 4))
    gemm_s, _ = best_of(3, lambda: joint @ stacked.T)
    figures = {
        'steps': args.steps,
        'engine_s': engine_s,
        'engine_steps_per_s': engine_rate,
        'dlsim_steps_per_s': dlsim_rate,
        'ratio_vs_dlsim': engine_rate / dlsim_rate,
        'dlsim_estimated_s_for_all_steps': args.steps / dlsim_rate,
        'dense_gemm_floor_s': gemm_s,
        'engine_vs_gemm_floor': engine_s / gemm_s,
        'dense_macs_per_step': dense_macs,
        'max_relative_difference_vs_dlsim': agreement,
    }
    print(f'stepping {args.steps} steps (4 inputs, 4 outputs, {n_states} states, Tustin 1 kHz)')
    print(f'  engine (block-lifted)   {engine_s:8.3f} s   {engine_rate / 1e6:8.2f} M steps/s')
    print(f'  scipy.signal.dlsim      {args.steps / dlsim_rate:8.3f} s   '
          f'{dlsim_rate / 1e6:8.3f} M steps/s  (timed on {slice_steps} steps)')
    print(f'  ratio engine / dlsim    {engine_rate / dlsim_rate:8.1f} x   (target >= 50 x)')
    print(f'  dense GEMM floor        {gemm_s:8.3f} s   (one ({n_states + 4} x '
          f'{n_states + 4}) product per step as a single BLAS call: the arithmetic alone, '
          'without the recursion)')
    print(f'  engine / GEMM floor     {engine_s / gemm_s:8.2f} x')
    print(f'  agreement with dlsim    {agreement:.2e} (relative, max over the slice)')
    costs = substep_costs()
    live_1, batch_1 = costs[1]
    live_s, batch_s = costs[DEFAULT_SUBSTEPS]
    # The node steps 1000 output steps per second of real time: the extra cost in % of a core.
    projected = NODE_CPU_SUBSTEPS_1_PERCENT + (live_s - live_1) * 1000.0 / 1e6 * 100.0
    figures.update({'substeps_default': DEFAULT_SUBSTEPS, 'live_us_per_step_substeps_1': live_1,
                    'live_us_per_step_default': live_s, 'batch_us_per_step_substeps_1': batch_1,
                    'batch_us_per_step_default': batch_s,
                    'projected_node_cpu_percent': projected})
    print(f'substeps {DEFAULT_SUBSTEPS} (default) against 1, per output step at 1 kHz '
          '(ORE, 250 km/h, 0.25 m):')
    print(f'  live push_sample        {live_1:8.2f} us -> {live_s:8.2f} us   '
          f'({live_s / live_1:.2f} x)')
    print(f'  batch push              {batch_1:8.2f} us -> {batch_s:8.2f} us   '
          f'({batch_s / batch_1:.2f} x)')
    print(f'  node CPU projected      {NODE_CPU_SUBSTEPS_1_PERCENT:.1f} % -> {projected:.1f} % '
          f'of a core (bench_lossless with substeps 1 + the live difference x 1000 steps/s; '
          f'budget {NODE_CPU_BUDGET_PERCENT:g} %)')
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as stream:
            json.dump(figures, stream, indent=2)
    if agreement > 1e-9:
        raise SystemExit(f'error: engine and dlsim differ by {agreement:.2e} relative')


if __name__ == '__main__':
    import results  # noqa: I100 (benchmarks/results.py, next to this script)
    sys.exit(results.run_and_record(
        'bench_stepping',
        'Offline stepping: the block-lifted engine against scipy.signal.dlsim', main))
