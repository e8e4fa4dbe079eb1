"""
The ``replay`` and ``record`` subcommands: rosbag2 bags to and from live ROS topics.

``replay`` publishes a bag's serialized messages as read, with the recorded timing scaled by
``--rate`` (scheduled from a monotonic clock, never by accumulated sleeps), optionally
publishing ``/clock`` at the bag time. ``record`` subscribes to serialized messages and writes a
bag in place that stays readable even when the recorder is killed (see
:class:`vt_dynamics.io.bags.RecordingWriter`). Bag timestamps of recorded messages are the
receive time (system clock, ns), as rosbag2 does; header stamps are kept inside the messages.
"""

import shutil
import signal
import sys
import threading
import time

from vt_dynamics import contract
from vt_dynamics.cli.main import CliError
from vt_dynamics.io.bags import (bag_topics, BagError, iter_raw_messages, STORAGES,
                                 typestore)
from vt_dynamics.io.recording import RecordingWriter
from vt_dynamics.io.recording_stop import RecordingStopped
# The one settle rule for "matched on our side, give the other side a moment".
from vt_dynamics.ros.background import InProcessNode
from vt_dynamics.ros.domain import MATCH_SETTLE_S

#: Topics that ``record`` takes by default (each also with anything under it).
CONTRACT_TOPICS = contract.RECORDED_TOPICS
PROGRESS_PERIOD_S = 1.0
CLOCK_PERIOD_S = 0.01
#: Flushing twice a second keeps what a SIGKILL loses below one second.
FLUSH_PERIOD_S = 0.5
DISCOVERY_PERIOD_S = 0.25
ACK_TIMEOUT_S = 5.0


def register(subparsers):
    """Add the ``replay`` and ``record`` subcommands."""
    replay = subparsers.add_parser(
        'replay', help='publish a bag on its topics with the recorded timing',
        description='Publish the messages of a rosbag2 bag (folder or .mcap/.db3 file) on '
                    'their topics, timed by their bag timestamps divided by --rate.')
    replay.add_argument('bag', help='bag folder or bare .mcap / .db3 file')
    replay.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help='replay only these topics (default: all)')
    replay.add_argument('--rate', type=float, default=1.0,
                        help='playback speed factor, > 0 (2 = twice as fast; default 1)')
    replay.add_argument('--clock', action='store_true',
                        help=f'publish {contract.CLOCK_TOPIC} ({contract.CLOCK_TYPE}) at the '
                             'bag time, '
                             'with every message and at >= 100 Hz between')
    replay.add_argument('--start', type=float, default=0.0, metavar='S',
                        help='skip the first S seconds of bag time (default 0)')
    replay.add_argument('--loop', action='store_true', help='repeat until interrupted')
    replay.add_argument('--qos-reliability', choices=('reliable', 'best_effort'),
                        default='reliable', help='publisher reliability (default reliable)')
    replay.add_argument('--qos-depth', type=int, default=1000,
                        help='publisher history depth (default 1000)')
    replay.add_argument('--flow-control', action='store_true',
                        help='lossless: keep-all reliable publishers that wait for the slowest '
                             'keep-all subscriber; --rate becomes an upper bound and the '
                             'summary says which rate was reached')
    replay.add_argument('--wait-subscribers', type=int, default=0, metavar='N',
                        help='before starting, wait until every topic (and '
                             f'{contract.CLOCK_TOPIC} with --clock) has N subscribers')
    replay.add_argument('--wait-timeout', type=float, default=10.0, metavar='S',
                        help='longest wait for subscribers [s] (default 10); then start '
                             'anyway with a warning. Once they are there, replay waits '
                             f'{MATCH_SETTLE_S} s more for the matching to settle')
    replay.set_defaults(func=run_replay)

    record = subparsers.add_parser(
        'record', help='record topics into a bag (readable even if killed)',
        description='Record topics into a rosbag2 bag. The bag is flushed twice a second, so '
                    'Ctrl-C, SIGTERM or even SIGKILL loses at most the last second.')
    record.add_argument('out', help='output bag folder')
    record.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help='topics to record, each with anything under it (default: '
                             + ', '.join(CONTRACT_TOPICS) + ')')
    record.add_argument('--storage', choices=STORAGES, default='mcap',
                        help='storage plugin (default mcap)')
    record.add_argument('--duration', type=float, metavar='D',
                        help='stop after D seconds (default: until interrupted)')
    record.add_argument('--discovery-timeout', type=float, default=10.0, metavar='S',
                        help='report requested topics not seen after S seconds (default 10)')
    record.add_argument('--overwrite', action='store_true',
                        help='replace an existing output folder')
    record.add_argument('--qos-history', choices=('keep_last', 'keep_all'), default='keep_last',
                        help='subscription history: keep_last (default; messages missed are '
                             'counted per topic) or keep_all (lossless with keep-all '
                             'publishers: they are held back instead)')
    record.add_argument('--qos-depth', type=int, default=1000,
                        help='keep-last depth of the subscriptions (default 1000)')
    record.set_defaults(func=run_record)


