"""
Many bags on Dask against the serial path: speed-up, per-bag cost, the bag writer, projection.

The same N bags are processed four times in one run: serially in this process (the
reference path, ``--workers 0``) and on a ``dask.distributed`` local cluster of W worker
processes, each with force bags and summary-only. The tables of the serial and the Dask runs
must be equal (the benchmark fails otherwise). Wall times give the speed-up (same run, best
of alternating repeats); CPU seconds per bag give the per-bag cost, which another job on a
shared machine does not inflate much. The bag writer's throughput is measured apart (messages
per CPU second into an mcap bag), and from the CPU cost per km and the measured busy fraction
of the Dask workers the time for 1,000 bags of 100 km on N workers is projected, the model
printed with it.
"""

import argparse
import json
import os
from pathlib import Path
import shutil
import sys
import tempfile
import time

REPOSITORY = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPOSITORY))

from vt_dynamics.fleet.batch import FleetSettings, make_tasks, run_tasks  # noqa: E402
from vt_dynamics.fleet.cluster import dask_client  # noqa: E402
from vt_dynamics.io.bags import BagWriter, write_irregularity  # noqa: E402
from vt_dynamics.io.processing import run_bag, write_force_bag  # noqa: E402
from vt_dynamics.model.parameters import VehicleTrackParameters  # noqa: E402
from vt_dynamics.model.profile_source import (build_profile, build_schedule,  # noqa: E402
                                              relative_stamps_ns)

#: The projection's fleet: bags and kilometres per bag.
FLEET_BAGS = 1000
FLEET_KM = 100.0
PROJECTED_WORKERS = (2, 8, 32, 128)


def make_bags(folder, count, length_km, speed_kmh):
    """Write ``count`` irregularity bags (seeds 1..count); return their paths."""
    bags = []
    for seed in range(1, count + 1):
        chainage, z_up = build_profile(seed=seed, length_m=1000.0 * length_km)
        schedule = build_schedule(speed_kmh / 3.6, None, float(chainage[0]))
        path = folder / f'bag_{seed:03d}'
        with BagWriter(path) as bag:
            write_irregularity(bag, relative_stamps_ns(schedule, chainage), chainage, z_up)
        bags.append(path)
    return bags


def timed_run(bags, out_dir, settings, client):
    """Process every bag into a fresh ``out_dir``; return (seconds, FleetRun)."""
    out_dir.mkdir()
    tasks = make_tasks(bags, out_dir, settings)
    started = time.perf_counter()
    run = run_tasks(tasks, client)
    elapsed = time.perf_counter() - started
    if run.failed:
        raise SystemExit(f'error: {run.failed[0]["bag"]}: {run.failed[0]["error"]}')
    return elapsed, run


def writer_throughput(bag, folder, params):
    """Return (messages, wall s, CPU s) of writing one force bag (input, 4 forces, 3 accels)."""
    result = run_bag(bag, None, params)
    started, cpu_started = time.perf_counter(), time.process_time()
    write_force_bag(bag, folder / 'writer', result.force_stamps_ns, result.forces_n,
                    result.accelerations_up_mps2)
    elapsed, cpu_s = time.perf_counter() - started, time.process_time() - cpu_started
    outputs = result.forces_n.shape[1] + result.accelerations_up_mps2.shape[1]
    return result.stamps_ns.size + outputs * result.force_stamps_ns.size, elapsed, cpu_s


def warm_up(bag, params):
    """Process ``bag`` once without writing anything: imports, message types, caches."""
    from vt_dynamics.fleet.summary import default_limits, summarise
    summarise(run_bag(bag, None, params), params, default_limits())


def _bytes(path):
    return sum(item.stat().st_size for item in Path(path).rglob('*') if item.is_file())


