"""
A bare rclpy relay with the dynamics node's message pattern and no model: the rclpy/DDS floor.

It subscribes ``/track/irregularity`` (raw bytes, reliable keep-all, EventsExecutor: the
cheapest path rclpy offers) and, for each input sample, publishes what the dynamics node
publishes for it: one ``wheel_force/batch`` message holding the 1 ms output steps whose stamps
fall in (previous input stamp, this stamp], and, only while somebody reads them, one
``WrenchStamped`` per step on each ``wheel_force/axle_N``. Forces are zero: no engine runs, so
its CPU and latency are what rclpy and DDS cost for the same traffic, the floor under the node.

Run by ``bench_lossless.py`` as a separate process; logs ``ready: `` once its topics exist and
stops on SIGINT.
"""

import struct

import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from trajectory_msgs.msg import JointTrajectory

from geometry_msgs.msg import PointStamped, WrenchStamped  # noqa: I100 (ROS messages)
from vt_dynamics.io.cdr import encode_force_batch, WrenchTemplate

#: The dynamics node's default output period [ns].
OUTPUT_PERIOD_NS = 1_000_000
#: How often the matched-reader count of the per-axle topics is looked at again [s].
MATCH_CHECK_PERIOD_S = 0.5
_STAMP = struct.Struct('<iI')


def main():
    """Relay until SIGINT."""
    rclpy.init()
    node = rclpy.create_node('rclpy_relay')
    qos = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_ALL,
                     reliability=ReliabilityPolicy.RELIABLE)
    batch = node.create_publisher(JointTrajectory, 'wheel_force/batch', qos)
    axles = [node.create_publisher(WrenchStamped, f'wheel_force/axle_{axle + 1}', qos)
             for axle in range(4)]
    templates = [WrenchTemplate(f'axle_{axle + 1}') for axle in range(4)]
    zeros = np.zeros((8, 4))
    state = {'last_ns': None, 'axle_readers': False}

    def refresh_matches():
        state['axle_readers'] = any(p.get_subscription_count() > 0 for p in axles)

    def on_input(data):
        sec, nanosec = _STAMP.unpack_from(data, 4)
        stamp_ns = sec * 1_000_000_000 + nanosec
        last_ns = state['last_ns']
        state['last_ns'] = stamp_ns
        if last_ns is None:
            return
        first = (last_ns // OUTPUT_PERIOD_NS + 1) * OUTPUT_PERIOD_NS
        steps = list(range(first, stamp_ns + 1, OUTPUT_PERIOD_NS))
        if not steps:
            return
        batch.publish(encode_force_batch(steps, zeros[:len(steps)]))
        if state['axle_readers']:
            for publisher, template in zip(axles, templates):
                for step_ns in steps:
                    publisher.publish(template.encode(step_ns, 0.0))

    node.create_subscription(PointStamped, 'track/irregularity', on_input, qos, raw=True)
    node.create_timer(MATCH_CHECK_PERIOD_S, refresh_matches)
    executor = EventsExecutor()
    executor.add_node(node)
    node.get_logger().info('ready: bare rclpy relay, no model')
    try:
        # spin_once in a loop: EventsExecutor.spin() of the rclpy 7.1 wheels runs one core at
        # 100 % and never calls back (measured).
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
