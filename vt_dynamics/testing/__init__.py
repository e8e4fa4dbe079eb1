"""
Hardware-in-the-loop style integration-test kit (pytest fixtures and helpers).

Import the pieces from here::

    from vt_dynamics.testing import (NodeProcess, RosProbe, count_loss, isolated_ros_env,
                                     latency_stats, period_jitter, real_time_factor)

and load the fixtures (``ros_env``, ``ros_probe``, ``start_node``) in a ``conftest.py`` with
``pytest_plugins = ['vt_dynamics.testing.fixtures']``. rclpy is imported lazily, so the
measurement functions work without ROS. What the product shares with the kit (node
processes, domains, the background node) lives in :mod:`vt_dynamics.ros`; the measurements in
:mod:`vt_dynamics.analysis.measure`.
"""

from vt_dynamics.analysis.measure import (count_loss, latency_stats, period_jitter,
                                          real_time_factor)
from vt_dynamics.ros.domain import allocate_domain_id, isolated_ros_env

__all__ = ['allocate_domain_id', 'count_loss', 'isolated_ros_env', 'latency_stats',
           'NodeProcess', 'period_jitter', 'real_time_factor', 'RosProbe']


def __getattr__(name):
    if name == 'NodeProcess':
        from vt_dynamics.ros.processes import NodeProcess
        return NodeProcess
    if name == 'RosProbe':
        from vt_dynamics.testing.probe import RosProbe
        return RosProbe
    raise AttributeError(name)
