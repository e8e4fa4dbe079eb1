"""
Benchmark a large parameter sweep: the serial path against a local Dask cluster, same run.

The sweep (default: 8 primary damping ratios x 5 axle masses x 5 bogie wheelbases x 5 speeds
x 2 track levels = 2000 cases in 250 curves, best damping of axle 4 per curve, 3000 points)
runs in this process (``vt-dynamics sweep --serial``: the same tasks, one after the other)
and on a local cluster of ``--workers`` single-threaded worker processes, alternated
``--repeat`` times. The tables must be equal bit for bit. Reported: the median wall time of
each, the median speed-up (serial / cluster, with and without the cluster's start), the cost
per case and per task.

Writes its section of ``benchmarks/RESULTS.md`` and the block ``bench_sweep`` of ``doc/fleet.md``.

Usage::

    python benchmarks/bench_sweep.py [--workers 2] [--points 3000] [--repeat 3]
                                     [--grid NAME=VALUES ...]
"""

import argparse
import os
import statistics
import sys
import time

# One BLAS thread here too, as in the workers (fleet.cluster), so the serial baseline is the
# same code on one core.
for _name in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_name, '1')

from dask import distributed  # noqa: E402 - after the thread setting
from vt_dynamics.cli.sweep_command import build_spec  # noqa: E402
from vt_dynamics.fleet.cluster import dask_client  # noqa: E402
from vt_dynamics.fleet.sweep_grid import run_sweep  # noqa: E402
from vt_dynamics.model.frequency import DEFAULT_FREQUENCY_POINTS  # noqa: E402

DEFAULT_GRID = ('primary_damping_ratio=0.05:0.40:8', 'wheelset_mass_kg=1400:1800:5',
                'bogie_wheelbase_m=2.3:2.8:5')
DEFAULT_SPEEDS = '100:300:5'
DEFAULT_TRACKS = 'low,high'


def _spec(args):
    namespace = argparse.Namespace(
        spec=None, grid=list(args.grid or DEFAULT_GRID), speed_kmh=args.speed_kmh,
        track_level=args.track_level, best_axles=args.best_axles, params=None,
        points=str(args.points))
    return build_spec(namespace)


