"""
The track estimator's cost per sample: live at 1 kHz and offline (``estimate``).

In one process, no DDS (the machine is shared, so CPU time is measured, not wall time, and
the load average before the run is recorded), each figure against the old path in the same
run (``steady_tolerance = 0``: the full covariance recursion at every sample, the only path
before the periodic steady state):

- :meth:`TrackEstimator.step` per sample (the live node's call and the offline command's),
  every sensor (9) and the axle boxes only (4), at 160 and 300 km/h: the full recursion and
  the recorded steady state (timed after the switch), best of 3 over ``--samples`` samples;
  the sample and chainage of the switch (the start runs the full recursion);
- the share of one core at 1 kHz (the live target: real time with margin), and the offline
  rate as a multiple of real time (the issue's target: 20x);
- the whole ``estimate`` command path on a simulated bag of ``--bag-samples`` samples
  (decode, stream, estimator, encode, write), old and new, as a multiple of real time, and
  the split of its time between reading, estimating and writing.

Usage: python benchmarks/bench_estimator.py [--samples N] [--bag-samples N] [--json PATH]
"""

import argparse
import json
import os
import sys
import tempfile
import time

os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')  # as the package sets it

from vt_dynamics.estimation.kalman import (EstimatorConfig, STEADY_TOLERANCE,  # noqa: E402
                                           TrackEstimator)
from vt_dynamics.estimation.sensors import sensor_subset  # noqa: E402
from vt_dynamics.estimation.stream import EstimatorStream  # noqa: E402
from vt_dynamics.estimation.truth import measured, simulate_truth  # noqa: E402
from vt_dynamics.io.bags import iter_raw_messages  # noqa: E402
from vt_dynamics.io.estimate_bags import (BAG_SENSOR_TOPICS, BAG_SPEED_TOPIC,  # noqa: E402
                                          estimate_bag, run_stream)
from vt_dynamics.io.sensor_bags import write_sensor_bag  # noqa: E402
from vt_dynamics.model.parameters import VehicleTrackParameters  # noqa: E402

RATE_HZ = 1000.0


def step_cost_us(params, speed_kmh, subset, samples, tolerance):
    """Return the best-of-3 CPU time of one ``step`` [us], the state count and the switch."""
    speed = speed_kmh / 3.6
    length = speed * (samples + 20000) / RATE_HZ + 30.0
    truth = simulate_truth(params, speed, length, seed=4)
    sensors = sensor_subset(subset)
    readings = measured(truth, sensors, 0.02, 0.05, seed=4)
    best, switch = None, None
    for _ in range(3):
        estimator = TrackEstimator(params, EstimatorConfig(sensors=sensors,
                                                           steady_tolerance=tolerance))
        k = 0
        # The start (the first samples build the grid), and the transient to the switch.
        while k < 500 or (tolerance and not estimator.steady_samples):
            estimator.step(truth.stamps_ns[k], readings[k], speed)
            k += 1
        switch = (k, estimator.front_m - truth.front_chainage_m[0]) if tolerance else None
        begin = time.process_time()
        for j in range(k, k + samples):
            estimator.step(truth.stamps_ns[j], readings[j], speed)
        cost = (time.process_time() - begin) / samples * 1e6
        best = cost if best is None else min(best, cost)
    return best, estimator.layout.n, switch


def bag_rate(params, samples, tolerance):
    """Return the ``estimate`` path's CPU time per sample [us] and its split, on a bag."""
    speed = 250.0 / 3.6
    with tempfile.TemporaryDirectory() as folder:
        in_bag, out_bag = os.path.join(folder, 'in'), os.path.join(folder, 'out')
        write_sensor_bag(in_bag, params, (speed, speed * samples / RATE_HZ + 25.0, 4,
                                          sensor_subset('all')), (0.02, 0.05))
        config = EstimatorConfig(steady_tolerance=tolerance)
        begin = time.process_time()
        count, _, _ = estimate_bag(in_bag, out_bag, params, config)
        total = time.process_time() - begin
        # The split: the same bag read without estimating, and estimated without writing.
        begin = time.process_time()
        for _ in iter_raw_messages(in_bag, list(BAG_SENSOR_TOPICS) + [BAG_SPEED_TOPIC]):
            pass
        read = time.process_time() - begin
        begin = time.process_time()
        run_stream(in_bag, EstimatorStream(params, config))
        stream = time.process_time() - begin
    return total / count * 1e6, count, {'read': read / total, 'decode_estimate':
                                        (stream - read) / total,
                                        'encode_write': (total - stream) / total}


def main():
    """Measure and print; returns 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--samples', type=int, default=3000)
    parser.add_argument('--bag-samples', type=int, default=30000)
    parser.add_argument('--json', default=None)
    args = parser.parse_args()
    params = VehicleTrackParameters()
    figures = {}
    print(f'TrackEstimator.step, CPU time per sample, best of 3 x {args.samples} samples, '
          'full recursion (old path) and steady state (new, after the switch):')
    for speed in (160.0, 300.0):
        for subset in ('all', 'axle_boxes'):
            full, states, _ = step_cost_us(params, speed, subset, args.samples, 0.0)
            steady, _, switch = step_cost_us(params, speed, subset, args.samples,
                                             STEADY_TOLERANCE)
            figures[f'step_us_full_{subset}_{speed:.0f}kmh'] = full
            figures[f'step_us_steady_{subset}_{speed:.0f}kmh'] = steady
            figures[f'switch_sample_{subset}_{speed:.0f}kmh'] = switch[0]
            print(f'  {speed:3.0f} km/h, {subset:10s} ({states} states): full {full:6.1f} us '
                  f'({1e3 / full:5.2f}x real time), steady {steady:5.1f} us = '
                  f'{steady * RATE_HZ / 1e4:4.1f} % of a core at 1 kHz, {1e3 / steady:5.1f}x '
                  f'real time ({full / steady:4.1f}x faster); switch at sample {switch[0]} '
                  f'({switch[1]:.0f} m)')
    for tolerance, label in ((0.0, 'old (full recursion)'), (STEADY_TOLERANCE, 'new')):
        cost, count, split = bag_rate(params, args.bag_samples, tolerance)
        figures[f'estimate_bag_us_per_sample_{label.split()[0]}'] = cost
        print(f'vt-dynamics estimate, {label} (bag to bag, 9 sensors, 250 km/h, {count} '
              f'samples): {cost:7.1f} us/sample = {1e3 / cost:5.2f}x real time; read '
              f"{split['read']:.0%}, decode + estimate {split['decode_estimate']:.0%}, "
              f"encode + write {split['encode_write']:.0%}")
    steady_max = max(v for k, v in figures.items() if k.startswith('step_us_steady'))
    full_max = max(v for k, v in figures.items() if k.startswith('step_us_full'))
    verdict = {True: 'met', False: 'NOT met'}
    print('targets: live at 1 kHz with margin (< 70 % of a core, the full recursion of the '
          f'start included): {verdict[full_max < 700]}; offline >= 20x real time per sample '
          f'in the steady state: {verdict[1e3 / steady_max >= 20]}; the whole '
          f'{args.bag_samples}-sample bag (start included): {verdict[1e3 / cost >= 20]}')
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as stream:
            json.dump(figures, stream, indent=2)
    return 0


if __name__ == '__main__':
    import results  # noqa: I100 (benchmarks/results.py, next to this script)
    sys.exit(results.run_and_record(
        'bench_estimator', 'Track estimator: CPU per sample, live and offline', main))
