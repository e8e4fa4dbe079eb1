"""The in-test node of a HIL run: the input publisher and the force recorders."""

from array import array
import threading
import time

import numpy as np

from vt_dynamics import contract
from vt_dynamics.ros.background import InProcessNode, message_class, reliable_qos
from vt_dynamics.testing.hil_inputs import FORCE_TOPICS, INPUT_TOPIC


class ForceRecorder:
    """
    Compact record of one force topic: stamp [ns], force z [N], receive time [ns] per message.

    Uses typed arrays instead of message objects, so a 30-minute run at 1 kHz fits in memory.
    """

    def __init__(self, probe, topic, qos_depth=10000):
        from geometry_msgs.msg import WrenchStamped
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        self.topic = topic
        self._lock = threading.Lock()
        self._stamps = array('q')
        self._forces = array('d')
        self._receive = array('q')
        qos = QoSProfile(depth=qos_depth, reliability=ReliabilityPolicy.RELIABLE)
        self.subscription = probe.node.create_subscription(WrenchStamped, topic,
                                                           self._on_message, qos)

    def _on_message(self, message):
        receive_ns = time.monotonic_ns()
        stamp = message.header.stamp
        with self._lock:
            self._stamps.append(contract.stamp_to_ns(stamp))
            self._forces.append(message.wrench.force.z)
            self._receive.append(receive_ns)

    def __len__(self):
        with self._lock:
            return len(self._stamps)

    def arrays(self):
        """Return (stamps_ns int64, force_n float, receive_ns int64), each shape (n,)."""
        with self._lock:
            return (np.array(self._stamps, dtype=np.int64), np.array(self._forces),
                    np.array(self._receive, dtype=np.int64))


class HilProbe(InProcessNode):
    """
    The in-test node of a HIL run: input publisher, four force recorders, optional diagnostics.

    Every entity is created before its ``EventsExecutor`` starts spinning
    (:meth:`create_entities`, see :class:`vt_dynamics.ros.background.InProcessNode`).

    Parameters
    ----------
    domain_id : int
        ROS domain.
    diagnostics : bool
        Also record ``/diagnostics`` in ``self.diagnostics`` (a probe ``Collector``).
    localhost : bool
        Restrict discovery of this process to localhost (as :func:`isolated_ros_env` does for
        the children).

    """

    def __init__(self, domain_id, diagnostics=False, localhost=True):
        self._want_diagnostics = diagnostics
        self.diagnostics = None
        super().__init__(domain_id, 'vt_hil_probe', executor='events', localhost=localhost)

    def create_entities(self, node):
        """Create the input publisher, the force recorders and the diagnostics collector."""
        from geometry_msgs.msg import PointStamped
        from vt_dynamics.testing.probe import Collector
        self.publisher = node.create_publisher(PointStamped, INPUT_TOPIC, reliable_qos())
        self.message = PointStamped()
        self.message.header.frame_id = contract.TRACK_FRAME
        self.recorders = [ForceRecorder(self, topic) for topic in FORCE_TOPICS]
        if self._want_diagnostics:
            self.diagnostics = Collector(contract.DIAGNOSTICS_TOPIC)
            self.diagnostics.subscription = node.create_subscription(
                message_class(contract.DIAGNOSTICS_TYPE), contract.DIAGNOSTICS_TOPIC,
                self.diagnostics._on_message, reliable_qos(100))
        # The monitor's state topic: when its subscriptions have matched (the kit waits on it).
        topic = contract.state_topic(contract.MONITOR_NODE_NAME)
        self.monitor_state = Collector(topic)
        self.monitor_state.subscription = node.create_subscription(
            message_class(contract.STATE_TYPE), topic,
            self.monitor_state._on_message, reliable_qos(10))
