"""
The track estimator's cost per sample: live at 1 kHz and offline (``estimate``).

In one process, no DDS (the machine is shared, so CPU time is measured, not wall time, and
the load average before the run is recorded):

- :meth:`TrackEstimator.step` per sample (the live node's call and the offline command's),
  every sensor (9) and the axle boxes only (4), at 160 and 300 km/h (node crossings per
  sample differ with the speed), best of 3 over ``--samples`` samples after a start;
- the share of one core this is at 1 kHz (the live target: real time with margin), and the
  offline rate as a multiple of real time (the issue's target: 20x);
- the whole ``estimate`` command path on a simulated bag (decode, stream, estimator, encode,
  write) as a multiple of real time.

Usage: python benchmarks/bench_estimator.py [--samples N] [--json PATH]
"""

import argparse
import json
import os
import sys
import tempfile
import time

os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')  # as the package sets it

from vt_dynamics.estimation.kalman import EstimatorConfig, TrackEstimator  # noqa: E402
from vt_dynamics.estimation.sensors import sensor_subset  # noqa: E402
from vt_dynamics.estimation.truth import measured, simulate_truth  # noqa: E402
from vt_dynamics.io.estimate_bags import estimate_bag  # noqa: E402
from vt_dynamics.io.sensor_bags import write_sensor_bag  # noqa: E402
from vt_dynamics.model.parameters import VehicleTrackParameters  # noqa: E402

RATE_HZ = 1000.0


def step_cost_us(params, speed_kmh, subset, samples):
    """Return the best-of-3 CPU time of one ``step`` [us] and the state count."""
    speed = speed_kmh / 3.6
    truth = simulate_truth(params, speed, speed * (samples + 600) / RATE_HZ + 30.0, seed=4)
    sensors = sensor_subset(subset)
    readings = measured(truth, sensors, 0.02, 0.05, seed=4)
    best = None
    for _ in range(3):
        estimator = TrackEstimator(params, EstimatorConfig(sensors=sensors))
        for k in range(500):  # the start: the first samples build the grid
            estimator.step(truth.stamps_ns[k], readings[k], speed)
        begin = time.process_time()
        for k in range(500, 500 + samples):
            estimator.step(truth.stamps_ns[k], readings[k], speed)
        cost = (time.process_time() - begin) / samples * 1e6
        best = cost if best is None else min(best, cost)
    return best, estimator.layout.n


def bag_rate(params, samples):
    """Return the ``estimate`` path's CPU time per sample [us] on a simulated bag."""
    speed = 250.0 / 3.6
    with tempfile.TemporaryDirectory() as folder:
        in_bag, out_bag = os.path.join(folder, 'in'), os.path.join(folder, 'out')
        write_sensor_bag(in_bag, params, (speed, speed * samples / RATE_HZ + 25.0, 4,
                                          sensor_subset('all')), (0.02, 0.05))
        begin = time.process_time()
        count, _, _ = estimate_bag(in_bag, out_bag, params, EstimatorConfig())
        return (time.process_time() - begin) / count * 1e6, count


def main():
    """Measure and print; returns 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--samples', type=int, default=3000)
    parser.add_argument('--json', default=None)
    args = parser.parse_args()
    params = VehicleTrackParameters()
    figures = {}
    print(f'TrackEstimator.step, CPU time per sample, best of 3 x {args.samples} samples:')
    for speed in (160.0, 300.0):
        for subset in ('all', 'axle_boxes'):
            cost, states = step_cost_us(params, speed, subset, args.samples)
            share = cost * RATE_HZ / 1e6 * 100.0
            figures[f'step_us_{subset}_{speed:.0f}kmh'] = cost
            print(f'  {speed:3.0f} km/h, {subset:10s} ({states} states): {cost:7.1f} us/sample '
                  f'= {share:5.1f} % of a core at 1 kHz, offline {1e6 / RATE_HZ / cost:5.2f}x '
                  'real time')
    cost, count = bag_rate(params, args.samples)
    figures['estimate_bag_us_per_sample'] = cost
    print(f'vt-dynamics estimate (bag to bag, 9 sensors, 250 km/h, {count} samples): '
          f'{cost:7.1f} us/sample = {1e6 / RATE_HZ / cost:5.2f}x real time')
    print('targets: live at 1 kHz with margin (< 100 % of a core): '
          + ('met' if max(v for k, v in figures.items() if k.startswith('step')) < 1e3 * 0.7
             else 'NOT met with a 30 % margin')
          + f'; offline >= 20x real time: {"met" if 1e3 / cost >= 20 else "NOT met"}')
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as stream:
            json.dump(figures, stream, indent=2)
    return 0


if __name__ == '__main__':
    import results  # noqa: I100 (benchmarks/results.py, next to this script)
    sys.exit(results.run_and_record(
        'bench_estimator', 'Track estimator: CPU per sample, live and offline', main))