class _StopFlag:
    """Set by SIGINT / SIGTERM so the command can finish cleanly."""

    def __init__(self):
        self.event = threading.Event()
        self.previous = {}

    def __enter__(self):
        for signum in (signal.SIGINT, signal.SIGTERM):
            self.previous[signum] = signal.signal(signum, self._handle)
        return self

    def _handle(self, signum, frame):
        self.event.set()

    def __exit__(self, exc_type, exc, traceback):
        for signum, handler in self.previous.items():
            signal.signal(signum, handler)
        return False


def _ns_to_time_msg(time_class, stamp_ns):
    sec, nanosec = contract.ns_to_sec_nanosec(stamp_ns)
    return time_class(sec=sec, nanosec=nanosec)


def run_replay(args):
    """Publish a bag's messages with the recorded timing; returns the exit code."""
    if not args.rate > 0:
        raise CliError(f'--rate must be > 0, got {args.rate!r}')
    if args.start < 0:
        raise CliError(f'--start must be >= 0 s, got {args.start!r}')
    if args.qos_depth < 1:
        raise CliError(f'--qos-depth must be >= 1, got {args.qos_depth!r}')
    topic_types, first_ns = bag_topics(args.bag)
    selected = list(args.topics) if args.topics else sorted(topic_types)
    missing = [topic for topic in selected if topic not in topic_types]
    if missing:
        raise BagError(f'topic {missing[0]!r} not in bag {args.bag!r}; topics: '
                       f'{", ".join(sorted(topic_types)) or "none"}')
    if first_ns is None:
        raise BagError(f'bag {args.bag!r} has no messages')

    from builtin_interfaces.msg import Time
    from rclpy.qos import ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    from vt_dynamics.ros.background import message_class

    from vt_dynamics.ros.streams import stream_qos
    if args.flow_control and args.qos_reliability != 'reliable':
        raise CliError('--flow-control needs --qos-reliability reliable')
    qos = stream_qos(args.qos_reliability, args.qos_depth,
                     'keep_all' if args.flow_control else 'keep_last', 'qos')
    reliability = qos.reliability
    ros = None
    counts = dict.fromkeys(selected, 0)
    # first/last: wall times of the start and of the last publish, for the summary line.
    progress = {'wall': time.monotonic(), 'count': 0, 'first': None, 'last': None,
                'bag_span_ns': 0, 'retries': 0}
    try:
        # No executor: replay only publishes; the domain and discovery are the user's.
        ros = InProcessNode(None, 'vt_dynamics_replay', executor=None, localhost=False)
        node = ros.node
        publishers = {topic: node.create_publisher(message_class(topic_types[topic]), topic, qos)
                      for topic in selected}
        clock_publisher = (node.create_publisher(Clock, contract.CLOCK_TOPIC, qos)
                           if args.clock else None)
        with _StopFlag() as stop:
            waited = dict(publishers)
            if clock_publisher is not None:
                waited[contract.CLOCK_TOPIC] = clock_publisher
            _wait_for_subscribers(waited, args, stop.event)
            start_ns = first_ns + int(round(args.start * contract.NANOSECONDS_PER_SECOND))
            progress['wall'] = time.monotonic()
            while not stop.event.is_set():
                if not _replay_once(args, start_ns, selected, publishers, clock_publisher,
                                    Clock, Time, counts, progress, stop.event) \
                        or not args.loop:
                    break
            if reliability == ReliabilityPolicy.RELIABLE:
                # Destroying a writer drops what its readers have not acknowledged yet.
                _wait_for_acks(publishers, clock_publisher)
    finally:
        if ros is not None:
            ros.close()
    total = sum(counts.values())
    span_s = 0.0 if progress['last'] is None else progress['last'] - progress['first']
    bag_span_s = progress['bag_span_ns'] * 1e-9
    reached = f'{bag_span_s / span_s:.2f}x' if span_s > 0 else 'n/a'
    # The system-wide monotonic clock lets a caller on this machine time the whole chain.
    first = '' if progress['first'] is None else (
        f", first publish at monotonic {progress['first']:.6f} s")
    print(f'replay: published {total} messages in {span_s:.3f} s ({bag_span_s:.3f} s of bag '
          f'time: {reached} real time reached, {args.rate:g}x requested{first}'
          + (', flow-controlled, ' + f"{progress['retries']} publishes held back"
             if args.flow_control else '') + '): '
          + ', '.join(f'{topic}: {count}' for topic, count in counts.items()))
    return 0


