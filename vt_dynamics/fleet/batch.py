"""
Many bags, one table: the per-bag function, its resumable record, and the run on Dask.

Each bag is one task, :func:`process_one`: the single-bag command's own
:func:`~vt_dynamics.io.processing.run_bag` (same engine, same force bag), then
:func:`~vt_dynamics.fleet.summary.summarise`. The serial path calls it in this process and the
Dask path on the workers, so both give the same results bit for bit.

Resumable: a finished bag leaves its force bag ``OUT_DIR/NAME/`` (renamed into place whole by
the bag writer) and then its record ``OUT_DIR/NAME.summary.json`` (written atomically), which
holds the summary rows, the input's identity (resolved path, size and modification time of
each file) and the digest of the settings. A rerun skips a bag whose record matches all of
them (and whose force bag is there, unless ``summary_only``); anything else, including an
interrupted bag (a force bag without a record), is done again. The table is rebuilt from the
records at the end, so it never mixes runs. A bag that fails is reported in its row and done
again on the next run.
"""

from dataclasses import asdict, dataclass
import hashlib
import json
from pathlib import Path
import time

from vt_dynamics import __version__
from vt_dynamics.engine import DEFAULT_SUBSTEPS, InputLimits
from vt_dynamics.files import atomic_write
from vt_dynamics.fleet.cluster import run_each
from vt_dynamics.fleet.summary import default_limits, NUMBER_COLUMNS, summarise
from vt_dynamics.io.bags import IRREGULARITY_TOPIC, one_line
from vt_dynamics.io.processing import EngineSettings, OutputSelection, run_bag

#: Version of the record layout; a record of another layout is not trusted.
RECORD_SCHEMA = 1
RECORD_SUFFIX = '.summary.json'
#: Columns of every row, in table order.
IDENTITY_COLUMNS = (
    ('bag', '-', 'bag name (its folder or file name): the force bag is OUT_DIR/NAME'),
    ('status', '-', "'ok' or 'failed'"),
    ('error', '-', 'one-line reason when failed, else empty'),
    ('scope', '-', "'bag' (the whole bag) or 'km' (one kilometre of chainage)"),
    ('km', '-', 'kilometre index k: chainage [1000 k, 1000 (k + 1)) m; empty for a bag row'),
)
TRAILING_COLUMNS = (
    ('input', '-', 'the input bag, resolved path'),
    ('params_digest', '-', 'SHA-256 (first 16 hex digits) of the settings used'),
    ('version', '-', 'vt_dynamics version that computed the row'),
)
COLUMNS = tuple(name for name, _, _ in IDENTITY_COLUMNS + NUMBER_COLUMNS + TRAILING_COLUMNS)


@dataclass(frozen=True)
class FleetSettings:
    """
    Everything a bag's result depends on besides the bag itself (the digest covers it all).

    ``summary_only`` writes no force bag; it is not part of the digest (the numbers are the
    same), a rerun without it only adds the missing force bags.
    """

    params: object
    rate_hz: float = 1000.0
    substeps: int = DEFAULT_SUBSTEPS
    limits: InputLimits = InputLimits()
    topic: str = IRREGULARITY_TOPIC
    storage: str = 'mcap'
    total_force_limit_n: float = None
    dynamic_force_limit_n: float = None
    summary_only: bool = False
    #: The contact law, ``'linear'`` or ``'hertz'`` (:mod:`vt_dynamics.engine.hertz_contact`).
    contact: str = 'linear'

    def digest(self):
        """Return the first 16 hex digits of the SHA-256 of the settings and the version."""
        settings = {'params': self.params.to_dict(), 'rate_hz': self.rate_hz,
                    'substeps': self.substeps,
                    'limits': asdict(self.limits), 'topic': self.topic, 'storage': self.storage,
                    'total_force_limit_n': self.total_force_limit_n,
                    'dynamic_force_limit_n': self.dynamic_force_limit_n,
                    'version': __version__}
        if self.contact != 'linear':  # the linear law's digests stay those of earlier runs
            settings['contact'] = self.contact
        text = json.dumps(settings, sort_keys=True, default=repr)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class BagTask:
    """One bag to do: where it is, what its outputs are called, with which settings."""

    input: str  # noqa: A003 - the field reads best as what it is
    name: str
    out_dir: str
    settings: FleetSettings
    size_bytes: int = 0

    @property
    def record_path(self):
        """Return the path of the bag's record."""
        return Path(self.out_dir) / f'{self.name}{RECORD_SUFFIX}'

    @property
    def force_bag(self):
        """Return the path of the bag's force bag."""
        return Path(self.out_dir) / self.name


def bag_identity(path):
    """Return the identity of a bag: resolved path and (file, size, mtime [ns]) of its files."""
    path = Path(path).resolve()
    if path.is_dir():
        files = sorted(item for item in path.rglob('*') if item.is_file())
    else:
        files = [path]
    entries = []
    for item in files:
        status = item.stat()
        entries.append([item.relative_to(path).as_posix() if item != path else item.name,
                        status.st_size, status.st_mtime_ns])
    return {'path': str(path), 'files': entries}


def identity_size(identity):
    """Return the bytes of the bag's files."""
    return sum(size for _, size, _ in identity['files'])


