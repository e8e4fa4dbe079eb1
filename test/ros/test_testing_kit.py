"""Tests of the HIL test kit: isolated env, NodeProcess, RosProbe, measurement functions."""

import math
import signal
import textwrap

import numpy as np
import psutil
import pytest

from vt_dynamics.testing import measure
from vt_dynamics.testing.node_process import NodeProcess, ros_args, running_processes
from vt_dynamics.testing.ros_env import (allocate_domain_id, domain_range, isolated_ros_env)

PUBLISHER_CODE = textwrap.dedent("""
    import signal, sys, time
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from std_msgs.msg import Int32
    if 'ignore-sigint' in sys.argv:
        rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    else:
        rclpy.init()
    node = rclpy.create_node('kit_publisher')
    publisher = node.create_publisher(Int32, '/kit/count', 10)
    count = [0]
    def tick():
        message = Int32(); message.data = count[0]; count[0] += 1
        publisher.publish(message)
    node.create_timer(0.01, tick)
    print('publisher up', flush=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        print('publisher down', flush=True)
        node.destroy_node()
        rclpy.try_shutdown()
""")


def test_domain_ids_unique_and_in_range(monkeypatch):
    monkeypatch.setenv('VT_DYNAMICS_TEST_DOMAINS', '10-39')
    ids = [allocate_domain_id() for _ in range(3)]
    assert len(set(ids)) == 3
    assert all(10 <= domain_id <= 39 for domain_id in ids)
    env = isolated_ros_env()
    assert int(env['ROS_DOMAIN_ID']) not in ids
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert env['PYTHONUNBUFFERED'] == '1'
    assert env['AMENT_PREFIX_PATH']


def test_domain_range_parsing_and_exhaustion():
    assert domain_range('10-12') == range(10, 13)
    assert domain_range('7') == range(7, 8)
    for bad in ('a-b', '5-2', '90-120'):
        with pytest.raises(ValueError, match='VT_DYNAMICS_TEST_DOMAINS'):
            domain_range(bad)
    # Bookkeeping only (no DDS on it): ids outside the range used by the ROS tests. Once all
    # are used, the least recently handed out comes back first.
    assert [allocate_domain_id('100-101') for _ in range(2)] == [100, 101]
    assert [allocate_domain_id('100-101') for _ in range(3)] == [100, 101, 100]


def test_ros_args_formatting():
    assert ros_args({'rate_hz': 2.0, 'enable': True, 'name': 'a', 'gains': [1.0, 2]},
                    params_file='p.yaml', remaps={'in': 'out'}) == [
        '--ros-args', '-p', 'rate_hz:=2.0', '-p', 'enable:=true', '-p', 'name:=a',
        '-p', 'gains:=[1.0, 2]', '--params-file', 'p.yaml', '-r', 'in:=out']
    assert ros_args() == []


def test_child_publisher_seen_and_stopped_by_sigint(ros_probe, start_node):
    counts = ros_probe.collect('/kit/count', 'std_msgs/msg/Int32', qos=10)
    node = start_node(code=PUBLISHER_CODE)
    node.wait_for_log('publisher up', timeout_s=20)
    assert counts.wait_for(5, timeout_s=20), node.log_text()
    data = [message.data for message in counts.messages()]
    assert data == sorted(data)
    assert node.rss_bytes() > 1_000_000
    assert 0.0 <= node.cpu_percent(0.2) < 200.0
    pid = node.pid
    assert node.stop(timeout_s=10) == 0
    assert 'publisher down' in node.log_text()
    assert not psutil.pid_exists(pid) or psutil.Process(pid).status() == psutil.STATUS_ZOMBIE
    assert node not in running_processes()


def test_node_ignoring_sigint_is_killed(ros_env, tmp_path):
    node = NodeProcess(code=PUBLISHER_CODE, args=['ignore-sigint'], env=ros_env,
                       log_path=tmp_path / 'stubborn.log')
    with node:
        node.wait_for_log('publisher up', timeout_s=20)
    # SIGINT ignored; SIGTERM kills it (rclpy handlers off, Python default for SIGTERM).
    assert node.returncode == -signal.SIGTERM
    assert 'publisher down' not in node.log_text()
    assert not node.is_running()


