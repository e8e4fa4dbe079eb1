"""
Benchmark the offline stepping engine against scipy.signal.dlsim on the same discrete system.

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

from vt_dynamics.model.engine import DiscreteForceModel  # noqa: E402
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
