"""
The replay runtime: a rosbag2 bag published on its topics with the recorded timing.

The bag's serialized messages are published as read, with the recorded timing scaled by the
rate (scheduled from a monotonic clock, never by accumulated sleeps), optionally publishing
``/clock`` at the bag time. With flow control the publishers are keep-all reliable and wait
for the slowest keep-all subscriber: the rate becomes an upper bound. ``vt-dynamics replay``
(:mod:`vt_dynamics.cli.bag_commands`) parses the options into :class:`ReplaySettings`, calls
:func:`replay` and prints :meth:`ReplaySummary.line`.
"""

from dataclasses import dataclass, field
import sys
import time

from vt_dynamics import contract
from vt_dynamics.io.bags import bag_topics, BagError, iter_raw_messages
from vt_dynamics.ros.background import InProcessNode, message_class
# The one settle rule for "matched on our side, give the other side a moment".
from vt_dynamics.ros.domain import MATCH_SETTLE_S
from vt_dynamics.ros.stop_signal import StopFlag
from vt_dynamics.ros.streams import publish_until_sent, stream_qos

PROGRESS_PERIOD_S = 1.0
CLOCK_PERIOD_S = 0.01
#: How long the replay waits at the end for its readers' acknowledgements [s]: a flow-
#: controlled reader on a loaded machine can be many seconds behind, and what it has not
#: taken when the writer goes is lost (seen: 130 of 8000 samples with 5 s, a chain at 16x
#: requested beside a parallel test). Readers that leave end the wait.
ACK_TIMEOUT_S = 120.0


@dataclass(frozen=True)
class ReplaySettings:
    """What to replay and how."""

    #: Bag folder or bare .mcap / .db3 file.
    bag: str
    #: Topics to replay (None: all of the bag's).
    topics: tuple = None
    #: Playback speed factor (> 0; an upper bound with ``flow_control``).
    rate: float = 1.0
    #: Publish ``/clock`` at the bag time, with every message and at >= 100 Hz between.
    clock: bool = False
    #: Bag time skipped at the start [s].
    start_s: float = 0.0
    #: Repeat until interrupted.
    loop: bool = False
    #: Publisher reliability, ``reliable`` or ``best_effort``.
    reliability: str = 'reliable'
    #: Publisher history depth.
    depth: int = 1000
    #: Keep-all reliable publishers that wait for the slowest keep-all subscriber.
    flow_control: bool = False
    #: Before starting, wait until every topic has this many subscribers (0: no wait).
    wait_subscribers: int = 0
    #: Longest wait for the subscribers [s]; then start anyway with a warning.
    wait_timeout_s: float = 10.0


@dataclass
class ReplaySummary:
    """What a replay published: counts per topic and the times for the summary line."""

    settings: ReplaySettings
    counts: dict
    first: float = None   # monotonic time of the first publish [s]
    last: float = None    # monotonic time of the last publish [s]
    bag_span_ns: int = 0
    retries: int = 0
    previous_bag_ns: int = field(default=None, repr=False)

    def line(self):
        """Return the one summary line ``vt-dynamics replay`` prints."""
        total = sum(self.counts.values())
        span_s = 0.0 if self.last is None else self.last - self.first
        bag_span_s = self.bag_span_ns * 1e-9
        reached = f'{bag_span_s / span_s:.2f}x' if span_s > 0 else 'n/a'
        # The system-wide monotonic clock lets a caller on this machine time the whole chain.
        first = '' if self.first is None else f', first publish at monotonic {self.first:.6f} s'
        held = (f', flow-controlled, {self.retries} publishes held back'
                if self.settings.flow_control else '')
        return (f'replay: published {total} messages in {span_s:.3f} s ({bag_span_s:.3f} s of '
                f'bag time: {reached} real time reached, {self.settings.rate:g}x requested'
                f'{first}{held}): '
                + ', '.join(f'{topic}: {count}' for topic, count in self.counts.items()))


def replay(settings):
    """
    Publish a bag's messages with the recorded timing until done (or interrupted).

    Returns
    -------
    ReplaySummary

    Raises
    ------
    BagError
        A requested topic is not in the bag, or the bag has no messages.

    """
    topic_types, first_ns = bag_topics(settings.bag)
    selected = list(settings.topics) if settings.topics else sorted(topic_types)
    missing = [topic for topic in selected if topic not in topic_types]
    if missing:
        raise BagError(f'topic {missing[0]!r} not in bag {settings.bag!r}; topics: '
                       f'{", ".join(sorted(topic_types)) or "none"}')
    if first_ns is None:
        raise BagError(f'bag {settings.bag!r} has no messages')
    summary = ReplaySummary(settings, dict.fromkeys(selected, 0))
    # No executor: replay only publishes; the domain and discovery are the user's.
    ros = InProcessNode(None, 'vt_dynamics_replay', executor=None, localhost=False)
    try:
        player = _Player(ros.node, settings, {topic: topic_types[topic] for topic in selected},
                         summary)
        with StopFlag() as stop:
            player.wait_for_subscribers(stop.event)
            start_ns = first_ns + int(round(settings.start_s * contract.NANOSECONDS_PER_SECOND))
            while not stop.event.is_set() and player.play_once(start_ns, stop.event) \
                    and settings.loop:
                pass
            if settings.reliability == 'reliable':
                # Destroying a writer drops what its readers have not acknowledged yet.
                player.wait_for_acks()
    finally:
        ros.close()
    return summary


def _ns_to_time_msg(time_class, stamp_ns):
    sec, nanosec = contract.ns_to_sec_nanosec(stamp_ns)
    return time_class(sec=sec, nanosec=nanosec)