def _wait_for_acks(publishers, clock_publisher):
    from rclpy.duration import Duration
    waited = list(publishers.values()) + ([clock_publisher] if clock_publisher else [])
    deadline = time.monotonic() + ACK_TIMEOUT_S
    for publisher in waited:
        remaining_s = max(0.0, deadline - time.monotonic())
        remaining_ns = int(remaining_s * contract.NANOSECONDS_PER_SECOND)
        if not publisher.wait_for_all_acked(Duration(nanoseconds=remaining_ns)):
            print(f'replay: warning: {publisher.topic_name} not acknowledged by every '
                  f'subscriber within {ACK_TIMEOUT_S} s', file=sys.stderr)


def _wait_for_subscribers(publishers, args, stop_event):
    """Wait until each publisher has matched ``--wait-subscribers`` subscriptions."""
    if args.wait_subscribers <= 0:
        return
    deadline = time.monotonic() + args.wait_timeout
    while not stop_event.is_set():
        # Matched counts of our own writers, not the graph: a subscription known to the graph
        # but not matched yet would miss the first messages.
        short = [topic for topic, publisher in publishers.items()
                 if publisher.get_subscription_count() < args.wait_subscribers]
        if not short:
            stop_event.wait(MATCH_SETTLE_S)
            return
        if time.monotonic() > deadline:
            print(f'replay: warning: {short[0]} has '
                  f'{publishers[short[0]].get_subscription_count()} of '
                  f'{args.wait_subscribers} subscribers after {args.wait_timeout} s; starting',
                  file=sys.stderr)
            return
        stop_event.wait(0.02)


def _replay_once(args, start_ns, topics, publishers, clock_publisher, clock_class, time_class,
                 counts, progress, stop_event):
    """Play the bag once from ``start_ns``; return False when interrupted."""
    t0_wall = time.monotonic()
    if progress['first'] is None:
        progress['first'] = t0_wall
    t0_bag = None
    last_clock_wall = -1.0
    progress['previous_bag_ns'] = None
    from vt_dynamics.ros.streams import publish_until_sent

    def publish_clock(bag_ns):
        clock_publisher.publish(clock_class(clock=_ns_to_time_msg(time_class, bag_ns)))

    for topic, _, bag_ns, data in iter_raw_messages(args.bag, topics, start_ns=start_ns):
        if t0_bag is None:
            t0_bag = bag_ns
        due_wall = t0_wall + (bag_ns - t0_bag) * 1e-9 / args.rate
        while True:
            now = time.monotonic()
            if clock_publisher is not None and now - last_clock_wall >= CLOCK_PERIOD_S:
                elapsed_bag_ns = int((now - t0_wall) * args.rate * contract.NANOSECONDS_PER_SECOND)
                publish_clock(min(bag_ns, t0_bag + elapsed_bag_ns))
                last_clock_wall = now
            remaining = due_wall - now
            if remaining <= 0:
                break
            if stop_event.wait(min(remaining, CLOCK_PERIOD_S) if clock_publisher else remaining):
                return False
        if stop_event.is_set():
            return False
        if clock_publisher is not None:
            publish_clock(bag_ns)
        if args.flow_control:
            retries = publish_until_sent(publishers[topic], data,
                                         lambda: not stop_event.is_set())
            if retries < 0:
                return False
            progress['retries'] += retries
        else:
            publishers[topic].publish(data)
        if progress['previous_bag_ns'] is not None:
            progress['bag_span_ns'] += bag_ns - progress['previous_bag_ns']
        progress['previous_bag_ns'] = bag_ns
        counts[topic] += 1
        progress['count'] += 1
        now = time.monotonic()
        progress['last'] = now
        if now - progress['wall'] >= PROGRESS_PERIOD_S:
            print(f"replay: {progress['count'] / (now - progress['wall']):.0f} msg/s, bag time "
                  f'{(bag_ns - t0_bag) * 1e-9:.3f} s', file=sys.stderr, flush=True)
            progress.update(wall=now, count=0)
    return True