def make_tasks(bags, out_dir, settings):
    """Return a :class:`BagTask` per bag; raises ValueError if two bags share a name."""
    tasks, seen = [], {}
    for bag in bags:
        path = Path(bag)
        name = path.stem if path.is_file() else path.name
        if name in seen:
            raise ValueError(f'bags {str(seen[name])!r} and {str(path)!r} would both write '
                             f'{name!r} in the output folder: give them distinct names')
        seen[name] = path
        try:
            size = identity_size(bag_identity(path))
        except OSError:
            size = 0
        tasks.append(BagTask(str(path.resolve()), name, str(out_dir), settings, size))
    return tasks


def failed_record(task, error):
    """Return the record of a bag that could not be done."""
    return {'schema': RECORD_SCHEMA, 'bag': task.name, 'input': task.input, 'status': 'failed',
            'error': error, 'digest': task.settings.digest(), 'version': __version__}


def process_one(task):
    """
    Do one bag: force bag (unless summary-only), summary, record; never raises for a bad bag.

    Returns
    -------
    dict
        The record (see the module docstring); ``status`` 'ok' or 'failed' with ``error``.

    """
    started, cpu_started = time.perf_counter(), time.process_time()
    settings = task.settings
    try:
        identity = bag_identity(task.input)
        out_bag = None if settings.summary_only else task.force_bag
        result = run_bag(task.input, out_bag, settings.params,
                         EngineSettings(settings.rate_hz, settings.limits, settings.substeps,
                                        settings.contact),
                         OutputSelection(storage=settings.storage, overwrite=True),
                         settings.topic)
        limits = default_limits(settings.total_force_limit_n, settings.dynamic_force_limit_n)
        bag_row, km_rows = summarise(result, settings.params, limits)
        record = {'schema': RECORD_SCHEMA, 'bag': task.name, 'input': task.input,
                  'status': 'ok', 'error': None, 'digest': settings.digest(),
                  'version': __version__, 'identity': identity,
                  'force_bag': None if settings.summary_only else task.name,
                  'bag_row': bag_row, 'km_rows': km_rows,
                  'accepted': result.report.accepted, 'outputs': result.report.outputs,
                  'stepping_s': result.report.stepping_s,
                  'processing_s': time.perf_counter() - started,
                  'cpu_s': time.process_time() - cpu_started}
        # Last, and atomically: the record is what marks the bag done.
        atomic_write(task.record_path, json.dumps(record, indent=1) + '\n')
    except Exception as exc:  # noqa: B902 - any failure of one bag must not stop the others
        record = failed_record(task, one_line(exc))
        record['processing_s'] = time.perf_counter() - started
    return record


def load_done(task):
    """Return the bag's record if its outputs are complete and match its input, else None."""
    try:
        record = json.loads(task.record_path.read_text(encoding='utf-8'))
    except (OSError, ValueError):
        return None
    if not isinstance(record, dict) or record.get('schema') != RECORD_SCHEMA or record.get(
            'status') != 'ok' or record.get('digest') != task.settings.digest():
        return None
    try:
        if record.get('identity') != bag_identity(task.input):
            return None
    except OSError:
        return None
    if not task.settings.summary_only and not (
            record.get('force_bag') == task.name
            and (task.force_bag / 'metadata.yaml').is_file()):
        return None
    return record


def table_rows(record):
    """Return the table rows of one record: the bag row, then its kilometre rows."""
    common = {'bag': record['bag'], 'status': record['status'], 'error': record['error'],
              'input': record['input'], 'params_digest': record['digest'],
              'version': record['version']}
    rows = [dict.fromkeys(COLUMNS)]
    rows[0].update(common, scope='bag', **record.get('bag_row', {}))
    for numbers in record.get('km_rows', ()):
        row = dict.fromkeys(COLUMNS)
        row.update(common, scope='km', **numbers)
        rows.append(row)
    return rows


class FleetRun:
    """What :func:`run_tasks` did: records in task order, and how many were skipped."""

    def __init__(self, records, skipped):
        """Keep the outcome."""
        self.records = records
        self.skipped = skipped

    @property
    def failed(self):
        """Return the failed records."""
        return [record for record in self.records if record['status'] != 'ok']

    def rows(self):
        """Return every table row, bag by bag in task order."""
        return [row for record in self.records for row in table_rows(record)]


def run_tasks(tasks, client=None, redo=False, on_done=None):
    """
    Do every task not already done, on ``client`` (Dask) or, if None, here one by one.

    Parameters
    ----------
    tasks : list of BagTask
        The bags, as :func:`make_tasks` returns them.
    client : dask.distributed.Client, optional
        Where to run; None runs serially in this process (the reference path).
    redo : bool
        Ignore existing records and do every bag again.
    on_done : callable, optional
        Called as ``on_done(task, record, skipped)`` as each bag finishes or is skipped.

    Returns
    -------
    FleetRun

    """
    records, todo = {}, []
    for task in tasks:
        done = None if redo else load_done(task)
        if done is None:
            todo.append(task)
            continue
        records[task.name] = done
        if on_done is not None:
            on_done(task, done, True)
    for index, record in run_each(process_one, todo, client, 'vt-process', _worker_failed):
        records[todo[index].name] = record
        if on_done is not None:
            on_done(todo[index], record, False)
    return FleetRun([records[task.name] for task in tasks], len(tasks) - len(todo))


def _worker_failed(task, exc):
    """Return the record of a bag whose worker failed (a worker lost: KilledWorker)."""
    return failed_record(task, f'worker failed: {type(exc).__name__}: {one_line(exc)}')
