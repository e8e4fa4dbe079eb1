"""
High-rate topic I/O with exact loss accounting and optional back-pressure.

Why not ordinary subscriptions: the EventsExecutor of the rclpy 7.1 wheels fails with
``SystemError: null argument to internal routine`` on a callback that takes the message info
(the only way to get DDS publication sequence numbers), and the SingleThreadedExecutor
rebuilds its wait set for every message (about 4,000 messages/s at most here). A
:class:`StreamReader` owns its own rcl subscriptions and one wait set, and takes every sample
that is ready per wake-up as raw CDR bytes with its sequence number: losses are counted
exactly (:class:`vt_dynamics.analysis.sequence.SequenceLossCounter`) and the per-message cost
is one ``take`` and a fixed-offset decode.

The subscriptions are created on the node's rcl handle but not registered with the Python
``Node``, so the node's executor never takes their samples (it would race the reader); they
still appear in the ROS graph under the node's name, as any subscription does.

Back-pressure: with ``history='keep_all'`` (reliable) a writer keeps every sample until each
reader has it, and a reader keeps every sample until it is taken, both within the
middleware's resource limits (Fast DDS here: a writer blocks after 10,000 unacknowledged
samples, then ``publish`` raises after 100 ms). :func:`publish_until_sent` retries such a
publish, so a fast producer is slowed to the pace of its slowest KEEP_ALL reader instead of
losing samples.
"""

import copy
import time

from rcl_interfaces.msg import SetParametersResult
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.qos_overriding_options import _declare_qos_parameters, QoSOverridingOptions
from rclpy.subscription import Subscription
from rclpy.type_support import check_for_type_support

from vt_dynamics.analysis.sequence import SequenceLossCounter
from vt_dynamics.contract import NANOSECONDS_PER_SECOND
from vt_dynamics.io.cdr import CdrError

#: Accepted spellings of the QoS reliability and history options.
RELIABILITY_POLICIES = {
    'reliable': ReliabilityPolicy.RELIABLE,
    'best_effort': ReliabilityPolicy.BEST_EFFORT,
}
HISTORY_POLICIES = {
    'keep_last': HistoryPolicy.KEEP_LAST,
    'keep_all': HistoryPolicy.KEEP_ALL,
}
#: The reliability option value that follows the publishers (``StreamReader.adapt``).
AUTO_RELIABILITY = 'auto'
#: Text of the rmw error raised by a KEEP_ALL publish whose history stayed full.
_FULL_HISTORY_TEXT = 'cannot publish data'


def stream_qos(reliability, depth, history, parameter_prefix):
    """
    Build the QoS of a data stream from the reliability, depth and history options.

    ``keep_all`` needs ``reliable`` (a best-effort writer never waits for a reader, so there
    is no back-pressure to have); ``depth`` is the keep-last depth and is ignored by
    ``keep_all``.

    Raises
    ------
    ValueError
        Naming the option (``<prefix>_reliability``, ``_depth``, ``_history``).

    """
    if reliability not in RELIABILITY_POLICIES:
        raise ValueError(f'{parameter_prefix}_reliability = {reliability!r} must be one of '
                         f'{sorted(RELIABILITY_POLICIES)}')
    if history not in HISTORY_POLICIES:
        raise ValueError(f'{parameter_prefix}_history = {history!r} must be one of '
                         f'{sorted(HISTORY_POLICIES)}')
    if isinstance(depth, bool) or not isinstance(depth, int) or depth < 1:
        raise ValueError(f'{parameter_prefix}_depth = {depth!r} must be an integer >= 1')
    if history == 'keep_all' and reliability != 'reliable':
        raise ValueError(f"{parameter_prefix}_history = 'keep_all' needs "
                         f"{parameter_prefix}_reliability = 'reliable' (back-pressure exists "
                         'only between reliable endpoints)')
    return QoSProfile(history=HISTORY_POLICIES[history], depth=depth,
                      reliability=RELIABILITY_POLICIES[reliability])


def _check_overridden_qos(qos):
    """Refuse a KEEP_ALL + BEST_EFFORT override: there is no back-pressure without reliable."""
    if qos.history == HistoryPolicy.KEEP_ALL and qos.reliability == ReliabilityPolicy.BEST_EFFORT:
        return SetParametersResult(successful=False, reason="history 'keep_all' needs "
                                   "reliability 'reliable' (back-pressure exists only "
                                   'between reliable endpoints)')
    return SetParametersResult(successful=True)


def qos_overriding_options():
    """
    Return the standard QoS overrides of a data stream: history, depth and reliability.

    With them every data publisher and subscription of the nodes takes the ROS parameters
    ``qos_overrides.<fully qualified topic>.<publisher|subscription>.<history|depth|reliability>``
    (read-only, set at start in a parameters file or on the command line), which win over the
    node's own ``*_history`` / ``*_depth`` / ``*_reliability`` options (their defaults).
    """
    return QoSOverridingOptions.with_default_policies(callback=_check_overridden_qos)


def is_keep_all(qos):
    """Tell whether a (possibly overridden) QoS profile keeps all samples (lossless)."""
    return qos.history == HistoryPolicy.KEEP_ALL


