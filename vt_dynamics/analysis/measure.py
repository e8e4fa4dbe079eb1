"""
Measurements on collected stamps and receive times (pure numpy functions), and diagnostics.

Times are integer nanoseconds (``int64`` arrays or sequences); results are in seconds.
"""

from collections import namedtuple

import numpy as np

from vt_dynamics.contract import STATE_LABEL_SEPARATOR

LossReport = namedtuple('LossReport', 'expected received missing duplicates off_grid missing_k')
LossReport.__doc__ = """
Loss on a stamp grid: ``missing`` grid points never seen (indices ``missing_k``), ``duplicates``
stamps seen more than once, ``off_grid`` stamps farther than dt/4 from any grid point."""

LatencyStats = namedtuple('LatencyStats', 'count unmatched p50_s p99_s max_s mean_s')
LatencyStats.__doc__ = """
Latency [s] over keys present in both inputs; ``unmatched`` = input keys without output."""

JitterStats = namedtuple('JitterStats', 'count mean_period_s std_s max_deviation_s')
JitterStats.__doc__ = """
Receive interval statistics [s]: population std and largest |interval - reference|."""


def _int_array(name, values):
    array = np.asarray(values, dtype=np.int64)
    if array.ndim != 1:
        raise ValueError(f'{name} must be 1-D, got shape {array.shape!r}')
    return array


