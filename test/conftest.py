"""
Shared pytest configuration: the HIL test-kit fixtures and the tier markers.

A test's tier is the folder it lives in, and its marker is set here, never by hand:

* ``test/unit/`` -> ``unit``: no ROS process, no ``rclpy.init``, no sleeps (enforced by
  ``test/unit/conftest.py``); ``slow`` marks the few unit checks that need a long simulated
  run (``make test-fast`` skips them, ``make test`` runs them);
* ``test/ros/`` -> ``ros``: live nodes over DDS, each test on its own ``ROS_DOMAIN_ID``;
* ``test/system/`` -> ``system``: the demo, whole chains, colcon builds, Dask clusters, netns;
* ``test/lint/`` -> ``linter``.

A test file outside these folders is an error. ``timing`` (set by hand) marks the tests that
measure real-time pace or CPU share: ``make test`` runs them alone, after the parallel run.

``make test`` runs pytest twice; with ``VT_DYNAMICS_DURATIONS_FILE`` set, each run adds its
test durations to that JSON file, and with ``VT_DYNAMICS_SLOWEST=N`` the run prints the N
slowest of all runs so far.
"""

import json
import os
from pathlib import Path

from hypothesis import settings
import pytest

pytest_plugins = ['vt_dynamics.testing.fixtures']

# Property-based tests (hypothesis): 'ci', the default, is reproducible (derandomize: the same
# examples on every run, no example database written) and bounded in examples; no per-example
# deadline, which a busy machine would turn into false failures. 'dev' explores: random
# examples, more of them (HYPOTHESIS_PROFILE=dev or --hypothesis-profile=dev).
settings.register_profile('ci', derandomize=True, database=None, deadline=None,
                          max_examples=40, print_blob=False)
settings.register_profile('dev', max_examples=300, deadline=None)
settings.load_profile(os.environ.get('HYPOTHESIS_PROFILE', 'ci'))

TEST_DIR = Path(__file__).resolve().parent
#: Folder under test/ -> the marker its tests get.
TIER_MARKERS = {'unit': 'unit', 'ros': 'ros', 'system': 'system', 'lint': 'linter'}


def tier_of(path):
    """Return the tier marker of the test file at ``path`` (None: not in a tier folder)."""
    try:
        parts = Path(path).resolve().relative_to(TEST_DIR).parts
    except ValueError:
        return None
    return TIER_MARKERS.get(parts[0]) if len(parts) > 1 else None


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Mark every test by its folder (before ``-m`` selects), refuse tests outside a tier."""
    misplaced = set()
    for item in items:
        tier = tier_of(item.path)
        if tier is None:
            misplaced.add(str(item.path))
            continue
        item.add_marker(tier)
    if misplaced:
        raise pytest.UsageError(
            'tests outside the tier folders test/{unit,ros,system,lint}/: '
            + ', '.join(sorted(misplaced)))
    # The longest files first: the two xdist workers (``--dist loadfile
    # --no-loadscope-reorder``) take files in this order, so no long file starts last and
    # leaves one worker running it alone at the end. Only the order changes.
    rank = {name: index for index, name in enumerate(LONGEST_FILES_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


#: Test files of more than about 40 s each on the 2-core CI machine (``make test`` prints the
#: slowest tests), longest first.
LONGEST_FILES_FIRST = (
    'test_study_cli.py', 'test_lossless.py', 'test_restarts.py', 'test_tls_link.py',
    'test_docs.py', 'test_hil.py', 'test_dynamics_node.py', 'test_estimate_demo.py',
    'test_replay_record.py', 'test_partition.py', 'test_force_monitor.py', 'test_ride_comfort.py',
    'test_demo.py')


_durations = {}


def pytest_runtest_logreport(report):
    """Sum each test's setup, call and teardown time (on the xdist controller: all workers)."""
    if os.environ.get('VT_DYNAMICS_DURATIONS_FILE') and 'PYTEST_XDIST_WORKER' not in os.environ:
        _durations[report.nodeid] = _durations.get(report.nodeid, 0.0) + report.duration


def pytest_terminal_summary(terminalreporter):
    """Add this run's durations to the file; print the slowest of all runs when asked."""
    path = os.environ.get('VT_DYNAMICS_DURATIONS_FILE')
    if not path or 'PYTEST_XDIST_WORKER' in os.environ:
        return
    durations = {}
    if os.path.exists(path):
        with open(path, encoding='utf-8') as stream:
            durations = json.load(stream)
    durations.update(_durations)
    with open(path, 'w', encoding='utf-8') as stream:
        json.dump(durations, stream)
    count = int(os.environ.get('VT_DYNAMICS_SLOWEST') or 0)
    if count:
        terminalreporter.write_sep('=', f'{count} slowest tests of the whole suite '
                                   '(setup + call + teardown)')
        for nodeid, seconds in sorted(durations.items(), key=lambda item: -item[1])[:count]:
            terminalreporter.write_line(f'{seconds:8.2f}s {nodeid}')
