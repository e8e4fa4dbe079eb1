"""
``vt-dynamics sweep``: sigma_Q and the best damping over a grid of parameters, on Dask.

The grid comes from a sweep file (``config/sweeps/*.yaml``) and/or options; the cases run on a
local cluster of worker processes (default), an existing scheduler (``--scheduler``) or in
this process (``--serial``), with the same numbers bit for bit, and land in one table
(Parquet or CSV, written atomically). See
:mod:`vt_dynamics.studies.parameter_sweep` for the grid and the
columns, :mod:`vt_dynamics.fleet.sweep_grid` for how cases become tasks.
"""

import math
import os
import sys
import time

from vt_dynamics.cli.main import CliError
from vt_dynamics.cli.offline_commands import Progress
from vt_dynamics.fleet.cluster import dask_client, FleetError
from vt_dynamics.fleet.sweep_grid import eta_s, run_sweep
from vt_dynamics.fleet.tables import default_table_path, FORMATS, parquet_available, write_table
from vt_dynamics.model.frequency import DEFAULT_FREQUENCY_POINTS
from vt_dynamics.model.parameters import VehicleTrackParameters
from vt_dynamics.studies.parameter_sweep import (Block, load_sweep_spec, parse_axles, parse_tracks,
                                                 parse_values, SweepError, SweepSpec)

#: Default table, without its suffix (.parquet with pyarrow, .csv without).
DEFAULT_TABLE_STEM = 'out/sweep'


class EtaProgress(Progress):
    """The progress line of :class:`Progress` with the estimated time left."""

    def counts(self, done, total, now):
        """Return cases done, the time so far and the time left at the rate so far."""
        left = eta_s(self.started, done, total, now)
        eta = 'ETA --' if math.isnan(left) else f'ETA {left:.0f} s'
        return f'{done}/{total} cases, {now - self.started:.1f} s, {eta}'


def register(subparsers):
    """Add the ``sweep`` subcommand."""
    sweep = subparsers.add_parser(
        'sweep', help='sigma_Q and best damping over a parameter grid, on Dask (one table)',
        description='Sweep any model parameters, speeds and track levels (a sweep file and/or '
                    '--grid options); one row per case with sigma_Q per axle and the best '
                    'primary damping per curve, written as one Parquet or CSV table.')
    sweep.add_argument('spec', nargs='?', default=None, metavar='SWEEP.yaml',
                       help='sweep file (e.g. config/sweeps/paper_figures.yaml); the options '
                            'below change every block of it')
    sweep.add_argument('--grid', action='append', default=[], metavar='NAME=VALUES',
                       help='a parameter axis: NAME=start:stop:count or NAME=a,b,c; NAME is any '
                            'vehicle-track parameter, primary_damping_ratio, '
                            'secondary_damping_ratio, bogie_wheelbase_m or carbody_wheelbase_m '
                            '(repeat for more axes)')
    sweep.add_argument('--speed-kmh', default=None, metavar='LIST',
                       help='speeds [km/h]: a,b,c or start:stop:count (default 250)')
    sweep.add_argument('--track-level', default=None, metavar='LIST',
                       help='ORE track levels: low, high or A [m rad], comma-separated '
                            '(default low)')
    sweep.add_argument('--best-axles', default=None, metavar='LIST|none',
                       help='axles whose best primary damping is searched per curve '
                            '(default 4; none: no search)')
    sweep.add_argument('--params', default=None, metavar='FILE.yaml',
                       help='base parameter file (default: Table 1 of the paper)')
    sweep.add_argument('--points', default=None, metavar='N',
                       help=f'integration points per sigma_Q (default {DEFAULT_FREQUENCY_POINTS})')
    sweep.add_argument('--out', default=None, metavar='TABLE',
                       help='table to write, .parquet or .csv (default '
                            f'{DEFAULT_TABLE_STEM}.parquet, .csv without pyarrow)')
    where = sweep.add_mutually_exclusive_group()
    where.add_argument('--workers', default=None, metavar='N',
                       help='worker processes of the local cluster (default: the cores this '
                            'process may use; 0: in this process)')
    where.add_argument('--serial', action='store_true',
                       help='run in this process, no cluster (same as --workers 0)')
    where.add_argument('--scheduler', default=None, metavar='tcp://HOST:8786',
                       help='use an existing Dask scheduler instead of a local cluster')
    sweep.set_defaults(func=run_sweep_command)


def _axis(text):
    name, sep, values = text.partition('=')
    if not sep or not name.strip():
        raise CliError(f'--grid {text!r} must be NAME=start:stop:count or NAME=a,b,c')
    return name.strip(), parse_values(name.strip(), values)


