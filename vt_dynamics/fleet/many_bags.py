"""
The many-bag run of ``vt-dynamics process --out-dir DIR IN...``, from inputs to the table.

:func:`run_fleet` expands the inputs, makes one task per bag (:func:`.batch.make_tasks`), runs
them here one by one (``workers=0``) or on a ``dask.distributed`` cluster (a local one of
worker processes, or an existing one at ``scheduler``) through :func:`.batch.run_tasks`, and
writes the summary table from the records. The CLI checks the options, prints the progress
and the summary.
"""

from dataclasses import dataclass
from pathlib import Path
import sys

from vt_dynamics.fleet.batch import FleetSettings, make_tasks, run_tasks
from vt_dynamics.fleet.cluster import dask_client
from vt_dynamics.fleet.inputs import expand_inputs
from vt_dynamics.fleet.tables import write_table


@dataclass(frozen=True)
class FleetJob:
    """
    One many-bag run.

    ``inputs`` are bag folders, .mcap/.db3 files, folders searched for bags, globs or
    @LIST.txt; ``out_dir`` receives the force bags and records, ``table`` is the summary
    table (.parquet or .csv); every bag is processed with ``settings``. The bags run on the
    Dask scheduler at ``scheduler``, or on a local cluster of ``workers`` processes (None: one
    per core; 0: here, one by one, without Dask); ``redo`` ignores existing records.
    """

    inputs: tuple
    out_dir: Path
    table: Path
    settings: FleetSettings
    scheduler: str = None
    workers: int = None
    redo: bool = False


def run_fleet(job, progress=None, announce=None):
    """
    Run every bag of ``job`` and write its table.

    Parameters
    ----------
    job : FleetJob
        The run.
    progress : callable, optional
        ``progress(tasks)`` returns the ``on_done(task, record, skipped)`` callback of
        :func:`.batch.run_tasks`.
    announce : callable, optional
        Called with one line saying where the bags run (default: printed on stderr).

    Returns
    -------
    tuple
        (tasks, :class:`.batch.FleetRun`).

    Raises
    ------
    FleetError
        The cluster cannot be started or reached.

    """
    if announce is None:
        def announce(line):
            print(line, file=sys.stderr)
    out_dir = Path(job.out_dir)
    tasks = make_tasks(expand_inputs(job.inputs, exclude=[out_dir]), out_dir, job.settings)
    out_dir.mkdir(parents=True, exist_ok=True)
    on_done = progress(tasks) if progress is not None else None
    if job.workers == 0:
        announce(f'{len(tasks)} bag(s), serial in this process')
        run = run_tasks(tasks, None, redo=job.redo, on_done=on_done)
    else:
        with dask_client(job.scheduler, job.workers) as client:
            count = len(client.scheduler_info().get('workers', {}))
            where = job.scheduler or 'a local cluster'
            announce(f'{len(tasks)} bag(s) on {where} of {count} Dask worker(s)')
            run = run_tasks(tasks, client, redo=job.redo, on_done=on_done)
    write_table(run.rows(), job.table)
    return tasks, run
