"""
``vt-dynamics process --out-dir DIR IN...``: many bags, on Dask, into one summary table.

The many-bag form of ``process`` (the single-bag form ``process IN_BAG OUT_BAG`` is
:mod:`.offline_commands`). Each bag gets its force bag ``DIR/NAME/`` (as the single-bag form
writes it; none with ``--summary-only``) and its rows in the table (Parquet or CSV, default
``DIR/summary.parquet``). The bags run on a ``dask.distributed`` local cluster of worker
processes, or on an existing cluster (``--scheduler``), or here one by one (``--workers 0``):
the same per-bag function every time (:func:`vt_dynamics.fleet.batch.process_one`). Parsing,
checks and printing only: the run is :func:`vt_dynamics.fleet.many_bags.run_fleet`.
"""

import sys
import time

from vt_dynamics.cli.main import CliError

#: Options that only the many-bag form takes (attribute, flag).
MANY_BAG_OPTIONS = (('table', '--table'), ('scheduler', '--scheduler'),
                    ('workers', '--workers'), ('serial', '--serial'),
                    ('summary_only', '--summary-only'),
                    ('total_force_limit_n', '--total-force-limit-n'),
                    ('dynamic_force_limit_n', '--dynamic-force-limit-n'))


def add_arguments(parser):
    """Add the many-bag options to the ``process`` parser."""
    group = parser.add_argument_group(
        'many bags', 'with --out-dir, every IN is an input: a bag folder, a .mcap/.db3 file, a '
        'folder searched for bags, a glob, or @LIST.txt (one input per line)')
    group.add_argument('--out-dir', metavar='DIR',
                       help='many-bag form: write DIR/NAME/ (force bag) and DIR/NAME'
                            '.summary.json per bag, and the summary table')
    group.add_argument('--table', metavar='FILE',
                       help='summary table, .parquet (needs pyarrow) or .csv (default '
                            'DIR/summary.parquet, DIR/summary.csv without pyarrow)')
    group.add_argument('--scheduler', metavar='tcp://HOST:8786',
                       help='run on this existing Dask cluster (default: a local cluster)')
    group.add_argument('--workers', type=int, metavar='N',
                       help='worker processes of the local cluster (default: one per core); '
                            '0 runs the bags here, one by one, without Dask')
    group.add_argument('--serial', action='store_true', help='same as --workers 0')
    group.add_argument('--summary-only', action='store_true',
                       help='write the table rows but no force bags (the bag writer is the '
                            'slow part)')
    group.add_argument('--total-force-limit-n', type=float, metavar='N',
                       help='limit on Q0 + Delta Q [N] (default GM/TT0088, 322 kN)')
    group.add_argument('--dynamic-force-limit-n', type=float, metavar='N',
                       help='limit on |Delta Q| [N] (default: none checked)')


def check_single_bag_form(args):
    """Refuse many-bag options and a wrong count of paths in the single-bag form."""
    given = [flag for name, flag in MANY_BAG_OPTIONS if getattr(args, name) not in (None, False)]
    if given:
        raise CliError(f'{", ".join(given)} need(s) the many-bag form: '
                       'vt-dynamics process --out-dir DIR IN...')
    if len(args.inputs) != 2:
        raise CliError(f'the single-bag form is: vt-dynamics process IN_BAG OUT_BAG (got '
                       f'{len(args.inputs)} path(s)); for many bags give --out-dir DIR IN...')


class FleetProgress:
    """One line per finished bag on stderr: status, cost, elapsed time and ETA."""

    def __init__(self, tasks, stream=None):
        """Start the clock; the ETA is from the input bytes still to do."""
        self.total = len(tasks)
        self.remaining_bytes = sum(task.size_bytes for task in tasks)
        self.processed_bytes = 0
        self.done = 0
        self.stream = stream if stream is not None else sys.stderr
        self.started = time.monotonic()

    def __call__(self, task, record, skipped):
        """Report one bag."""
        self.done += 1
        self.remaining_bytes -= task.size_bytes
        elapsed = time.monotonic() - self.started
        if skipped:
            status = 'already done, skipped'
        else:
            if record['status'] == 'ok':  # a failed bag fails fast: no measure of the rate
                self.processed_bytes += task.size_bytes
            status = ('ok' if record['status'] == 'ok' else f'FAILED: {record["error"]}') + (
                f' ({record.get("processing_s", 0.0):.1f} s)')
        if self.done == self.total:
            eta = 'done'
        elif self.processed_bytes:
            eta = f'ETA {elapsed * self.remaining_bytes / self.processed_bytes:.0f} s'
        else:
            eta = 'ETA unknown'
        width = len(str(self.total))
        self.stream.write(f'[{self.done:>{width}}/{self.total}] {task.name}: {status}; '
                          f'elapsed {elapsed:.1f} s, {eta}\n')
        self.stream.flush()


def _settings(args, params, limits):
    from vt_dynamics.fleet.batch import FleetSettings
    return FleetSettings(params=params, rate_hz=args.rate_hz, substeps=args.substeps,
                         contact=args.contact, limits=limits, topic=args.topic,
                         storage=args.storage,
                         total_force_limit_n=args.total_force_limit_n,
                         dynamic_force_limit_n=args.dynamic_force_limit_n,
                         summary_only=args.summary_only)


def run_many(args, params, limits):
    """Run the many-bag form; returns 0 if every bag is done, 1 if any failed."""
    from pathlib import Path

    from vt_dynamics.fleet.cluster import FleetError
    from vt_dynamics.fleet.many_bags import FleetJob, run_fleet
    from vt_dynamics.fleet.tables import default_table_path, parquet_available
    if args.csv:
        raise CliError('--csv is for the single-bag form; the many-bag form writes --table')
    workers = 0 if args.serial else args.workers
    if workers is not None and workers < 0:
        raise CliError(f'--workers {workers} must be 0 (serial) or more')
    if args.scheduler and workers is not None:
        raise CliError("--scheduler runs on that cluster's workers: drop --workers/--serial")
    out_dir = Path(args.out_dir)
    table = args.table or default_table_path(out_dir / 'summary')
    if not str(table).endswith(('.parquet', '.csv')):
        raise CliError(f'--table {table}: a table must end in .parquet or .csv')
    if str(table).endswith('.parquet') and not parquet_available():
        raise CliError(f'--table {table}: Parquet needs pyarrow: pip install '
                       "'vt_dynamics[parquet]' (or give a .csv table)")
    job = FleetJob(tuple(args.inputs), out_dir, table, _settings(args, params, limits),
                   args.scheduler, workers, redo=args.overwrite)
    try:
        tasks, run = run_fleet(job, progress=FleetProgress)
    except FleetError as exc:
        raise CliError(str(exc)) from None
    rows = run.rows()
    kilometres = sum(row['scope'] == 'km' for row in rows)
    failed = run.failed
    print(f'{len(tasks)} bag(s): {len(tasks) - len(failed)} ok ({run.skipped} already done), '
          f'{len(failed)} failed; wrote {table} ({len(tasks)} bag rows, {kilometres} km rows)')
    for record in failed:
        print(f'failed: {record["bag"]}: {record["error"]}', file=sys.stderr)
    return 1 if failed else 0
