"""
pytest fixtures of the HIL test kit.

Load them with ``pytest_plugins = ['vt_dynamics.testing.fixtures']`` in a ``conftest.py``:

* ``ros_env``: environment dict for child processes on a fresh isolated domain
  (``int(ros_env['ROS_DOMAIN_ID'])`` is the domain); also makes this process use localhost
  discovery.
* ``ros_probe``: a :class:`~vt_dynamics.testing.probe.RosProbe` on that domain, closed after
  the test.
* ``start_node``: ``start_node(executable, args=(), **kwargs)``
  starts a :class:`~vt_dynamics.ros.processes.NodeProcess` on that domain, logging to
  ``tmp_path/<executable>-<n>.log``; every node is stopped after the test and anything still
  running is killed at session end.

Under pytest-xdist each worker takes its own share of the domain range
(:func:`~vt_dynamics.ros.domain.worker_domain_range`), so parallel tests never share a domain.
"""

import os

import pytest

from vt_dynamics.ros.domain import (DOMAIN_RANGE_VARIABLE, isolated_ros_env,
                                    use_localhost_discovery, worker_domain_range)
from vt_dynamics.ros.processes import kill_all, NodeProcess
from vt_dynamics.testing.probe import RosProbe


def pytest_configure(config):
    """On a pytest-xdist worker (``gw<N>``), narrow the domain range to that worker's share."""
    worker = os.environ.get('PYTEST_XDIST_WORKER', '')
    workers = os.environ.get('PYTEST_XDIST_WORKER_COUNT')
    if worker.startswith('gw') and workers:
        share = worker_domain_range(int(worker[2:]), int(workers))
        os.environ[DOMAIN_RANGE_VARIABLE] = f'{share.start}-{share.stop - 1}'


@pytest.fixture(scope='session', autouse=True)
def _vt_dynamics_kill_nodes_at_session_end():
    yield
    kill_all()


@pytest.fixture
def ros_env():
    """Provide the environment for child processes on a fresh ROS domain (localhost only)."""
    use_localhost_discovery()
    return isolated_ros_env()


@pytest.fixture
def ros_probe(ros_env):
    """Provide a RosProbe on the domain of ``ros_env``, closed after the test."""
    probe = RosProbe(domain_id=int(ros_env['ROS_DOMAIN_ID']))
    yield probe
    probe.close()


@pytest.fixture
def start_node(ros_env, tmp_path):
    """Start NodeProcess-es on the domain of ``ros_env``; all are stopped after the test."""
    started = []

    def start(executable=None, args=(), **kwargs):
        kwargs.setdefault('env', ros_env)
        label = (executable or 'python').replace('/', '_')
        kwargs.setdefault('log_path', tmp_path / f'{label}-{len(started)}.log')
        node = NodeProcess(executable, args, **kwargs)
        started.append(node)
        return node.start()

    yield start
    for node in started:
        node.stop()
