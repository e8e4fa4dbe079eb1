"""
A ``dask.distributed`` client: a local cluster of worker processes, or an existing scheduler.

No scheduler or worker pool of our own: Dask does the scheduling, retries and transfers. The
local cluster uses processes with one thread each, because the engine is CPU-bound numpy code
that holds the GIL between BLAS calls, and BLAS itself is kept to one thread per worker so N
workers use N cores rather than fighting over them.
"""

from contextlib import contextmanager
import logging
import os
import time


class FleetError(RuntimeError):
    """A cluster that cannot be started or reached; the message names the cause."""


#: Environment of local worker processes: one BLAS/OpenMP thread each (see module docstring).
SINGLE_THREADED_ENV = dict.fromkeys(
    ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'), '1')


def default_worker_count():
    """Return the local worker count by default: the cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def _dask_distributed():
    # Imported here: dask is the optional [fleet] extra (the CLI names it when missing).
    from dask import distributed
    return distributed


@contextmanager
def dask_client(scheduler=None, workers=None, timeout_s=30.0):
    """
    Yield a ``dask.distributed.Client``; the local cluster it started is closed on exit.

    Parameters
    ----------
    scheduler : str, optional
        Address of an existing scheduler (``tcp://HOST:8786``); a local cluster otherwise.
    workers : int, optional
        Worker processes of the local cluster (default: :func:`default_worker_count`).
    timeout_s : float
        How long to wait for the scheduler [s].

    """
    distributed = _dask_distributed()
    if scheduler:
        try:
            client = distributed.Client(scheduler, timeout=f'{timeout_s}s')
        except (OSError, TimeoutError) as exc:
            raise FleetError(f'cannot reach the Dask scheduler at {scheduler}: {exc}') from exc
        try:
            yield client
        finally:
            client.close()
        return
    count = default_worker_count() if workers is None else int(workers)
    if count < 1:
        raise FleetError(f'workers = {workers!r} must be at least 1')
    import dask
    # Dask's nannies set MALLOC_TRIM_THRESHOLD_=65536 in their workers; any explicit threshold
    # stops glibc from raising its mmap threshold, so the engine's numpy temporaries (100 kB
    # to MB) become a fresh mmap, page faults included, each time: measured 26 % more CPU for
    # the same sweep in one process (bench_sweep's workers: 37 % more CPU than the serial run
    # with it, 6-22 % without). None removes it (a Dask config rule), glibc's default holds.
    with dask.config.set({'distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_': None}):
        cluster = distributed.LocalCluster(
            n_workers=count, threads_per_worker=1, processes=True, dashboard_address=None,
            silence_logs=logging.ERROR, env=SINGLE_THREADED_ENV)
    try:
        client = distributed.Client(cluster, timeout=f'{timeout_s}s')
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


def run_each(function, items, client=None, name='vt-task', on_error=None):
    """
    Yield ``(index, function(items[index]))`` for every item: here in order, or on Dask.

    The one serial-or-Dask loop of the package (the many-bag run and the parameter sweep):
    without a client the items run one after the other in this process, in order (the
    reference path); with one, each is a task of the cluster and the results come in
    completion order. Unfinished tasks are cancelled when the caller stops early.

    Parameters
    ----------
    function : callable
        Called with one item; picklable for Dask.
    items : sequence
        The inputs.
    client : dask.distributed.Client, optional
        Where to run; None runs here.
    name : str
        Prefix of the Dask task keys (unique per call).
    on_error : callable, optional
        ``on_error(item, exc)`` returns the result of an item whose task failed on the
        cluster (e.g. a worker lost); None re-raises.

    """
    if client is None:
        for index, item in enumerate(items):
            yield index, function(item)
        return
    distributed = _dask_distributed()
    stamp = f'{os.getpid()}-{time.time_ns()}'
    futures = [client.submit(function, item, key=f'{name}-{index}-{stamp}', pure=False)
               for index, item in enumerate(items)]
    numbers = {future.key: index for index, future in enumerate(futures)}
    try:
        for future in distributed.as_completed(futures):
            index = numbers[future.key]
            try:
                result = future.result()
            except Exception as exc:  # noqa: B902 - the caller decides what a failure gives
                if on_error is None:
                    raise
                result = on_error(items[index], exc)
            future.release()
            yield index, result
    finally:
        client.cancel([future for future in futures if not future.done()])