def count_loss(stamps_ns, t0_ns, dt_ns, n_expected=None):
    """
    Count missing samples of a stream stamped ``t0 + k*dt``.

    Parameters
    ----------
    stamps_ns : array_like of int
        Received stamps [ns], shape (n,), any order.
    t0_ns : int
        Stamp of grid index 0 [ns].
    dt_ns : int
        Grid step [ns], > 0.
    n_expected : int, optional
        Number of grid points sent (k = 0 .. n_expected-1); default: up to the largest k seen.

    Returns
    -------
    LossReport

    """
    if dt_ns <= 0:
        raise ValueError(f'dt_ns must be > 0, got {dt_ns!r}')
    stamps_ns = _int_array('stamps_ns', stamps_ns)
    offsets = stamps_ns - int(t0_ns)
    k = np.floor_divide(offsets + dt_ns // 2, dt_ns)
    off_grid = int(np.count_nonzero(np.abs(offsets - k * dt_ns) > dt_ns / 4))
    if n_expected is None:
        n_expected = int(k.max()) + 1 if k.size else 0
    in_range = k[(k >= 0) & (k < n_expected)]
    unique_k, counts = np.unique(in_range, return_counts=True)
    seen = np.zeros(n_expected, dtype=bool)
    seen[unique_k] = True
    missing_k = np.flatnonzero(~seen)
    return LossReport(expected=int(n_expected), received=int(stamps_ns.size),
                      missing=int(missing_k.size), duplicates=int(np.sum(counts - 1)),
                      off_grid=off_grid, missing_k=missing_k)


def latency_stats(send_ns_by_key, receive_ns_by_key):
    """
    Latency statistics of outputs matched to inputs by a key (e.g. the header stamp).

    Parameters
    ----------
    send_ns_by_key : mapping
        Key -> time the input was sent [ns].
    receive_ns_by_key : mapping
        Key -> time the matching output was received [ns] (same clock).

    Returns
    -------
    LatencyStats
        Percentiles use numpy's default linear interpolation; NaN when nothing matched.

    """
    keys = [key for key in send_ns_by_key if key in receive_ns_by_key]
    latency_s = np.array([receive_ns_by_key[key] - send_ns_by_key[key] for key in keys],
                         dtype=float) * 1e-9
    unmatched = len(send_ns_by_key) - len(keys)
    if not keys:
        nan = float('nan')
        return LatencyStats(0, unmatched, nan, nan, nan, nan)
    return LatencyStats(count=len(keys), unmatched=unmatched,
                        p50_s=float(np.percentile(latency_s, 50)),
                        p99_s=float(np.percentile(latency_s, 99)),
                        max_s=float(latency_s.max()), mean_s=float(latency_s.mean()))


def period_jitter(receive_ns, nominal_period_s=None):
    """
    Jitter of the receive intervals of a periodic stream.

    Parameters
    ----------
    receive_ns : array_like of int
        Receive times [ns], shape (n,), n >= 2, in arrival order.
    nominal_period_s : float, optional
        Reference period [s] for the maximum deviation; default the mean interval.

    Returns
    -------
    JitterStats

    """
    receive_ns = _int_array('receive_ns', receive_ns)
    if receive_ns.size < 2:
        raise ValueError(f'receive_ns needs at least 2 times, got {receive_ns.size}')
    intervals_s = np.diff(receive_ns).astype(float) * 1e-9
    mean_s = float(intervals_s.mean())
    reference_s = mean_s if nominal_period_s is None else float(nominal_period_s)
    return JitterStats(count=int(intervals_s.size), mean_period_s=mean_s,
                       std_s=float(intervals_s.std()),
                       max_deviation_s=float(np.abs(intervals_s - reference_s).max()))


def real_time_factor(sim_ns, wall_ns):
    """
    Real-time factor: simulated time span / wall time span (1.0 = real time).

    Parameters
    ----------
    sim_ns : array_like of int
        Simulated (header) times [ns], shape (n,), n >= 2.
    wall_ns : array_like of int
        Wall (receive) times of the same samples [ns], shape (n,).

    """
    sim_ns = _int_array('sim_ns', sim_ns)
    wall_ns = _int_array('wall_ns', wall_ns)
    if sim_ns.size < 2 or sim_ns.shape != wall_ns.shape:
        raise ValueError(f'sim_ns and wall_ns need the same length >= 2, got {sim_ns.size} '
                         f'and {wall_ns.size}')
    wall_span = int(wall_ns.max() - wall_ns.min())
    if wall_span <= 0:
        raise ValueError('wall_ns spans no time')
    return float(sim_ns.max() - sim_ns.min()) / wall_span


def status_values(status):
    """
    Return a ``diagnostic_msgs/DiagnosticStatus``'s key/value pairs as ``{key: value}``.

    The one reader of diagnostics values (strings, as published); diagnostics are for people
    and aggregators, what a program waits on is on the typed state topics (:func:`state_values`).
    """
    return {pair.key: pair.value for pair in status.values}


def latest_status_values(diagnostic_arrays, name):
    """
    Return the key/value pairs of the newest status called ``name``, or None before one.

    Parameters
    ----------
    diagnostic_arrays : sequence of diagnostic_msgs/DiagnosticArray
        In arrival order (e.g. a probe Collector's ``messages()``).
    name : str
        Full status name, e.g. ``'force_monitor: stream'``.

    Returns
    -------
    dict or None
        ``{key: value}``, values as published (strings).

    """
    for diagnostic_array in reversed(diagnostic_arrays):
        for status in diagnostic_array.status:
            if status.name == name:
                return status_values(status)
    return None


def state_fields(values):
    """
    Return the numeric entries of a status's values as state fields (bools as 0/1).

    What a node publishes on its state topic (:data:`vt_dynamics.contract.STATE_TOPIC`)
    next to the same values in its diagnostics: strings stay in the diagnostics only.

    >>> state_fields({'accepted': 3, 'synchronised': True, 'speed_source': 'parameter'})
    {'accepted': 3.0, 'synchronised': 1.0}
    """
    return {key: float(value) for key, value in values.items()
            if isinstance(value, (bool, int, float)) and not isinstance(value, str)}


def state_values(message):
    """
    Return a state message (``std_msgs/Float64MultiArray``) as ``{field: value}``.

    Counters come back as int, the other fields as float (NaN where unknown).

    Raises
    ------
    ValueError
        The message is not laid out as a state (a label per value).

    """
    labels = message.layout.dim[0].label.split(STATE_LABEL_SEPARATOR) if message.layout.dim \
        else []
    data = list(message.data)
    if len(labels) != len(data):
        raise ValueError(f'a state message has {len(data)} values and {len(labels)} labels')
    return {label: int(value) if float(value).is_integer() else float(value)
            for label, value in zip(labels, data)}


def latest_state(messages):
    """
    Return the newest of state ``messages`` (in arrival order) as a dict, or None before one.

    A consumer waits on this instead of parsing diagnostics strings, e.g.
    ``latest_state(collector.messages())['published_steps']``.
    """
    return state_values(messages[-1]) if messages else None


def state_group(state, group):
    """
    Return the fields of one status of a monitor state, e.g. of ``'axle_1'``.

    >>> state_group({'axle_1/received': 5, 'stream/received': 20}, 'axle_1')
    {'received': 5}
    """
    prefix = group + '/'
    return {key[len(prefix):]: value for key, value in (state or {}).items()
            if key.startswith(prefix)}
