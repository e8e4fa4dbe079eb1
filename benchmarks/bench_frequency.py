"""
Benchmark the Fig. 2 grid: the modal fast path against a per-frequency solve loop.

The full grid is 5 speeds x 38 primary damping values x 3000 frequency points. The fast path
(:func:`sigma_q_sweep`, one eigen-decomposition per damping value and decoupled set) runs the
whole grid; the naive path (:func:`sigma_q_direct`, one 16 x 16 complex solve per frequency)
runs a subset of damping values at every speed, and its rate is scaled per evaluation. Both
must agree to 1e-8.

Usage: ``python benchmarks/bench_frequency.py [--naive-ratios N] [--json PATH]``
"""

import argparse
import json
import os
import sys
import time

# Both paths single-threaded, set before numpy loads: a threaded BLAS on these small products
# only adds synchronisation (measured 3x slower on 2 cores) and would skew the ratio.
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

import numpy as np  # noqa: E402 - after the thread setting
from vt_dynamics.files import atomic_write  # noqa: E402
from vt_dynamics.model.frequency import (DEFAULT_FREQUENCY_POINTS, sigma_q_direct,  # noqa: E402
                                         sigma_q_sweep)
from vt_dynamics.model.parameters import VehicleTrackParameters  # noqa: E402
from vt_dynamics.studies.paper_study import FIG2_SPEEDS_KMH, PAPER_DAMPING_GRID  # noqa: E402


def run(naive_ratios=1, n_points=DEFAULT_FREQUENCY_POINTS):
    """
    Time both paths on the Fig. 2 grid.

    Returns
    -------
    dict
        Timings [s], evaluations per second, speed-up and the largest relative difference.

    """
    params = VehicleTrackParameters()
    speeds = [v / 3.6 for v in FIG2_SPEEDS_KMH]
    ratios = PAPER_DAMPING_GRID
    start = time.perf_counter()
    fast = sigma_q_sweep(params, speeds, ratios, n_points=n_points)
    fast_s = time.perf_counter() - start
    fast_evaluations = len(speeds) * ratios.size

    # Spread the naive subset over the grid so the agreement check covers it.
    subset = np.unique(np.linspace(0, ratios.size - 1, int(naive_ratios)).round().astype(int))
    start = time.perf_counter()
    naive = np.array([[sigma_q_direct(params.with_damping_ratios(primary=float(ratios[j])),
                                      speed, n_points=n_points) for j in subset]
                      for speed in speeds])
    naive_s = time.perf_counter() - start
    naive_evaluations = len(speeds) * subset.size

    difference = float(np.max(np.abs(fast[:, subset] - naive) / np.abs(naive)))
    fast_rate = fast_evaluations / fast_s
    naive_rate = naive_evaluations / naive_s
    return {
        'grid': {'speeds_kmh': list(FIG2_SPEEDS_KMH), 'damping_values': int(ratios.size),
                 'frequency_points': int(n_points)},
        'fast': {'evaluations': fast_evaluations, 'seconds': fast_s,
                 'evaluations_per_s': fast_rate},
        'naive': {'evaluations': naive_evaluations, 'seconds': naive_s,
                  'evaluations_per_s': naive_rate,
                  'full_grid_seconds_estimated': fast_evaluations / naive_rate,
                  'damping_values_timed': [float(ratios[j]) for j in subset]},
        'speedup': fast_rate / naive_rate,
        'max_relative_difference': difference,
        'agree_to_1e-8': difference < 1e-8,
    }


def main(argv=None):
    """Run the benchmark, print the table, optionally write JSON; returns the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--naive-ratios', type=int, default=1,
                        help='damping values the naive loop runs (x 5 speeds; default 1)')
    parser.add_argument('--points', type=int, default=DEFAULT_FREQUENCY_POINTS,
                        help=f'frequency points (default {DEFAULT_FREQUENCY_POINTS})')
    parser.add_argument('--json', metavar='PATH', help='also write the result as JSON')
    args = parser.parse_args(argv)
    if args.naive_ratios < 1 or args.points < 16:
        print('error: --naive-ratios must be >= 1 and --points >= 16', file=sys.stderr)
        return 1
    result = run(args.naive_ratios, args.points)
    fast, naive = result['fast'], result['naive']
    print(f'Fig. 2 grid: {len(result["grid"]["speeds_kmh"])} speeds x '
          f'{result["grid"]["damping_values"]} damping values x '
          f'{result["grid"]["frequency_points"]} frequency points')
    print(f'{"path":<34} {"evaluations":>11} {"time [s]":>9} {"eval/s":>9}')
    print(f'{"fast (sigma_q_sweep, pair form)":<34} {fast["evaluations"]:>11d} '
          f'{fast["seconds"]:>9.3f} {fast["evaluations_per_s"]:>9.1f}')
    print(f'{"naive (sigma_q_direct, solve/freq)":<34} {naive["evaluations"]:>11d} '
          f'{naive["seconds"]:>9.3f} {naive["evaluations_per_s"]:>9.1f}')
    print(f'naive full grid (scaled per evaluation): {naive["full_grid_seconds_estimated"]:.1f} s')
    print(f'speed-up: {result["speedup"]:.0f}x (target >= 50x); max relative difference '
          f'{result["max_relative_difference"]:.1e} (must be < 1e-8)')
    if args.json:
        atomic_write(args.json, json.dumps(result, indent=2))
        print(f'wrote {args.json}')
    return 0 if result['agree_to_1e-8'] else 1


if __name__ == '__main__':
    import results  # noqa: I100 (benchmarks/results.py, next to this script)
    sys.exit(results.run_and_record(
        'bench_frequency',
        'Frequency domain: the Fig. 2 grid, modal fast path against a solve per frequency', main))