def test_wait_for_log_reports_exit(tmp_path):
    node = NodeProcess(code='print("hello"); raise SystemExit(3)', log_path=tmp_path / 'x.log')
    with node:
        with pytest.raises(TimeoutError, match='exited with 3'):
            node.wait_for_log('never printed', timeout_s=10)
    assert node.returncode == 3


def test_count_loss_hand_computed():
    t0_ns, dt_ns = 1_000, 500
    stamps = [t0_ns + k * dt_ns for k in (0, 1, 3, 3, 6)] + [t0_ns + 2 * dt_ns + 200]
    report = measure.count_loss(stamps, t0_ns, dt_ns, n_expected=8)
    # k=2.4 rounds to 2 but lies 200 ns > dt/4 = 125 ns off the grid.
    assert report.expected == 8
    assert report.received == 6
    assert report.duplicates == 1
    assert report.off_grid == 1
    assert report.missing_k.tolist() == [4, 5, 7]
    assert report.missing == 3
    assert measure.count_loss(stamps, t0_ns, dt_ns).expected == 7


def test_latency_stats_hand_computed():
    send = {k: 1_000_000 * k for k in range(5)}
    latency_ms = [1.0, 2.0, 3.0, 4.0]
    receive = {k: send[k] + int(latency_ms[k] * 1e6) for k in range(4)}
    receive['unknown'] = 0
    stats = measure.latency_stats(send, receive)
    assert stats.count == 4
    assert stats.unmatched == 1
    assert stats.p50_s == pytest.approx(2.5e-3, abs=1e-12)
    # linear interpolation: position 0.99 * 3 = 2.97 between 3 ms and 4 ms
    assert stats.p99_s == pytest.approx(3.97e-3, abs=1e-12)
    assert stats.max_s == pytest.approx(4e-3, abs=1e-12)
    assert stats.mean_s == pytest.approx(2.5e-3, abs=1e-12)
    assert math.isnan(measure.latency_stats({1: 0}, {}).p50_s)


def test_period_jitter_hand_computed():
    receive_ns = np.cumsum([0, 10, 12, 8, 10]) * 1_000_000
    stats = measure.period_jitter(receive_ns, nominal_period_s=0.010)
    assert stats.count == 4
    assert stats.mean_period_s == pytest.approx(0.010, abs=1e-12)
    assert stats.std_s == pytest.approx(math.sqrt((0 + 4 + 4 + 0) / 4) * 1e-3, abs=1e-12)
    assert stats.max_deviation_s == pytest.approx(0.002, abs=1e-12)
    with pytest.raises(ValueError, match='at least 2'):
        measure.period_jitter([1])


def test_real_time_factor_hand_computed():
    sim_ns = [0, 1_000_000_000, 2_000_000_000]
    wall_ns = [5_000_000_000, 5_500_000_000, 6_000_000_000]
    assert measure.real_time_factor(sim_ns, wall_ns) == pytest.approx(2.0, rel=1e-12)
    with pytest.raises(ValueError):
        measure.real_time_factor([0, 1], [3, 3])


def test_latest_status_values_takes_the_newest_of_that_name():
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    def array(*statuses):
        message = DiagnosticArray()
        message.status = [DiagnosticStatus(name=name, values=[KeyValue(key='n', value=value)])
                          for name, value in statuses]
        return message
    arrays = [array(('node: a', '1'), ('node: b', '2')), array(('node: a', '3')),
              array(('node: c', '4'))]
    assert measure.latest_status_values(arrays, 'node: a') == {'n': '3'}
    assert measure.latest_status_values(arrays, 'node: b') == {'n': '2'}
    assert measure.latest_status_values(arrays, 'node: x') is None
    assert measure.latest_status_values([], 'node: a') is None
