"""
Two hosts: source and dynamics node in one network namespace, monitor in another, over veth.

The namespaces, the veth pair and the /30 addresses exist only inside what this test creates
(:class:`vt_dynamics.testing.netns.TwoHostNetwork`), and are deleted in a finaliser. DDS runs
over UDP only, so the forces really cross the link (the veth byte counters prove it). The
loss is counted by a collector in the monitor's namespace, which writes what it received to
a file.
"""

import sys
import textwrap

import numpy as np
import pytest

from vt_dynamics.analysis.measure import count_loss
from vt_dynamics.model.profile_source import build_profile, build_schedule, relative_stamps_ns
from vt_dynamics.ros.domain import isolated_ros_env
from vt_dynamics.ros.processes import console_script, NodeProcess, ros_args
from vt_dynamics.testing.hil import reference_run
from vt_dynamics.testing.netns import namespace_support, TwoHostNetwork


SOURCE = {'track': 'low', 'seed': 21, 'spacing_m': 0.25, 'length_m': 400.0,
          'speed_mps': 250.0 / 3.6, 'stamp_origin_s': 100.0, 'time_scale': 1.0,
          'wait_for_subscribers': 1, 'exit_when_done': True}

COLLECTOR = textwrap.dedent("""
    import os, sys, time
    import numpy as np
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from geometry_msgs.msg import WrenchStamped
    out_path, expected, timeout_s = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
    rclpy.init()
    node = rclpy.create_node('netns_collector')
    stamps = [[] for _ in range(4)]
    receive = [[] for _ in range(4)]
    def make(axle):
        def on_message(message):
            receive[axle].append(time.monotonic_ns())
            stamps[axle].append(message.header.stamp.sec * 10**9 + message.header.stamp.nanosec)
        return on_message
    qos = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
    subscriptions = [node.create_subscription(WrenchStamped, f'/wheel_force/axle_{a + 1}',
                                              make(a), qos) for a in range(4)]
    executor = EventsExecutor()
    executor.add_node(node)
    deadline = time.monotonic() + timeout_s
    announced = False
    while time.monotonic() < deadline and min(len(s) for s in stamps) < expected:
        executor.spin_once(timeout_sec=0.05)
        if not announced and all(s.get_publisher_count() >= 1 for s in subscriptions):
            print('matched', flush=True)
            announced = True
    end = time.monotonic() + 0.5
    while time.monotonic() < end:  # duplicates, if any, would arrive now
        executor.spin_once(timeout_sec=0.05)
    temporary = out_path + '.part.npz'
    np.savez(temporary, **{f'stamps_{a}': np.array(stamps[a], dtype=np.int64)
                           for a in range(4)},
             **{f'receive_{a}': np.array(receive[a], dtype=np.int64) for a in range(4)})
    os.replace(temporary, out_path)
    print('written', [len(s) for s in stamps], flush=True)
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
""")


@pytest.fixture
def network():
    supported, reason = namespace_support()
    if not supported:
        pytest.skip(f'cannot create network namespaces: {reason}')
    net = TwoHostNetwork().create()
    yield net
    net.delete()


def expected_input():
    """Return (stamps_ns, chainage_m, z_up_m) exactly as the source publishes them."""
    profile_keys = ('track', 'seed', 'spacing_m', 'length_m')
    chainage, z_up = build_profile(**{key: SOURCE[key] for key in profile_keys})
    schedule = build_schedule(SOURCE['speed_mps'], None, float(chainage[0]))
    stamps = int(SOURCE['stamp_origin_s'] * 1e9) + relative_stamps_ns(schedule, chainage)
    return stamps, chainage, z_up


def test_forces_cross_the_link_without_loss(network, tmp_path):
    reference = reference_run(expected_input())
    assert reference.count > 5000
    base = isolated_ros_env()
    env_a, env_b = network.ros_env(base, 'a'), network.ros_env(base, 'b')
    started = []

    def start(side, arguments, env, name):
        node = NodeProcess(network.ip, network.command(side, arguments)[1:], env=env,
                           log_path=tmp_path / f'{name}.log')
        started.append(node)
        return node.start()

    out_path = tmp_path / 'collected.npz'
    try:
        dynamics = start('a', [console_script('dynamics_node')], env_a, 'dynamics_node')
        monitor = start('b', [console_script('force_monitor')], env_b, 'force_monitor')
        collector = start('b', [sys.executable, '-c', COLLECTOR, out_path, reference.count,
                                60.0], env_b, 'collector')
        dynamics.wait_for_log('ready: ', timeout_s=30.0)
        monitor.wait_for_log('ready: ', timeout_s=30.0)
        collector.wait_for_log('matched', timeout_s=30.0)
        rx_before, _ = network.link_bytes('b')
        source = start('a', [console_script('irregularity_source'), *ros_args(SOURCE)],
                       env_a, 'irregularity_source')
        assert source.wait(timeout_s=60.0) == 0, source.log_text()
        assert collector.wait(timeout_s=60.0) == 0, collector.log_text()
        rx_after, _ = network.link_bytes('b')
        assert dynamics.is_running() and monitor.is_running()
    finally:
        for node in started:
            node.stop()
    collected = np.load(out_path)
    for axle in range(4):
        stamps = collected[f'stamps_{axle}']
        loss = count_loss(stamps, int(reference.stamps_ns[0]), 1_000_000, reference.count)
        assert (loss.missing, loss.duplicates, loss.off_grid) == (0, 0, 0), (axle, loss)
        np.testing.assert_array_equal(stamps, reference.stamps_ns)
    # Four WrenchStamped of >= 60 bytes of CDR per step came in over the veth.
    assert rx_after - rx_before > 4 * 60 * reference.count, (rx_before, rx_after)
