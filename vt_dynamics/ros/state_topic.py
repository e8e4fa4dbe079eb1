"""
A node's state on a typed topic: the numbers programs read, next to the words of diagnostics.

The dynamics node and the force monitor publish their counters and state as one
``std_msgs/Float64MultiArray`` per status period (fields named in ``layout.dim[0].label``,
joined by :data:`~vt_dynamics.contract.STATE_LABEL_SEPARATOR`), and the dynamics node its
implied speed as a ``geometry_msgs/TwistStamped``. Both are latched (transient local, depth
1), so a consumer that starts late gets the latest at once. Read them with
:func:`vt_dynamics.analysis.measure.latest_state`.
"""

import math

from geometry_msgs.msg import TwistStamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from vt_dynamics import contract

#: Reliable and latched: the newest state reaches a late subscriber.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


def state_message(fields):
    """Return ``{field: number}`` as a labelled ``Float64MultiArray``."""
    message = Float64MultiArray()
    names = list(fields)
    message.layout.dim = [MultiArrayDimension(
        label=contract.STATE_LABEL_SEPARATOR.join(names), size=len(names), stride=len(names))]
    message.data = [float(fields[name]) for name in names]
    return message


class StatePublisher:
    """The state topic (and, for the dynamics node, the speed topic) of one node."""

    def __init__(self, node, topic, speed=False):
        self._node = node
        self._state = node.create_publisher(Float64MultiArray, topic, LATCHED_QOS)
        self._speed = (node.create_publisher(TwistStamped, contract.SPEED_TOPIC, LATCHED_QOS)
                       if speed else None)

    def publish(self, fields, speed_mps=math.nan):
        """Publish the state ``fields``, and the speed when it is known (finite, > 0)."""
        self._state.publish(state_message(fields))
        if self._speed is not None and math.isfinite(speed_mps) and speed_mps > 0.0:
            message = TwistStamped()
            message.header.stamp = self._node.get_clock().now().to_msg()
            message.header.frame_id = contract.VEHICLE_FRAME
            message.twist.linear.x = float(speed_mps)
            self._speed.publish(message)
