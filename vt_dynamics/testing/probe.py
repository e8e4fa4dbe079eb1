"""
An in-test rclpy node in its own context, spun in a background thread.

Several probes can live in one process (each has its own ``rclpy.Context`` and domain id);
subscriptions record what they receive in a thread-safe :class:`Collector`.
"""

from collections import namedtuple
import threading
import time

import numpy as np

from vt_dynamics.contract import stamp_to_ns
# message_class and reliable_qos are imported from here by kit users.
from vt_dynamics.ros.background import InProcessNode, message_class, reliable_qos  # noqa: F401

Sample = namedtuple('Sample', 'message stamp_ns receive_ns')
Sample.__doc__ = """
One received message: header stamp [ns] (None without header) and receive time
(``time.monotonic_ns()``) [ns]."""


def _qos(qos):
    if qos is None:
        return reliable_qos()
    if isinstance(qos, int):
        return reliable_qos(qos)
    return qos


def header_stamp_ns(message):
    """Header stamp of ``message`` [ns], or None if it has no ``header``."""
    header = getattr(message, 'header', None)
    if header is None:
        return None
    return stamp_to_ns(header.stamp)


class Collector:
    """Thread-safe record of the messages received on one subscription."""

    def __init__(self, topic):
        self.topic = topic
        self._lock = threading.Lock()
        self._samples = []
        self._arrived = threading.Condition(self._lock)

    def _on_message(self, message):
        sample = Sample(message, header_stamp_ns(message), time.monotonic_ns())
        with self._arrived:
            self._samples.append(sample)
            self._arrived.notify_all()

    def __len__(self):
        with self._lock:
            return len(self._samples)

    def samples(self):
        """Return a copy of the samples so far (list of :class:`Sample`)."""
        with self._lock:
            return list(self._samples)

    def messages(self):
        """Return the messages so far."""
        return [sample.message for sample in self.samples()]

    def stamps_ns(self):
        """Header stamps [ns], int64 array of shape (n,)."""
        return np.array([sample.stamp_ns for sample in self.samples()], dtype=np.int64)

    def receive_ns(self):
        """Receive times (monotonic) [ns], int64 array of shape (n,)."""
        return np.array([sample.receive_ns for sample in self.samples()], dtype=np.int64)

    def clear(self):
        """Forget what was received."""
        with self._lock:
            self._samples.clear()

    def wait_for(self, count, timeout_s=10.0):
        """Wait until ``count`` messages arrived; return whether they did."""
        deadline = time.monotonic() + timeout_s
        with self._arrived:
            while len(self._samples) < count:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return False
                self._arrived.wait(remaining)
            return True


class RosProbe(InProcessNode):
    """
    An rclpy node for tests, in its own context and domain, spun in a background thread.

    Parameters
    ----------
    domain_id : int
        ROS domain (take it from :func:`vt_dynamics.testing.isolated_ros_env`'s
        ``ROS_DOMAIN_ID``).
    name : str
        Node name.
    executor : str
        ``'events'`` (``rclpy.experimental.EventsExecutor``, handles kHz streams) or
        ``'multithreaded'``.

    Examples
    --------
    >>> with RosProbe(domain_id=12) as probe:                           # doctest: +SKIP
    ...     forces = probe.collect('/wheel_force/axle_1', 'geometry_msgs/msg/WrenchStamped')
    ...     assert forces.wait_for(100, timeout_s=10)

    """

    def __init__(self, domain_id, name='vt_probe', executor='multithreaded'):
        self._collectors = []
        super().__init__(domain_id, name, executor=executor)

    def publisher(self, topic, msg_type, qos=None):
        """Return a new publisher on ``topic`` (type: class or ``'pkg/msg/Name'``)."""
        return self.node.create_publisher(message_class(msg_type), topic, _qos(qos))

    def collect(self, topic, msg_type, qos=None):
        """Subscribe to ``topic`` and return the :class:`Collector` recording it."""
        collector = Collector(topic)
        collector.subscription = self.node.create_subscription(
            message_class(msg_type), topic, collector._on_message, _qos(qos))
        self._collectors.append(collector)
        return collector

    def wait_for_subscribers(self, topic, count=1, timeout_s=10.0):
        """Wait until ``topic`` has ``count`` subscribers (any process); return success."""
        return self.wait_until(lambda: self.node.count_subscribers(topic) >= count, timeout_s)

    def wait_for_publishers(self, topic, count=1, timeout_s=10.0):
        """Wait until ``topic`` has ``count`` publishers (any process); return success."""
        return self.wait_until(lambda: self.node.count_publishers(topic) >= count, timeout_s)

    def call_service(self, name, srv_type, request, timeout_s=10.0):
        """
        Call a service and return its response.

        Raises
        ------
        TimeoutError
            The service is not available, or does not answer, within ``timeout_s``.

        """
        client = self.node.create_client(srv_type, name)
        try:
            deadline = time.monotonic() + timeout_s
            if not client.wait_for_service(timeout_sec=timeout_s):
                raise TimeoutError(f'service {name!r} not available within {timeout_s} s')
            future = client.call_async(request)
            done = threading.Event()
            future.add_done_callback(lambda _: done.set())
            if not done.wait(max(0.0, deadline - time.monotonic())):
                raise TimeoutError(f'service {name!r} did not answer within {timeout_s} s')
            return future.result()
        finally:
            self.node.destroy_client(client)