def reliability_option(value, parameter_name):
    """
    Check a subscriber's reliability option: ``'auto'``, ``'reliable'`` or ``'best_effort'``.

    Raises
    ------
    ValueError
        Naming the parameter.

    """
    if value != AUTO_RELIABILITY and value not in RELIABILITY_POLICIES:
        raise ValueError(f'{parameter_name} = {value!r} must be one of '
                         f'{sorted(RELIABILITY_POLICIES) + [AUTO_RELIABILITY]}')
    return value


def offered_reliability(node, topic):
    """
    Return the reliability a reader of ``topic`` needs to match every publisher in the graph.

    ``'best_effort'`` if any publisher offers best effort (a reliable reader never matches
    it, silently), ``'reliable'`` if all publishers are reliable, ``None`` with no publisher.
    This is what PlotJuggler, foxglove_bridge and rosbag2 do with the offered QoS.
    """
    offered = [info.qos_profile.reliability for info in node.get_publishers_info_by_topic(topic)]
    if not offered:
        return None
    if any(policy == ReliabilityPolicy.BEST_EFFORT for policy in offered):
        return 'best_effort'
    return 'reliable'


def is_full_history_error(exc):
    """Tell whether a publish error is a KEEP_ALL writer's full history (retry it)."""
    return _FULL_HISTORY_TEXT in str(exc)


def publish_until_sent(publisher, data, keep_going=None):
    """
    Publish, retrying while a KEEP_ALL writer's history is full (back-pressure).

    Parameters
    ----------
    publisher : rclpy.publisher.Publisher
        The writer.
    data : bytes or message
        Serialised CDR or a message object.
    keep_going : callable, optional
        Checked between retries; when it returns False the sample is given up.

    Returns
    -------
    int
        Retries needed (0 when the first publish went through); -1 if given up.

    """
    retries = 0
    while True:
        try:
            publisher.publish(data)
            return retries
        except _rclpy.RCLError as exc:
            if not is_full_history_error(exc):
                raise
            retries += 1
            if keep_going is not None and not keep_going():
                return -1


