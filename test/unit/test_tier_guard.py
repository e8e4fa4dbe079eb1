"""The unit tier's boundary (test/unit/conftest.py) holds: ROS, node processes, sleeps raise."""

import subprocess
import sys
import time

import pytest

from vt_dynamics.ros.processes import NodeProcess


def test_rclpy_init_raises_in_this_process(unit_guard):
    rclpy = pytest.importorskip('rclpy')
    with pytest.raises(unit_guard.Violation, match='rclpy context'):
        rclpy.init()
    with pytest.raises(unit_guard.Violation, match='rclpy context'):
        rclpy.context.Context().init()
    assert len(unit_guard.take()) == 2


def test_a_child_python_creating_an_rclpy_context_fails(unit_guard):
    pytest.importorskip('rclpy')
    code = 'import rclpy\ntry:\n    rclpy.init()\nexcept RuntimeError:\n    pass\n'
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stderr  # the child caught it: still recorded
    taken = unit_guard.take()
    assert len(taken) == 1 and 'rclpy context' in taken[0], taken


@pytest.mark.parametrize('command', [['dynamics_node'], ['/usr/bin/ros2', 'topic', 'list'],
                                     [sys.executable, '-m', 'vt_dynamics.nodes.force_monitor']])
def test_starting_a_node_raises(unit_guard, command):
    with pytest.raises(unit_guard.Violation, match='node process'):
        subprocess.Popen(command)
    assert len(unit_guard.take()) == 1


def test_node_process_of_the_kit_raises(unit_guard, tmp_path):
    with pytest.raises(unit_guard.Violation, match='node process'):
        NodeProcess('irregularity_source', log_path=tmp_path / 'log').start()
    assert len(unit_guard.take()) == 1


def test_sleep_raises(unit_guard):
    with pytest.raises(unit_guard.Violation, match='sleep'):
        time.sleep(0.01)
    assert len(unit_guard.take()) == 1


def test_a_plain_child_process_runs(unit_guard):
    result = subprocess.run([sys.executable, '-c', 'print(6 * 7)'], capture_output=True,
                            text=True, timeout=60, check=True)
    assert result.stdout.strip() == '42'
    assert unit_guard.take() == []