def main():
    """Run the benchmark; print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--bags', type=int, default=4)
    parser.add_argument('--length-km', type=float, default=2.0, help='track per bag [km]')
    parser.add_argument('--speed-kmh', type=float, default=250.0)
    parser.add_argument('--workers', type=int, default=2, help='Dask worker processes')
    parser.add_argument('--repeats', type=int, default=2,
                        help='runs of each path (alternating order); the best one counts')
    parser.add_argument('--json', metavar='PATH', help='also write the figures as JSON')
    args = parser.parse_args()
    params = VehicleTrackParameters()
    folder = Path(tempfile.mkdtemp(prefix='bench_fleet.'))
    best = {}
    try:
        bags = make_bags(folder, args.bags, args.length_km, args.speed_kmh)
        modes = {'full': FleetSettings(params=params),
                 'summary': FleetSettings(params=params, summary_only=True)}
        started = time.perf_counter()
        with dask_client(workers=args.workers) as client:
            cluster_start_s = time.perf_counter() - started
            # A long-lived cluster has imported the package and built its caches (message
            # types, filter taps) once: do that on every worker and here, outside the timing.
            client.run(warm_up, str(bags[0]), params)
            warm_up(str(bags[0]), params)
            runs = {}
            for repeat in range(args.repeats):
                # Alternate the order, so a change of the machine's load hits both paths.
                order = (('serial', None), ('dask', client))
                for path, where in order if repeat % 2 == 0 else order[::-1]:
                    for mode, settings in modes.items():
                        out = folder / f'{path}_{mode}_{repeat}'
                        elapsed, run = timed_run(bags, out, settings, where)
                        if elapsed <= best.get((path, mode), elapsed):
                            best[(path, mode)], runs[(path, mode)] = elapsed, run
                        if mode == 'full' and repeat == 0 and path == 'serial':
                            force_bag_bytes = _bytes(out / bags[0].name)
                        shutil.rmtree(out)
        for mode in modes:
            if runs[('serial', mode)].rows() != runs[('dask', mode)].rows():
                raise SystemExit('error: the Dask tables differ from the serial ones')
        messages, writer_s, writer_cpu_s = writer_throughput(bags[0], folder, params)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    serial_full, serial_summary = runs[('serial', 'full')], runs[('serial', 'summary')]
    serial_full_s, dask_full_s = best[('serial', 'full')], best[('dask', 'full')]
    serial_summary_s, dask_summary_s = best[('serial', 'summary')], best[('dask', 'summary')]
    records = serial_full.records

    def mean(run, key):
        return sum(record[key] for record in run.records) / len(run.records)

    # CPU seconds per bag: what a bag costs a core whatever else runs on the machine.
    cpu = {'full': mean(serial_full, 'cpu_s'), 'summary': mean(serial_summary, 'cpu_s')}
    # Busy fraction of the Dask workers: task time over workers x wall time (idle gaps,
    # scheduling and transfers are the rest).
    busy = {mode: sum(record['processing_s'] for record in runs[('dask', mode)].records) / (
        args.workers * best[('dask', mode)]) for mode in ('full', 'summary')}
    stepping_s = mean(serial_summary, 'stepping_s')
    speedup_full = serial_full_s / dask_full_s
    speedup_summary = serial_summary_s / dask_summary_s
    figures = {
        'bags': args.bags, 'length_km': args.length_km, 'speed_kmh': args.speed_kmh,
        'workers': args.workers, 'cores': os.cpu_count(),
        'serial_full_s': serial_full_s, 'dask_full_s': dask_full_s,
        'serial_summary_s': serial_summary_s, 'dask_summary_s': dask_summary_s,
        'cpu_s_per_bag': cpu, 'dask_busy_fraction': busy,
        'cluster_start_s': cluster_start_s, 'stepping_s_per_bag': stepping_s,
        'writer_messages': messages, 'writer_s': writer_s, 'writer_cpu_s': writer_cpu_s,
        'force_bag_bytes_per_km': force_bag_bytes / args.length_km,
    }
    print(f'{args.bags} bags of {args.length_km:g} km at {args.speed_kmh:g} km/h '
          f'({records[0]["outputs"]} force steps per bag at 1 kHz); Dask: a local cluster of '
          f'{args.workers} single-threaded worker processes on {os.cpu_count()} cores; best of '
          f'{args.repeats} runs each; the Dask tables equal the serial ones bit for bit')
    print(f'{"wall time [s]":34} {"serial":>9} {"Dask":>9} {"speed-up":>9}')
    print(f'{"with force bags":34} {serial_full_s:9.2f} {dask_full_s:9.2f} '
          f'{speedup_full:8.2f}x')
    print(f'{"summary only (no force bag)":34} {serial_summary_s:9.2f} '
          f'{dask_summary_s:9.2f} {speedup_summary:8.2f}x')
    print(f'Dask workers busy: {100 * busy["full"]:.0f} % (full), '
          f'{100 * busy["summary"]:.0f} % (summary only) of {args.workers} x the wall time')
    print(f'per bag, CPU: {cpu["full"]:.2f} s with the force bag, {cpu["summary"]:.2f} s '
          f'summary only (engine stepping {stepping_s:.2f} s wall); per km: '
          f'{cpu["full"] / args.length_km:.3f} s and {cpu["summary"] / args.length_km:.3f} s')
    print(f'bag writer alone: {messages} messages in {writer_s:.2f} s wall, {writer_cpu_s:.2f} s '
          f'CPU = {messages / writer_cpu_s:,.0f} messages per CPU second; force bag '
          f'{force_bag_bytes / args.length_km / 1e6:.1f} MB per km; the force bag is '
          f'{100 * (1 - cpu["summary"] / cpu["full"]):.0f} % of the full per-bag CPU')
    print(f'local cluster start: {cluster_start_s:.1f} s (once per run, not in the times above)')
    print(f'projection, {FLEET_BAGS} bags of {FLEET_KM:g} km at {args.speed_kmh:g} km/h on N '
          f'workers of one core each: T(N) = {FLEET_BAGS} x {FLEET_KM:g} km x (CPU s per km) '
          '/ (N x busy fraction); assumes a per-km cost linear in length, a core per worker '
          'and no shared limit (disk, network) this run did not see')
    projection = {}
    for workers in PROJECTED_WORKERS:
        row = {mode: FLEET_BAGS * FLEET_KM * cpu[mode] / args.length_km / (
            workers * busy[mode]) / 3600.0 for mode in ('full', 'summary')}
        projection[workers] = row
        write_mb_s = FLEET_BAGS * FLEET_KM * force_bag_bytes / args.length_km / (
            row['full'] * 3600.0 * 1e6)
        print(f'  N = {workers:3d}: {row["full"]:8.1f} h with force bags '
              f'({write_mb_s:6.1f} MB/s written), {row["summary"]:7.1f} h summary only')
    figures['projection_hours'] = projection
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as stream:
            json.dump(figures, stream, indent=2)
    return figures


def _readme_block(lines):
    return '\n'.join(['```text'] + lines + ['```'])


if __name__ == '__main__':
    import results  # noqa: I100 (benchmarks/results.py, next to this script)

    def _main():
        figures = main()
        return 0 if figures else 1

    def _body(lines):
        results.write_block(results.FLEET_PAGE, 'bench_fleet', _readme_block(lines) + (
            f'\n\nWritten by `python benchmarks/bench_fleet.py` on {results.utc_stamp()} '
            '(the machine and its load: `benchmarks/RESULTS.md`).'))
        return results.text_block(lines)

    sys.exit(results.run_and_record(
        'bench_fleet', 'Many bags on Dask: speed-up against the serial path, writer cost, '
        'projection', _main, _body))
