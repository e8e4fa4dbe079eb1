"""
The record runtime: topics into a rosbag2 bag that stays readable even when killed.

Subscribes to serialized messages of the topics that match the requested patterns (each also
with anything under it), discovered while recording, and writes a bag in place
(:class:`vt_dynamics.io.recording.RecordingWriter`, flushed twice a second, so Ctrl-C, SIGTERM
or even SIGKILL loses at most the last second). Bag timestamps of recorded messages are the
receive time (system clock, ns), as rosbag2 does; header stamps are kept inside the messages.
Lost messages (DDS sequence numbers) go into the bag's ``custom_data``. ``vt-dynamics record``
(:mod:`vt_dynamics.cli.bag_commands`) parses the options into :class:`RecordSettings`, calls
:func:`record` and prints :meth:`RecordSummary.line`.
"""

from dataclasses import dataclass
from pathlib import Path
import shutil
import sys
import time

import rclpy  # noqa: F401 - first: a missing ROS stops before any file is touched

from vt_dynamics import contract
from vt_dynamics.io.bags import typestore
from vt_dynamics.io.recording import RecordingWriter
from vt_dynamics.io.recording_stop import RecordingStopped
from vt_dynamics.ros.background import InProcessNode, message_class
from vt_dynamics.ros.stop_signal import StopFlag
from vt_dynamics.ros.streams import StreamReader

#: Topics recorded by default (each also with anything under it).
CONTRACT_TOPICS = contract.RECORDED_TOPICS


@dataclass(frozen=True)
class RecordSettings:
    """What to record and how."""

    #: Output bag folder; an existing one is replaced only with ``overwrite``.
    out: str
    #: Topic patterns (None: :data:`CONTRACT_TOPICS`).
    topics: tuple = None
    #: Storage plugin (``mcap`` or ``sqlite3``).
    storage: str = 'mcap'
    #: Stop after this long [s] (None: until interrupted).
    duration_s: float = None
    #: Warn about requested topics not seen after this long [s].
    discovery_timeout_s: float = 10.0
    #: Replace an existing output.
    overwrite: bool = False
    #: Subscription history, ``keep_last`` or ``keep_all``.
    history: str = 'keep_last'
    #: Keep-last depth of the subscriptions.
    depth: int = 1000


@dataclass(frozen=True)
class RecordSummary:
    """
    What a recording wrote: messages, losses and writers per topic.

    ``stopped`` is the reason when the recording stopped on a write error (a full disk: the bag
    was cut back to its last good flush), else None.
    """

    out: Path
    counts: dict
    lost: dict
    writers: dict
    stopped: str = None

    def line(self):
        """Return the one summary line ``vt-dynamics record`` prints."""
        # A restarted publisher is a new writer numbering from 1: said, never counted as lost.
        parts = [f'{topic}: {count}'
                 + (f' (lost {self.lost[topic]})' if self.lost.get(topic) else '')
                 + (f' ({self.writers[topic]} writers)' if self.writers.get(topic, 0) > 1
                    else '')
                 for topic, count in self.counts.items()]
        return (f'{contract.RECORD_SUMMARY_LOG}{sum(self.counts.values())} messages to '
                f'{self.out}, lost {sum(self.lost.values())}: '
                + (', '.join(parts) or 'no topics'))


def selected(topic, patterns):
    """Return whether ``topic`` is one of ``patterns`` or under one of them."""
    return any(topic == pattern or topic.startswith(pattern.rstrip('/') + '/')
               for pattern in patterns)


def rosbags_qos(profile):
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


