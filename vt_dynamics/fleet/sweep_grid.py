"""
A parameter sweep on a ``dask.distributed`` cluster, or here.

The grid is :mod:`vt_dynamics.studies.parameter_sweep`.

The curves of the sweep are grouped into tasks of about :data:`TASK_CASES` sigma_Q
evaluations (a best-damping search counts
:data:`~vt_dynamics.studies.parameter_sweep.BEST_SEARCH_CASES`):
a case costs 2-4 ms at 3000 integration points, so a task is some 0.1-0.5 s, where Dask's
~1 ms per task is lost in the noise, yet a sweep of thousands of cases still makes enough
tasks to keep every worker busy to the end (at least :data:`TASKS_PER_WORKER` per worker when
the sweep is large enough). A curve is never split, because its damping values share one FRF
assembly per speed. The serial path runs the very same tasks in this process; as every curve
depends on nothing else, the table is the same bit for bit whatever the grouping or the
cluster.
"""

import math
import time

from vt_dynamics.fleet.cluster import run_each
from vt_dynamics.studies.parameter_sweep import curve_rows, evaluate_curves

#: Target work of one task in sigma_Q evaluations at 3000 points (scaled by n_points).
TASK_CASES = 100
#: Tasks per worker aimed at when the sweep is large enough (load balance at the end).
TASKS_PER_WORKER = 4


def plan_tasks(curves, target_cost):
    """
    Group consecutive curves into tasks of at least ``target_cost`` (the last may be less).

    Returns
    -------
    list of list of int
        Curve indices of each task, in order.

    """
    tasks, current, cost = [], [], 0
    for index, curve in enumerate(curves):
        current.append(index)
        cost += curve.cost
        if cost >= target_cost:
            tasks.append(current)
            current, cost = [], 0
    if current:
        tasks.append(current)
    return tasks


def task_cost(curves, n_points, workers):
    """Return the target cost of a task for ``workers`` workers (see the module docstring)."""
    target = TASK_CASES * 3000.0 / max(int(n_points), 1)
    total = sum(curve.cost for curve in curves)
    return max(1.0, min(target, total / (TASKS_PER_WORKER * max(int(workers), 1))))


def run_sweep(spec, client=None, progress=None):
    """
    Compute every case of ``spec``; return the table rows in case order.

    Parameters
    ----------
    spec : SweepSpec
        The sweep.
    client : dask.distributed.Client, optional
        Where to run the tasks; None runs them one after the other in this process.
    progress : callable, optional
        ``progress(cases_done, cases_total)``, called as tasks finish.

    Returns
    -------
    tuple
        (rows, tasks): the rows (dicts,
        :func:`vt_dynamics.studies.parameter_sweep.curve_rows`) and the
        number of tasks the curves were grouped into.

    """
    curves = spec.curves()
    workers = 1 if client is None else max(1, len(client.scheduler_info().get('workers', {})))
    tasks = plan_tasks(curves, task_cost(curves, spec.n_points, workers))
    report = progress if progress is not None else (lambda done, total: None)
    total = spec.case_count
    done = 0
    report(done, total)
    results = [None] * len(tasks)
    groups = [[curves[i] for i in indices] for indices in tasks]
    for number, outcome in run_each(evaluate_curves, groups, client, 'vt-sweep'):
        results[number] = outcome
        done += sum(len(curve.damping_ratios) for curve in groups[number])
        report(done, total)
    rows = []
    for indices, outcome in zip(tasks, results):
        for index, result in zip(indices, outcome):
            rows.extend(curve_rows(spec, curves[index], result))
    return rows, len(tasks)


def eta_s(started_s, done, total, now_s=None):
    """Return the estimated time left [s] from the rate so far (NaN before any progress)."""
    now_s = time.monotonic() if now_s is None else now_s
    if done <= 0:
        return math.nan
    return (now_s - started_s) * (total - done) / done