def _selected(topic, patterns):
    return any(topic == pattern or topic.startswith(pattern.rstrip('/') + '/')
               for pattern in patterns)


def _rosbags_qos(profile):
    """Convert an rclpy QoSProfile to a rosbags Qos (as rosbag2 stores offered QoS)."""
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)

    def duration(value):
        nanoseconds = value.nanoseconds
        if nanoseconds >= 2**62:
            return QosTime(2147483647, 4294967295)
        return QosTime(*contract.ns_to_sec_nanosec(nanoseconds))

    def enum(enum_class, policy):
        return enum_class.__members__.get(policy.name, enum_class.UNKNOWN)

    return Qos(history=enum(QosHistory, profile.history), depth=profile.depth,
               reliability=enum(QosReliability, profile.reliability),
               durability=enum(QosDurability, profile.durability),
               deadline=duration(profile.deadline), lifespan=duration(profile.lifespan),
               liveliness=enum(QosLiveliness, profile.liveliness),
               liveliness_lease_duration=duration(profile.liveliness_lease_duration),
               avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions)


class _Recorder:
    """Graph discovery and raw subscriptions, taken in bulk with their sequence numbers."""

    def __init__(self, node, writer, patterns, history, depth):
        from vt_dynamics.ros.streams import StreamReader
        self.node = node
        self.writer = writer
        self.patterns = patterns
        self.history = history
        self.depth = depth
        self.reader = StreamReader(node)
        self.subscriptions = {}
        self.skipped = set()

    def discover(self):
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        from vt_dynamics.ros.background import message_class

        for topic, types in self.node.get_topic_names_and_types():
            if topic in self.subscriptions or topic in self.skipped or \
                    not _selected(topic, self.patterns):
                continue
            if len(types) != 1 or types[0] not in typestore().types:
                print(f'record: skipping {topic}: type {", ".join(types)} not in the Jazzy '
                      'typestore' if len(types) == 1 else
                      f'record: skipping {topic}: several types {", ".join(types)}',
                      file=sys.stderr)
                self.skipped.add(topic)
                continue
            publishers = self.node.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            offered = [info.qos_profile for info in publishers]
            reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in offered)
            transient = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered)
            # keep_all only towards reliable writers: a best-effort one cannot be held back.
            keep_all = self.history == 'keep_all' and reliable
            qos = QoSProfile(
                depth=self.depth,
                history=HistoryPolicy.KEEP_ALL if keep_all else HistoryPolicy.KEEP_LAST,
                reliability=ReliabilityPolicy.RELIABLE if reliable
                else ReliabilityPolicy.BEST_EFFORT,
                durability=DurabilityPolicy.TRANSIENT_LOCAL if transient
                else DurabilityPolicy.VOLATILE)
            self.writer.add_topic(topic, types[0], [_rosbags_qos(p) for p in offered])
            self.subscriptions[topic] = self.reader.add(message_class(types[0]), topic, qos)
            print(f'record: recording {topic} ({types[0]}, '
                  f'{"keep_all" if keep_all else "keep_last"})', file=sys.stderr, flush=True)

    def take(self, timeout_s, limit=4096):
        """Wait up to ``timeout_s``; write what is ready (receive time as bag time)."""
        reader, write = self.reader, self.writer.write_raw
        topics = reader.topics
        written = 0
        for index in reader.wait(timeout_s):
            topic = topics[index]
            for data, _lost in reader.take(index, limit):
                write(topic, time.time_ns(), data)
                written += 1
        return written

    def lost(self):
        """Return ``{topic: messages never received}`` (DDS sequence numbers)."""
        # Losses before a writer's first sample count too: record waits for nothing, so
        # a writer that started before it matched shows here (as rosbag2 would miss them).
        return {topic: self.reader.loss[index].lost + self.reader.loss[index].missed_at_start
                for topic, index in self.subscriptions.items()}