def build_spec(args):
    """Return the :class:`SweepSpec` the arguments describe (raises SweepError, CliError)."""
    params = None if args.params is None else VehicleTrackParameters.from_yaml(args.params)
    points = None
    if args.points is not None:
        try:
            points = int(args.points)
        except ValueError:
            raise CliError(f'--points {args.points!r} must be an integer >= 16') from None
    axes = [_axis(text) for text in args.grid]
    speeds = None if args.speed_kmh is None else parse_values('speed_kmh', args.speed_kmh)
    tracks = None if args.track_level is None else parse_tracks(args.track_level)
    best = None if args.best_axles is None else parse_axles(args.best_axles)
    if args.spec is not None:
        spec = load_sweep_spec(args.spec, params=params, n_points=points)
        blocks = spec.blocks
        params, points, tolerance = spec.params, spec.n_points, spec.tolerance
    else:
        blocks = (Block('sweep', (), (250.0,)),)
        params = VehicleTrackParameters() if params is None else params
        points = DEFAULT_FREQUENCY_POINTS if points is None else points
        tolerance = 1e-4
    changed = []
    for block in blocks:
        named = dict(axes)
        kept = tuple((axis, values) for axis, values in block.axes if axis not in named)
        changed.append(Block(block.name, kept + tuple(axes),
                             block.speeds_kmh if speeds is None else speeds,
                             block.tracks if tracks is None else tracks,
                             block.best_axles if best is None else best))
    return SweepSpec(tuple(changed), params, points, tolerance)


def _workers(args):
    if args.serial:
        return 0
    if args.workers is None:
        return None
    try:
        workers = int(args.workers)
    except ValueError:
        workers = -1
    if workers < 0:
        raise CliError(f'--workers {args.workers!r} must be an integer >= 0 (0: in this '
                       'process)')
    return workers


def _out_path(args):
    path = args.out or default_table_path(DEFAULT_TABLE_STEM)
    if not str(path).endswith(FORMATS):
        raise CliError(f'--out {path!r} must end in .parquet or .csv')
    if str(path).endswith('.parquet') and not parquet_available():
        raise CliError(f'--out {path!r}: Parquet needs pyarrow: pip install '
                       "'vt_dynamics[parquet]' (or write .csv)")
    if os.path.isdir(path):
        raise CliError(f'--out {path!r} is a folder, not a table')
    # Before the sweep, not after: a folder that cannot be made must not cost the results.
    folder = os.path.dirname(str(path))
    if folder:
        os.makedirs(folder, exist_ok=True)
    return path


def run_sweep_command(args):
    """Run the sweep and write its table; returns the exit code."""
    try:
        spec = build_spec(args)
    except SweepError as exc:
        raise CliError(str(exc)) from None
    out = _out_path(args)
    workers = _workers(args)
    curves = len(spec.curves())
    print(f'sweep: {spec.case_count} cases in {curves} curves ({len(spec.blocks)} block(s)), '
          f'{spec.n_points} points per sigma_Q', file=sys.stderr, flush=True)
    progress = EtaProgress('sweep', stream=sys.stderr)
    started = time.perf_counter()
    startup_s = 0.0
    if workers == 0 and args.scheduler is None:
        rows, tasks = run_sweep(spec, None, progress)
        where = 'in this process'
    else:
        try:
            with dask_client(args.scheduler, workers) as client:
                count = len(client.scheduler_info().get('workers', {}))
                where = (f'on {count} worker(s) at {args.scheduler}' if args.scheduler
                         else f'on a local cluster of {count} worker process(es)')
                startup_s = time.perf_counter() - started
                rows, tasks = run_sweep(spec, client, progress)
        except FleetError as exc:
            raise CliError(str(exc)) from None
    elapsed = time.perf_counter() - started
    write_table(rows, out)
    action = 'connecting to the scheduler' if args.scheduler else 'starting the cluster'
    start = f'{startup_s:.1f} s of it {action}, ' if startup_s else ''
    print(f'computed {len(rows)} cases ({tasks} tasks) {where} in {elapsed:.1f} s '
          f'({start}{1e3 * elapsed / max(len(rows), 1):.1f} ms per case)')
    print(f'wrote {out} ({len(rows)} rows, {len(rows[0]) if rows else 0} columns)')
    lowest = min(rows, key=lambda row: row['sigma_q_axle_4_n'])
    inputs = ', '.join(f'{name} = {lowest[name]:g}' for name in spec.columns
                       + ['primary_damping_ratio', 'speed_kmh'])
    print(f'lowest sigma_Q4: {lowest["sigma_q_axle_4_n"]:.1f} N (block {lowest["block"]}, '
          f'{inputs}, track {lowest["track_level"]})')
    return 0
