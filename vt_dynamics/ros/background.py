"""
An rclpy node in its own context and domain inside this process: :class:`InProcessNode`.

Every in-process ROS participant of the package is one of these: context, node, executor,
spinning (a background thread, or the caller's thread), wait helpers, close. The demo's
listener, the test probe and the HIL probe spin in a background thread; the tests' kHz
probes and the latency benchmark spin in their own thread (an EventsExecutor spinning in a
background thread holds the GIL for long stretches in rclpy 7.1 and starves the caller).
Several can live in one process, each in its own context and domain.
"""

import importlib
import threading
import time

from vt_dynamics.ros.domain import MATCH_SETTLE_S, use_localhost_discovery

#: How long one spin of the background thread waits for work [s]; bounds the close delay.
SPIN_PERIOD_S = 0.05


def message_class(type_name):
    """
    Return the rclpy message class for ``'pkg/msg/Name'`` (or ``'pkg/Name'``).

    A class given instead of a name is returned as it is.

    Raises
    ------
    ValueError
        Malformed name or type not installed.

    """
    if not isinstance(type_name, str):
        return type_name
    parts = type_name.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or not all(parts):
        raise ValueError(f'message type {type_name!r} is not of the form pkg/msg/Name')
    package, kind, name = parts
    try:
        return getattr(importlib.import_module(f'{package}.{kind}'), name)
    except (ImportError, AttributeError):
        raise ValueError(f'message type {type_name!r} is not installed') from None


def reliable_qos(depth=1000):
    """Reliable, volatile, keep-last ``depth`` QoS."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)


class InProcessNode:
    """
    An rclpy node in its own context, spun until :meth:`close`.

    Entities that must exist before spinning starts are created in :meth:`create_entities`
    (a subclass hook, called between node creation and the first spin): creating an entity
    while an ``EventsExecutor`` spins can deadlock in rclpy 7.1 (``Node._wake_executor``
    blocks against the spinning thread). With the multithreaded executor entities may also
    be added later.

    Parameters
    ----------
    domain_id : int or None
        ROS domain; None: ``ROS_DOMAIN_ID`` of the environment (the CLI's tools).
    name : str
        Node name.
    executor : str or None
        ``'events'`` (``rclpy.experimental.EventsExecutor``: cheapest, for kHz streams),
        ``'multithreaded'`` (entities can be added while spinning; service calls from
        another thread), or None: no executor, for a node that serves no callbacks (``record``
        takes its samples itself, ``replay`` only publishes).
    localhost : bool
        Restrict discovery of this process to localhost (as
        :func:`vt_dynamics.ros.domain.isolated_ros_env` does for child processes).
    spin_thread : bool
        Spin in a background thread (True), or only inside :meth:`wait_until` /
        :meth:`spin_for`, in the caller's thread (False).

    """

    def __init__(self, domain_id, name, executor='events', localhost=True, spin_thread=True):
        import rclpy
        from rclpy.signals import SignalHandlerOptions
        if executor not in ('events', 'multithreaded', None):
            raise ValueError(f'executor {executor!r} is not one of events, multithreaded, None')
        if localhost:
            use_localhost_discovery()
        self.domain_id = None if domain_id is None else int(domain_id)
        self.context = rclpy.Context()
        # No rclpy signal handlers: Ctrl-C stays a KeyboardInterrupt of the owning program.
        rclpy.init(context=self.context, domain_id=self.domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self._closed = False
        try:
            self.node = rclpy.create_node(name, context=self.context)
            self.create_entities(self.node)
            self.executor = None if executor is None else self._make_executor(executor)
            if self.executor is not None:
                self.executor.add_node(self.node)
            self._thread = None
            if spin_thread and self.executor is not None:
                self._thread = threading.Thread(target=self._spin, name=f'{name}_spin',
                                                daemon=True)
                self._thread.start()
        except BaseException:
            self.context.try_shutdown()
            raise

    def create_entities(self, node):
        """Create what must exist before spinning starts (override; default nothing)."""

    def _make_executor(self, kind):
        if kind == 'events':
            from rclpy.experimental import EventsExecutor
            return EventsExecutor(context=self.context)
        from rclpy.executors import MultiThreadedExecutor
        return MultiThreadedExecutor(num_threads=2, context=self.context)

    def _spin(self):
        # spin_once in a loop that the thread itself leaves: shutting an EventsExecutor down
        # (or waking it) from another thread while it spins can deadlock in rclpy 7.1, and its
        # spin() runs a core at 100 % without calling back (measured).
        spin_once = self.executor.spin_once
        try:
            while not self._closed and self.context.ok():
                spin_once(timeout_sec=SPIN_PERIOD_S)
        except Exception:  # noqa: B902 - shutdown while spinning raises various rclpy errors
            if not self._closed:
                raise

    def wait_until(self, predicate, timeout_s=10.0, period_s=0.02):
        """
        Poll ``predicate()`` until true; return whether it became true in time.

        Without a spin thread the executor is spun meanwhile (10 ms at a time), so callbacks
        run in the caller's thread; with one, the caller sleeps ``period_s`` between polls.
        """
        deadline = time.monotonic() + timeout_s
        while not predicate():
            if time.monotonic() > deadline:
                return False
            if self._thread is None and self.executor is not None:
                self.executor.spin_once(timeout_sec=0.01)
            else:
                time.sleep(period_s)
        return True

    def spin_for(self, duration_s):
        """Let ``duration_s`` pass (spinning meanwhile when there is no spin thread)."""
        self.wait_until(lambda: False, duration_s)

    def wait_for_matched(self, endpoint, count=1, timeout_s=10.0, settle_s=MATCH_SETTLE_S):
        """
        Wait until ``endpoint`` has matched ``count`` peers, then ``settle_s`` more.

        The graph lists a subscription before the DDS writer has matched it, and what is
        published in between is lost to it; the matched count is one side only, so the short
        settle gives the other side time to match as well. ``endpoint`` is a publisher
        (counts matched subscriptions) or a subscription (counts matched publishers).
        """
        if hasattr(endpoint, 'get_subscription_count'):
            matched = endpoint.get_subscription_count
        else:
            matched = endpoint.get_publisher_count
        if not self.wait_until(lambda: matched() >= count, timeout_s):
            return False
        time.sleep(settle_s)
        return True

    def close(self):
        """Stop spinning, destroy the node and shut the context down (idempotent)."""
        if self._closed:
            return
        self._closed = True
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        try:
            if self.executor is not None:
                self.executor.shutdown(timeout_sec=2.0)
        finally:
            try:
                self.node.destroy_node()
            finally:
                self.context.try_shutdown()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, traceback):
        self.close()
        return False
