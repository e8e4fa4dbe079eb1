"""
What the carbody accelerations add to the live node's and the monitor's CPU, as ratios.

In one process, against baselines measured in the same run (no DDS; the machine is shared):

- the engine's live path (``push_sample``, the node's call) with the three acceleration rows
  against the same engine with the four force rows only (the model before the accelerations);
- per input sample, what the node adds when the monitor takes ``carbody/acceleration/batch``:
  encoding that batch, against encoding the force batch it already sends (one DDS publish
  each: the publish of the acceleration batch costs what the force batch's does);
- per step, the AccelStamped template encodes of the three per-point topics (published only
  to a matched reader: a tool, a recorder);
- the monitor's ride comfort: decoding the batch per message, the window update, and the
  Welch evaluation of a 20 s window per spectrum period.

The node's extra CPU at real time is estimated from these per-sample costs at the input rate
(250 km/h, 0.25 m spacing: 278 samples/s) plus one publish per sample, taken as the force
batch's; it is an estimate, not a measurement of the running node (``bench_lossless``).

Usage: python benchmarks/bench_accelerations.py [--samples N] [--publish-us US] [--json PATH]
"""

import argparse
import json
import os
import sys
import time

os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')  # as the package sets it (bench_stepping)
import numpy as np  # noqa: E402 - after the thread setting

from vt_dynamics.analysis.live_comfort import ComfortWindow  # noqa: E402
from vt_dynamics.engine import force_model  # noqa: E402
from vt_dynamics.engine import StreamingEngine  # noqa: E402
from vt_dynamics.io.cdr import AccelTemplate, decode_acceleration_batch  # noqa: E402
from vt_dynamics.io.cdr import encode_acceleration_batch, encode_force_batch  # noqa: E402
from vt_dynamics.model.irregularity import synthesise_ore_profile  # noqa: E402
from vt_dynamics.model.parameters import VehicleTrackParameters  # noqa: E402
from vt_dynamics.model.state_space import continuous_state_space  # noqa: E402

SPEED_MPS = 250.0 / 3.6
SPACING_M = 0.25


def best_of(repeats, function):
    """Return the smallest wall time of ``repeats`` runs of ``function`` [s] and its result."""
    best, result = None, None
    for _ in range(repeats):
        started = time.perf_counter()
        result = function()
        elapsed = time.perf_counter() - started
        best = elapsed if best is None else min(best, elapsed)
    return best, result


def live_run(engine_factory, stamps, chainage, z):
    """Feed the samples one by one (the node's call); return the outputs."""
    engine = engine_factory()
    push = engine.push_sample
    return [push(*sample) for sample in zip(stamps, chainage, z)]


def forces_only_engine(params):
    """Return an engine whose model has the force rows only (the model before this change)."""
    original = force_model.output_state_space
    force_model.output_state_space = continuous_state_space
    try:
        return StreamingEngine(params)
    finally:
        force_model.output_state_space = original


