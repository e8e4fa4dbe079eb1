"""
Isolated ROS 2 environments for tests: a fresh domain id per test, localhost-only discovery.

Domain ids come from the range in the environment variable ``VT_DYNAMICS_TEST_DOMAINS``
(``'FIRST-LAST'``, inclusive, default ``'1-100'``); in one process an id is handed out again
only after every other id of the range was, so concurrent test sessions stay apart when each
is given its own range.
"""

import os
import sys
import threading

DOMAIN_RANGE_VARIABLE = 'VT_DYNAMICS_TEST_DOMAINS'
DEFAULT_DOMAIN_RANGE = '1-100'
#: ROS 2 accepts domain ids 0..101 on Linux with the default port mapping.
VALID_DOMAIN_IDS = range(0, 102)
#: Extra wait once one side of a DDS match is seen, for the other side to match too [s].
MATCH_SETTLE_S = 0.2

_lock = threading.Lock()
#: Ids handed out, least recently first (a dict keeps insertion order).
_used_domain_ids = {}


def domain_range(text=None):
    """
    Parse a domain range ``'FIRST-LAST'`` (or a single id) into a ``range``.

    Parameters
    ----------
    text : str, optional
        Range; defaults to ``$VT_DYNAMICS_TEST_DOMAINS`` or ``'1-100'``.

    Raises
    ------
    ValueError
        Malformed range, or ids outside 0..101.

    """
    if text is None:
        text = os.environ.get(DOMAIN_RANGE_VARIABLE) or DEFAULT_DOMAIN_RANGE
    first, _, last = text.strip().partition('-')
    try:
        first_id = int(first)
        last_id = int(last) if last else first_id
    except ValueError:
        raise ValueError(f'{DOMAIN_RANGE_VARIABLE}={text!r} is not FIRST-LAST '
                         '(integers, e.g. 10-39)') from None
    if not (VALID_DOMAIN_IDS.start <= first_id <= last_id < VALID_DOMAIN_IDS.stop):
        raise ValueError(f'{DOMAIN_RANGE_VARIABLE}={text!r} must satisfy '
                         f'0 <= FIRST <= LAST <= {VALID_DOMAIN_IDS.stop - 1}')
    return range(first_id, last_id + 1)


def worker_domain_range(worker, workers, text=None):
    """
    Return the share of :func:`domain_range` of parallel test worker ``worker`` of ``workers``.

    The shares are disjoint and together cover the range (the first ones one id longer when
    it does not divide evenly), so tests on different pytest-xdist workers never share an id.

    Raises
    ------
    ValueError
        ``worker`` not in ``0 .. workers - 1``, or fewer ids than workers.

    """
    ids = domain_range(text)
    if not 0 <= worker < workers:
        raise ValueError(f'worker {worker!r} of {workers!r}: must be 0 .. {workers - 1}')
    if len(ids) < workers:
        raise ValueError(f'{DOMAIN_RANGE_VARIABLE}: {len(ids)} domain id(s) for {workers} '
                         'parallel test workers')
    size, extra = divmod(len(ids), workers)
    first = ids.start + worker * size + min(worker, extra)
    return range(first, first + size + (worker < extra))


def allocate_domain_id(text=None):
    """
    Return a domain id from :func:`domain_range`, the least recently handed out one last.

    Ids not yet returned in this process come first, in order from a place in the range given
    by the process id; once all are used, the one
    handed out longest ago is recycled (its test finished long before: a suite runs its tests
    one after another, and ROS allows only 102 domain ids).
    """
    ids = domain_range(text)
    # Each process starts at its own place in the range (by pid), so that test sessions running
    # at the same time without ranges of their own rarely meet on a domain.
    start = os.getpid() % len(ids)
    with _lock:
        for domain_id in list(ids[start:]) + list(ids[:start]):
            if domain_id not in _used_domain_ids:
                _used_domain_ids[domain_id] = None
                return domain_id
        # Every id of the range is used: recycle the least recently handed out one.
        domain_id = next(used for used in _used_domain_ids if used in ids)
        del _used_domain_ids[domain_id]
        _used_domain_ids[domain_id] = None
        return domain_id


def isolated_ros_env(domain_id=None, base=None):
    """
    Return an environment dict for child processes on an isolated ROS domain.

    Parameters
    ----------
    domain_id : int, optional
        Domain to use; allocated with :func:`allocate_domain_id` when omitted.
    base : mapping, optional
        Environment to start from (default ``os.environ``).

    Returns
    -------
    dict
        ``base`` plus ``ROS_DOMAIN_ID``, ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``,
        ``AMENT_PREFIX_PATH`` (``sys.prefix`` when unset) and ``PYTHONUNBUFFERED=1``.

    """
    env = dict(os.environ if base is None else base)
    if domain_id is None:
        domain_id = allocate_domain_id()
    env['ROS_DOMAIN_ID'] = str(int(domain_id))
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.pop('ROS_STATIC_PEERS', None)
    if not env.get('AMENT_PREFIX_PATH'):
        env['AMENT_PREFIX_PATH'] = sys.prefix
    env['PYTHONUNBUFFERED'] = '1'
    return env


def use_localhost_discovery():
    """Restrict DDS discovery of rclpy contexts created later in this process to localhost."""
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    if not os.environ.get('AMENT_PREFIX_PATH'):
        os.environ['AMENT_PREFIX_PATH'] = sys.prefix
