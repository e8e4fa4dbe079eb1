"""The HIL kit's NodeProcess and RosProbe with real child processes over DDS."""

import signal
import textwrap

import psutil
import pytest

from vt_dynamics.ros.processes import NodeProcess, running_processes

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