def main():
    """Run the benchmark and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--samples', type=int, default=20_000, help='input samples')
    parser.add_argument('--publish-us', type=float, default=30.0,
                        help='cost of one DDS publish to a matched reader [us] (doc/'
                        'performance.md) used for the estimate')
    parser.add_argument('--json', metavar='PATH', help='also write the figures as JSON')
    args = parser.parse_args()

    params = VehicleTrackParameters()
    length = args.samples * SPACING_M
    chainage, z = synthesise_ore_profile(length + 50.0, seed=2).sample_uniform(SPACING_M, length)
    stamps = (np.round(chainage / SPEED_MPS * 1e9).astype(np.int64) + 10**12).tolist()
    chainage, z = chainage.tolist(), z.tolist()
    n = len(stamps)
    sample_rate_hz = SPEED_MPS / SPACING_M

    # Alternated, best of 5 each: a shared machine's load drifts between runs.
    base_s = with_s = None
    for _ in range(5):
        elapsed, base_out = best_of(1, lambda: live_run(lambda: forces_only_engine(params),
                                                        stamps, chainage, z))
        base_s = elapsed if base_s is None else min(base_s, elapsed)
        elapsed, with_out = best_of(1, lambda: live_run(lambda: StreamingEngine(params),
                                                        stamps, chainage, z))
        with_s = elapsed if with_s is None else min(with_s, elapsed)
    base_forces = np.concatenate([o.forces_n for o in base_out])
    with_forces = np.concatenate([o.forces_n for o in with_out])
    if not np.array_equal(base_forces, with_forces):
        raise SystemExit('error: the forces differ from the forces-only model')
    batches = [(o.stamps_ns.tolist(), o.forces_n.tolist(), o.accelerations_up_mps2.tolist())
               for o in with_out if o.stamps_ns.size]
    force_enc_s, _ = best_of(3, lambda: [encode_force_batch(s, f) for s, f, _ in batches])
    accel_enc_s, encoded = best_of(3, lambda: [encode_acceleration_batch(s, a)
                                               for s, _, a in batches])
    templates = [AccelTemplate(f'carbody_{k}') for k in range(3)]
    steps = sum(len(s) for s, _, _ in batches)
    per_point_s, _ = best_of(3, lambda: [templates[k].encode(t, row[k]) for s, _, a in batches
                                         for t, row in zip(s, a) for k in range(3)])
    decode_s, decoded = best_of(3, lambda: [decode_acceleration_batch(d) for d in encoded])

    def window_updates():
        window = ComfortWindow(20.0, 4.0)
        for chunk_stamps, chunk_rows in decoded:
            window.update(chunk_stamps, chunk_rows)
        return window
    update_s, window = best_of(3, window_updates)
    evaluate_s, _ = best_of(5, window.evaluate)

    us = 1e6
    engine_extra_us = (with_s - base_s) / n * us
    batch_us = accel_enc_s / len(batches) * us
    node_extra_pct = (engine_extra_us + batch_us + args.publish_us) * sample_rate_hz / 1e4
    per_point_pct = per_point_s / steps * us * 1000.0 / 1e4 + 3 * args.publish_us * 1000.0 / 1e4
    monitor_pct = ((decode_s + update_s) / len(batches) * us * sample_rate_hz / 1e4
                   + evaluate_s / 5.0 * 100.0)
    figures = {
        'samples': n, 'steps': steps,
        'engine_forces_only_us_per_sample': base_s / n * us,
        'engine_with_accelerations_us_per_sample': with_s / n * us,
        'engine_ratio': with_s / base_s,
        'force_batch_encode_us': force_enc_s / len(batches) * us,
        'acceleration_batch_encode_us': batch_us,
        'accel_stamped_encodes_us_per_step': per_point_s / steps * us,
        'node_extra_cpu_pct_estimate_with_monitor': node_extra_pct,
        'node_extra_cpu_pct_estimate_per_point_topics': per_point_pct,
        'monitor_decode_us_per_message': decode_s / len(batches) * us,
        'monitor_window_update_us_per_message': update_s / len(batches) * us,
        'monitor_evaluate_ms_20s_window': evaluate_s * 1e3,
        'monitor_extra_cpu_pct_estimate': monitor_pct,
    }
    print(f'{n} input samples (250 km/h, 0.25 m: {sample_rate_hz:.0f} samples/s, {steps} steps '
          'at 1 kHz), live path, best of 5 (engine) / 3')
    print(f'  engine, forces only (baseline)   {base_s / n * us:7.2f} us/sample')
    print(f'  engine, with accelerations       {with_s / n * us:7.2f} us/sample   '
          f'ratio {with_s / base_s:5.3f}  (forces bit for bit equal)')
    print(f'  force batch encode (baseline)    {force_enc_s / len(batches) * us:7.2f} us/message')
    print(f'  acceleration batch encode        {batch_us:7.2f} us/message   ratio '
          f'{accel_enc_s / force_enc_s:5.3f}')
    print(f'  3 AccelStamped encodes           {per_point_s / steps * us:7.2f} us/step')
    print(f'  monitor: batch decode            {decode_s / len(batches) * us:7.2f} us/message')
    print(f'  monitor: window update           {update_s / len(batches) * us:7.2f} us/message')
    print(f'  monitor: evaluate a 20 s window  {evaluate_s * 1e3:7.2f} ms (every '
          'spectrum_period_s = 5 s)')
    print(f'estimated extra CPU at real time, % of one core (publish = {args.publish_us:g} us):')
    print(f'  node, the monitor taking the batch         {node_extra_pct:5.2f} %')
    print(f'  node, a reader on all three per-point topics  {per_point_pct:5.2f} % more')
    print(f'  monitor, ride comfort                      {monitor_pct:5.2f} %')
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as stream:
            json.dump(figures, stream, indent=2)


if __name__ == '__main__':
    import results  # noqa: I100 (benchmarks/results.py, next to this script)
    sys.exit(results.run_and_record(
        'bench_accelerations',
        'Carbody accelerations and ride comfort: the extra CPU of the node and the monitor',
        main))