def _record_output(args):
    """Check the record options; return the output path, an old bag removed (--overwrite)."""
    from pathlib import Path
    out = Path(args.out)
    if args.duration is not None and not args.duration > 0:
        raise CliError(f'--duration must be > 0 s, got {args.duration!r}')
    if args.qos_depth < 1:
        raise CliError(f'--qos-depth must be >= 1, got {args.qos_depth!r}')
    if out.exists() or out.is_symlink():
        if not args.overwrite:
            raise CliError(f'output {str(out)!r} exists (use --overwrite)')
        # Replaced at the start, not at the end: the bag must be readable on disk while
        # recording so that a kill keeps what was recorded.
        if out.is_dir() and not out.is_symlink():
            shutil.rmtree(out)
        else:
            out.unlink()
    return out


def run_record(args):
    """Record topics into a bag until interrupted or ``--duration``; returns the exit code."""
    import rclpy  # noqa: F401 - first: a missing ROS stops before any file is touched
    out = _record_output(args)
    writer = RecordingWriter(out, storage=args.storage)

    patterns = list(args.topics) if args.topics else list(CONTRACT_TOPICS)
    # No executor: the node serves no callbacks; the recorder takes its samples itself.
    ros = InProcessNode(None, 'vt_dynamics_record', executor=None, localhost=False)
    recorder = _Recorder(ros.node, writer, patterns, args.qos_history, args.qos_depth)
    started = time.monotonic()
    reported_missing = False
    stopped = None
    try:
        with _StopFlag() as stop:
            last_flush = last_discovery = started
            while not stop.event.is_set():
                now = time.monotonic()
                if args.duration is not None and now - started >= args.duration:
                    break
                if now - last_discovery >= DISCOVERY_PERIOD_S or now == started:
                    recorder.discover()
                    last_discovery = now
                if not reported_missing and now - started >= args.discovery_timeout:
                    _report_missing(args.topics, recorder)
                    reported_missing = True
                recorder.take(0.01)
                if now - last_flush >= FLUSH_PERIOD_S:
                    writer.set_custom_data(_loss_custom_data(recorder.lost()))
                    writer.flush()
                    last_flush = now
        # Everything that already arrived is written before the subscriptions go.
        while recorder.take(0.0):
            pass
        lost = recorder.lost()
        writer.set_custom_data(_loss_custom_data(lost))
        recorder.reader.destroy()
    except RecordingStopped as exc:
        stopped = exc
    finally:
        ros.close()
        try:
            writer.close()
        except RecordingStopped as exc:
            stopped = exc
    if stopped is not None:
        # A full disk: the bag was cut back to its last good flush; one line, exit 1.
        print(f'record: error: {stopped}', file=sys.stderr, flush=True)
        return 1
    counts = writer.counts()
    total_lost = sum(lost.values())
    # A restarted publisher is a new writer numbering from 1: said, never counted as lost.
    writers = {topic: recorder.reader.loss[index].streams_started
               for topic, index in recorder.subscriptions.items()}
    parts = [f'{topic}: {count}' + (f' (lost {lost[topic]})' if lost.get(topic) else '')
             + (f' ({writers[topic]} writers)' if writers.get(topic, 0) > 1 else '')
             for topic, count in counts.items()]
    print(f'{contract.RECORD_SUMMARY_LOG}{sum(counts.values())} messages to {out}, lost '
          f'{total_lost}: '
          + (', '.join(parts) or 'no topics'))
    return 0


def _loss_custom_data(lost):
    """Bag metadata ``custom_data`` (strings only, as rosbag2 has it) with the loss counts."""
    data = {'vt_dynamics.lost_messages': str(sum(lost.values()))}
    data.update({f'vt_dynamics.lost_messages.{topic}': str(count)
                 for topic, count in lost.items()})
    return data


def _report_missing(requested, recorder):
    for pattern in requested or ():
        if not any(_selected(topic, [pattern]) for topic in recorder.subscriptions):
            print(f'record: warning: no publisher of {pattern} seen yet', file=sys.stderr)