class _Player:
    """The publishers of one replay and its schedule."""

    def __init__(self, node, settings, topic_types, summary):
        from rosgraph_msgs.msg import Clock
        self.settings = settings
        self.summary = summary
        qos = stream_qos(settings.reliability, settings.depth,
                         'keep_all' if settings.flow_control else 'keep_last', 'qos')
        self.publishers = {topic: node.create_publisher(message_class(type_name), topic, qos)
                           for topic, type_name in topic_types.items()}
        self.clock_publisher = (node.create_publisher(Clock, contract.CLOCK_TOPIC, qos)
                                if settings.clock else None)
        self.progress_wall = time.monotonic()
        self.progress_count = 0
        self.last_clock_wall = -1.0

    def _all_publishers(self):
        waited = dict(self.publishers)
        if self.clock_publisher is not None:
            waited[contract.CLOCK_TOPIC] = self.clock_publisher
        return waited

    def wait_for_subscribers(self, stop_event):
        """Wait until each publisher has matched ``wait_subscribers`` subscriptions."""
        wanted, timeout_s = self.settings.wait_subscribers, self.settings.wait_timeout_s
        if wanted > 0:
            publishers = self._all_publishers()
            deadline = time.monotonic() + timeout_s
            while not stop_event.is_set():
                # Matched counts of our own writers, not the graph: a subscription known to
                # the graph but not matched yet would miss the first messages.
                short = [topic for topic, publisher in publishers.items()
                         if publisher.get_subscription_count() < wanted]
                if not short:
                    stop_event.wait(MATCH_SETTLE_S)
                    break
                if time.monotonic() > deadline:
                    print(f'replay: warning: {short[0]} has '
                          f'{publishers[short[0]].get_subscription_count()} of '
                          f'{wanted} subscribers after {timeout_s} s; starting',
                          file=sys.stderr)
                    break
                stop_event.wait(0.02)
        self.progress_wall = time.monotonic()

    def wait_for_acks(self):
        """
        Wait (up to :data:`ACK_TIMEOUT_S` in all) until every subscriber acknowledged.

        A topic whose subscribers have all gone is not waited for; one still unacknowledged
        at the deadline gets a warning line (what its readers had not taken is lost to them).
        """
        from rclpy.duration import Duration
        deadline = time.monotonic() + ACK_TIMEOUT_S
        for publisher in self._all_publishers().values():
            while not publisher.wait_for_all_acked(Duration(seconds=1.0)):
                if publisher.get_subscription_count() == 0:
                    break
                if time.monotonic() > deadline:
                    print(f'replay: warning: {publisher.topic_name} not acknowledged by every '
                          f'subscriber within {ACK_TIMEOUT_S:g} s', file=sys.stderr)
                    break

    def _publish_clock(self, bag_ns):
        from builtin_interfaces.msg import Time
        from rosgraph_msgs.msg import Clock
        self.clock_publisher.publish(Clock(clock=_ns_to_time_msg(Time, bag_ns)))

    def _wait_until_due(self, due_wall, t0_wall, t0_bag, bag_ns, stop_event):
        """Wait until ``due_wall`` publishing ``/clock`` between; return False when stopped."""
        rate, clock = self.settings.rate, self.clock_publisher is not None
        while True:
            now = time.monotonic()
            if clock and now - self.last_clock_wall >= CLOCK_PERIOD_S:
                elapsed_bag_ns = int((now - t0_wall) * rate * contract.NANOSECONDS_PER_SECOND)
                self._publish_clock(min(bag_ns, t0_bag + elapsed_bag_ns))
                self.last_clock_wall = now
            remaining = due_wall - now
            if remaining <= 0:
                return not stop_event.is_set()
            if stop_event.wait(min(remaining, CLOCK_PERIOD_S) if clock else remaining):
                return False

    def _publish(self, topic, data, stop_event):
        """Publish one message; return False when stopped while held back."""
        if not self.settings.flow_control:
            self.publishers[topic].publish(data)
            return True
        retries = publish_until_sent(self.publishers[topic], data,
                                     lambda: not stop_event.is_set())
        if retries < 0:
            return False
        self.summary.retries += retries
        return True

    def play_once(self, start_ns, stop_event):
        """Play the bag once from ``start_ns``; return False when interrupted."""
        summary, settings = self.summary, self.settings
        t0_wall = time.monotonic()
        if summary.first is None:
            summary.first = t0_wall
        t0_bag = None
        self.last_clock_wall = -1.0
        summary.previous_bag_ns = None
        for topic, _, bag_ns, data in iter_raw_messages(settings.bag, list(summary.counts),
                                                        start_ns=start_ns):
            if t0_bag is None:
                t0_bag = bag_ns
            due_wall = t0_wall + (bag_ns - t0_bag) * 1e-9 / settings.rate
            if not self._wait_until_due(due_wall, t0_wall, t0_bag, bag_ns, stop_event):
                return False
            if self.clock_publisher is not None:
                self._publish_clock(bag_ns)
            if not self._publish(topic, data, stop_event):
                return False
            self._count(topic, bag_ns, t0_bag)
        return True

    def _count(self, topic, bag_ns, t0_bag):
        summary = self.summary
        if summary.previous_bag_ns is not None:
            summary.bag_span_ns += bag_ns - summary.previous_bag_ns
        summary.previous_bag_ns = bag_ns
        summary.counts[topic] += 1
        self.progress_count += 1
        now = time.monotonic()
        summary.last = now
        if now - self.progress_wall >= PROGRESS_PERIOD_S:
            print(f'replay: {self.progress_count / (now - self.progress_wall):.0f} msg/s, bag '
                  f'time {(bag_ns - t0_bag) * 1e-9:.3f} s', file=sys.stderr, flush=True)
            self.progress_wall, self.progress_count = now, 0