def subscription_qos(offered, history, depth):
    """Return (QoSProfile, keep_all) matching the offered QoS of a topic's publishers."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in offered)
    transient = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered)
    # keep_all only towards reliable writers: a best-effort one cannot be held back.
    keep_all = history == 'keep_all' and reliable
    qos = QoSProfile(
        depth=depth,
        history=HistoryPolicy.KEEP_ALL if keep_all else HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient
        else DurabilityPolicy.VOLATILE)
    return qos, keep_all


class Recorder:
    """Graph discovery and raw subscriptions, taken in bulk with their sequence numbers."""

    def __init__(self, node, writer, patterns, history, depth):
        self.node = node
        self.writer = writer
        self.patterns = patterns
        self.history = history
        self.depth = depth
        self.reader = StreamReader(node)
        self.subscriptions = {}
        self.skipped = set()

    def discover(self):
        """Subscribe to every new matching topic of the graph that has publishers."""
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self.subscriptions or topic in self.skipped or \
                    not selected(topic, self.patterns):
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
            qos, keep_all = subscription_qos(offered, self.history, self.depth)
            self.writer.add_topic(topic, types[0], [rosbags_qos(p) for p in offered])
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

    def report_missing(self, requested):
        """Warn about each requested pattern no publisher was seen for."""
        for pattern in requested or ():
            if not any(selected(topic, [pattern]) for topic in self.subscriptions):
                print(f'record: warning: no publisher of {pattern} seen yet', file=sys.stderr)


def loss_custom_data(lost):
    """Bag metadata ``custom_data`` (strings only, as rosbag2 has it) with the loss counts."""
    data = {'vt_dynamics.lost_messages': str(sum(lost.values()))}
    data.update({f'vt_dynamics.lost_messages.{topic}': str(count)
                 for topic, count in lost.items()})
    return data


def _replace_output(out):
    # Replaced at the start, not at the end: the bag must be readable on disk while
    # recording so that a kill keeps what was recorded.
    if out.is_dir() and not out.is_symlink():
        shutil.rmtree(out)
    else:
        out.unlink()


#: Flushing twice a second keeps what a SIGKILL loses below one second.
FLUSH_PERIOD_S = 0.5
DISCOVERY_PERIOD_S = 0.25


def _record_until_stopped(settings, recorder, writer):
    started = time.monotonic()
    reported_missing = False
    with StopFlag() as stop:
        last_flush = last_discovery = started
        while not stop.event.is_set():
            now = time.monotonic()
            if settings.duration_s is not None and now - started >= settings.duration_s:
                break
            if now - last_discovery >= DISCOVERY_PERIOD_S or now == started:
                recorder.discover()
                last_discovery = now
            if not reported_missing and now - started >= settings.discovery_timeout_s:
                recorder.report_missing(settings.topics)
                reported_missing = True
            recorder.take(0.01)
            if now - last_flush >= FLUSH_PERIOD_S:
                writer.set_custom_data(loss_custom_data(recorder.lost()))
                writer.flush()
                last_flush = now


def record(settings):
    """
    Record topics into a bag until interrupted or ``duration_s``.

    Returns
    -------
    RecordSummary

    Raises
    ------
    FileExistsError
        The output exists and ``overwrite`` is not set.

    """
    out = Path(settings.out)
    if out.exists() or out.is_symlink():
        if not settings.overwrite:
            raise FileExistsError(f'output {str(out)!r} exists (use --overwrite)')
        _replace_output(out)
    writer = RecordingWriter(out, storage=settings.storage)
    patterns = list(settings.topics) if settings.topics else list(CONTRACT_TOPICS)
    # No executor: the node serves no callbacks; the recorder takes its samples itself.
    ros = InProcessNode(None, 'vt_dynamics_record', executor=None, localhost=False)
    recorder = Recorder(ros.node, writer, patterns, settings.history, settings.depth)
    stopped = None
    try:
        _record_until_stopped(settings, recorder, writer)
        # Everything that already arrived is written before the subscriptions go.
        while recorder.take(0.0):
            pass
        lost = recorder.lost()
        writer.set_custom_data(loss_custom_data(lost))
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
        return RecordSummary(out, {}, {}, {}, str(stopped))
    writers = {topic: recorder.reader.loss[index].streams_started
               for topic, index in recorder.subscriptions.items()}
    return RecordSummary(out, writer.counts(), lost, writers)