def main(argv=None):
    """Run the sweep serially and on the cluster, print the figures; returns the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--workers', type=int, default=2, help='worker processes (default 2)')
    parser.add_argument('--points', type=int, default=DEFAULT_FREQUENCY_POINTS,
                        help='integration points per sigma_Q (default '
                             f'{DEFAULT_FREQUENCY_POINTS})')
    parser.add_argument('--grid', action='append', default=None, metavar='NAME=VALUES',
                        help='parameter axes instead of the default grid (repeat)')
    parser.add_argument('--speed-kmh', default=DEFAULT_SPEEDS, help='speeds [km/h]')
    parser.add_argument('--track-level', default=DEFAULT_TRACKS, help='track levels')
    parser.add_argument('--best-axles', default='4', help='axles searched per curve, or none')
    parser.add_argument('--repeat', type=int, default=3,
                        help='alternated serial/cluster pairs; the median is reported (3)')
    args = parser.parse_args(argv)
    if args.workers < 1 or args.points < 16 or args.repeat < 1:
        print('error: --workers, --repeat must be >= 1 and --points >= 16', file=sys.stderr)
        return 1
    spec = _spec(args)
    curves = spec.curves()
    print(f'load average before the run: {os.getloadavg()[0]:.2f}')
    print(f'sweep: {spec.case_count} cases in {len(curves)} curves; axes '
          + ' x '.join(f'{axis} ({len(values)})' for axis, values in spec.blocks[0].axes)
          + f' x speed_kmh ({len(spec.blocks[0].speeds_kmh)}) x track_level '
          f'({len(spec.blocks[0].tracks)}); best damping of axle(s) '
          f'{",".join(map(str, spec.best_axles)) or "none"}; {spec.n_points} points per sigma_Q')

    # Serial and cluster runs alternate (--repeat pairs), so a change of the load on a shared
    # machine hits both sides; the speed-up is the median of the pairs' ratios.
    started = time.perf_counter()
    with dask_client(workers=args.workers) as client:
        client.wait_for_workers(args.workers, timeout=60)
        startup_s = time.perf_counter() - started
        pairs, busy, equal = [], [], True
        for _ in range(args.repeat):
            computed, cpu = time.perf_counter(), time.process_time()
            serial, serial_tasks = run_sweep(spec)
            serial_s, serial_cpu_s = time.perf_counter() - computed, time.process_time() - cpu
            computed, cpu = time.perf_counter(), client.run(time.process_time)
            with distributed.get_task_stream(client) as stream:
                parallel, parallel_tasks = run_sweep(spec, client)
            pairs.append((serial_s, time.perf_counter() - computed))
            workers_cpu_s = sum(value - cpu[address]
                                for address, value in client.run(time.process_time).items())
            equal = equal and parallel == serial
            # What the workers did: busy share of the wall time (scheduling gaps), and the
            # CPU they got against the serial run's (a starved worker computes slower).
            computing = sum(part['stop'] - part['start'] for task in stream.data
                            for part in task['startstops'] if part['action'] == 'compute')
            busy.append((computing / (args.workers * pairs[-1][1]), serial_cpu_s / serial_s,
                         workers_cpu_s / (args.workers * pairs[-1][1]), serial_cpu_s,
                         workers_cpu_s))
    serial_s = statistics.median(pair[0] for pair in pairs)
    parallel_s = statistics.median(pair[1] for pair in pairs)
    speedup = statistics.median(pair[0] / pair[1] for pair in pairs)
    with_start = statistics.median(pair[0] / (pair[1] + startup_s) for pair in pairs)
    cases = len(serial)
    print(f'{"path (median of " + str(len(pairs)) + " alternated runs)":<38} {"tasks":>6} '
          f'{"time [s]":>9} {"ms/case":>8} {"speed-up":>9}')
    print(f'{"serial (this process, 1 core)":<38} {serial_tasks:>6d} {serial_s:>9.2f} '
          f'{1e3 * serial_s / cases:>8.2f} {1.0:>8.2f}x')
    label = f'Dask local cluster, {args.workers} workers'
    print(f'{label:<38} {parallel_tasks:>6d} {parallel_s:>9.2f} '
          f'{1e3 * parallel_s / cases:>8.2f} {speedup:>8.2f}x')
    print(f'{"  + cluster start (once)":<38} {"":>6} {parallel_s + startup_s:>9.2f} '
          f'{1e3 * (parallel_s + startup_s) / cases:>8.2f} '
          f'{with_start:>8.2f}x')
    print('pairs serial / cluster [s]: ' + ', '.join(f'{a:.2f} / {b:.2f}' for a, b in pairs))
    print('per pair: workers busy [% of wall]; CPU share got, serial / each worker [% of a '
          'core]; CPU time, serial / all workers [s]:')
    for share, own, each, own_cpu, all_cpu in busy:
        print(f'  {100 * share:.0f} %; {100 * own:.0f} % / {100 * each:.0f} %; '
              f'{own_cpu:.2f} / {all_cpu:.2f}')
    print(f'cluster start {startup_s:.2f} s; mean task {serial_s / serial_tasks * 1e3:.0f} ms '
          f'serial; tables equal bit for bit: {"yes" if equal else "NO"}')
    print(f'load average after the run: {os.getloadavg()[0]:.2f}')
    return 0 if equal else 1


def _readme(lines):
    import results
    command = ' '.join(['python', 'benchmarks/bench_sweep.py'] + sys.argv[1:])
    results.write_block(results.FLEET_PAGE, 'bench_sweep', results.text_block(lines) + (
        f'\n\nWritten by `{command}` on {results.utc_stamp()} (the machine: '
        '`benchmarks/RESULTS.md`).'))
    return results.text_block(lines)


if __name__ == '__main__':
    import results  # noqa: I100 (benchmarks/results.py, next to this script)
    sys.exit(results.run_and_record(
        'bench_sweep', 'Parameter sweep: serial path against a local Dask cluster', main,
        body=_readme))