class StreamReader:
    """
    Raw subscriptions taken in bulk from one wait set, with per-topic loss counters.

    Parameters
    ----------
    node : rclpy.node.Node
        Owner of the rcl subscriptions (their names resolve in its namespace).

    Attributes
    ----------
    loss : list of SequenceLossCounter
        One per subscription, in the order of :meth:`add`.
    topics : list of str
        Fully qualified topic names, in the order of :meth:`add`.

    """

    def __init__(self, node):
        self._node = node
        self._handles = []
        self._types = []
        self._qos = []
        self._adaptive = []
        self._configured_history = []
        self.topics = []
        self.loss = []
        self._wait_set = None
        #: Subscriptions whose last take stopped at its limit: samples may be left, and DDS
        #: clears DATA_AVAILABLE on any take, so the wait set would not wake for them again
        #: until new data came (a reader stalled with samples left once its writer stopped).
        self._maybe_more = set()

    def add(self, msg_type, topic, qos, adaptive=False):
        """
        Subscribe ``topic`` (raw CDR); returns its index.

        With ``adaptive``, ``qos.reliability`` is only the start: :meth:`adapt` switches it to
        what the publishers offer.
        """
        check_for_type_support(msg_type)
        # The standard qos_overrides.<topic>.subscription.* parameters, as create_subscription
        # declares them (on a copy: one profile may serve several topics).
        qos = copy.copy(qos)
        _declare_qos_parameters(Subscription, self._node, self._node.resolve_topic_name(topic),
                                qos, qos_overriding_options())
        handle = self._subscribe(msg_type, topic, qos)
        self._handles.append(handle)
        self._types.append(msg_type)
        self._qos.append(qos)
        self._adaptive.append(bool(adaptive))
        self._configured_history.append(qos.history)
        self.topics.append(handle.get_topic_name())
        self.loss.append(SequenceLossCounter())
        self._wait_set = None
        return len(self._handles) - 1

    def _subscribe(self, msg_type, topic, qos):
        with self._node.handle:
            return _rclpy.Subscription(self._node.handle, msg_type, topic,
                                       qos.get_c_qos_profile())

    def qos(self, index):
        """Return the QoS profile of subscription ``index`` (after any qos_overrides)."""
        return self._qos[index]

    def reliability(self, index):
        """Return the reliability of subscription ``index``: 'reliable' or 'best_effort'."""
        policy = self._qos[index].reliability
        return 'best_effort' if policy == ReliabilityPolicy.BEST_EFFORT else 'reliable'

    def adapt(self):
        """
        Re-create each adaptive subscription whose reliability the publishers do not match.

        A best-effort publisher gets a best-effort reader (a keep-all history becomes
        keep-last: a best-effort writer cannot be held back); when only reliable publishers
        are left, the reader is reliable again (with its configured history). The loss
        counter carries on, so samples missed during the switch are counted.

        Returns
        -------
        list of tuple
            ``(topic, old reliability, new reliability)`` of each switch made.

        """
        switched = []
        for index, adaptive in enumerate(self._adaptive):
            if not adaptive:
                continue
            wanted = offered_reliability(self._node, self.topics[index])
            current = self.reliability(index)
            if wanted is None or wanted == current:
                continue
            qos = copy.copy(self._qos[index])
            qos.reliability = RELIABILITY_POLICIES[wanted]
            if wanted == 'best_effort' and qos.history == HistoryPolicy.KEEP_ALL:
                qos.history = HistoryPolicy.KEEP_LAST
            elif wanted == 'reliable':
                qos.history = self._configured_history[index]
            handle = self._subscribe(self._types[index], self.topics[index], qos)
            self._handles[index].destroy_when_not_in_use()
            self._handles[index] = handle
            self._qos[index] = qos
            self._wait_set = None
            switched.append((self.topics[index], current, wanted))
        return switched

    def publisher_count(self, index):
        """Writers matched by subscription ``index`` (DDS matches, not graph entries)."""
        return self._handles[index].get_publisher_count()

    def wait(self, timeout_s):
        """
        Block until a sample is ready or ``timeout_s`` passed; returns ready indices.

        A subscription whose last :meth:`take` stopped at its limit counts as ready without
        waiting (its remaining samples raise no new DATA_AVAILABLE).
        """
        if not self._handles:
            time.sleep(timeout_s)
            return []
        if self._maybe_more:
            timeout_s = 0.0
        if self._wait_set is None:
            self._wait_set = _rclpy.WaitSet(len(self._handles), 0, 0, 0, 0, 0,
                                            self._node.context.handle)
        wait_set = self._wait_set
        wait_set.clear_entities()
        for handle in self._handles:
            wait_set.add_subscription(handle)
        wait_set.wait(int(timeout_s * NANOSECONDS_PER_SECOND))
        ready = set(wait_set.get_ready_entities('subscription'))
        return [index for index, handle in enumerate(self._handles)
                if handle.pointer in ready or index in self._maybe_more]

    def take(self, index, limit, with_receive_time=False):
        """
        Take up to ``limit`` ready samples of subscription ``index``.

        Returns
        -------
        list of tuple
            ``(data, lost_before)``: the raw CDR bytes and how many samples of the same
            writer were lost just before this one; with ``with_receive_time``, also the
            middleware's reception time (system clock [ns]; None if it reports none).

        """
        handle, msg_type, loss = self._handles[index], self._types[index], self.loss[index]
        taken = []
        observe = loss.observe
        for _ in range(limit):
            result = handle.take_message(msg_type, True)
            if result is None:
                break
            data, info = result
            lost = observe(info.get('publication_sequence_number'))
            # One flag test per sample: the node's and monitor's hot path keeps its pairs.
            taken.append((data, lost, info.get('received_timestamp') or None)
                         if with_receive_time else (data, lost))
        if len(taken) == limit:
            self._maybe_more.add(index)
        else:
            self._maybe_more.discard(index)
        return taken

    def take_received(self, index, limit):
        """Take as :meth:`take`, each sample with its receive time: ``(data, lost, ns)``."""
        return self.take(index, limit, with_receive_time=True)

    def destroy(self):
        """Destroy the subscriptions (before the node)."""
        for handle in self._handles:
            handle.destroy_when_not_in_use()
        self._handles = []
        self._wait_set = None
        self._maybe_more = set()


class SingleStreamInput:
    """
    One input stream of a node beside its main ones: a :class:`StreamReader` of one topic.

    What the monitor's extra inputs (ride comfort, track quality) share: the subscription's
    loss counter, following the publisher's reliability, taking decoded messages with the
    malformed ones counted and dropped, and destroying the subscription.

    Parameters
    ----------
    node : rclpy.node.Node
        The node the subscription belongs to.
    msg_type : type
        Message class of the topic.
    topic : str
        The topic (relative names resolve in the node's namespace).
    qos : rclpy.qos.QoSProfile
        QoS of the subscription.
    adaptive : bool
        Follow the publisher's reliability (:meth:`StreamReader.adapt`).

    """

    def __init__(self, node, msg_type, topic, qos, adaptive):
        self._reader = StreamReader(node)
        self._reader.add(msg_type, topic, qos, adaptive)
        #: Messages that did not decode (dropped).
        self.malformed = 0

    @property
    def loss(self):
        """Return the subscription's loss counter."""
        return self._reader.loss[0]

    def adapt(self):
        """Follow the publisher's reliability (see ``StreamReader.adapt``)."""
        return self._reader.adapt()

    def take_decoded(self, decode, limit):
        """
        Take what is ready (no waiting), at most ``limit`` messages, and decode each.

        Returns (messages taken, [decode(data) of each that decoded]); a message whose
        decoding raises :class:`CdrError` is counted in :attr:`malformed`.
        """
        taken = self._reader.take(0, limit)
        decoded = []
        for data, _lost_before in taken:
            try:
                decoded.append(decode(data))
            except CdrError:
                self.malformed += 1
        return len(taken), decoded

    def destroy(self):
        """Destroy the subscription (before the node)."""
        self._reader.destroy()
