"""
A live view for the Foxglove app without a ROS install: :class:`FoxgloveView`.

An rclpy node subscribes raw (CDR bytes, never deserialised) to every topic of one vehicle
(:data:`vt_dynamics.contract.VEHICLE_TOPICS`, resolved in a namespace) and hands each message
unchanged to a channel of the ``foxglove-sdk`` WebSocket server (the ``[viewer]`` extra),
named by the absolute topic, with the ``ros2msg`` schema of its type and ``cdr`` message
encoding: the Foxglove app decodes them as it decodes ``foxglove_bridge``'s.

Channels: all of them are advertised when the server starts, whether or not the topic has a
publisher yet (the layout's panels then subscribe at once, and a topic whose publisher comes
later, or never, is a silent channel rather than a missing one).

QoS: keep-last :data:`DEPTH` readers that follow the publishers' reliability
(:meth:`StreamReader.adapt`, checked every :data:`QOS_CHECK_PERIOD_S`, as foxglove_bridge and
rosbag2 do): best effort as soon as any publisher of the topic is best effort (a reliable
reader never matches one), reliable while all are reliable. A best-effort reader throughout
would match both too, but nothing repairs a sample dropped in transport for it: in one run of
the full suite it lost 942 of the demo's 14,900 force and batch samples in one burst of about
0.2 s on every topic at once (a stalled receive; not reproduced in 4 runs each with one and
two cores kept busy), where a reliable reader has them resent from the writer's history. A
keep-last reader acknowledges what it receives whether or not the view has taken it yet, so it
does not hold a writer back beyond the transport. Every sample
carries its writer's publication sequence number, so the samples the view misses are counted
exactly per topic (:class:`vt_dynamics.analysis.sequence.SequenceLossCounter`) and reported by
:meth:`FoxgloveView.summary`.
"""

import threading
import time

from vt_dynamics import contract
from vt_dynamics.ros.background import InProcessNode, message_class
from vt_dynamics.ros.streams import StreamReader

#: Keep-last depth per topic: 2 s of a 1 kHz force topic, far beyond one wait period.
DEPTH = 2000
#: How often the readers' reliability is matched to the publishers' [s].
QOS_CHECK_PERIOD_S = 1.0
#: Samples taken per topic and wake-up (the rest stay queued for the next one).
TAKE_BATCH = 500
#: Outgoing messages buffered per WebSocket client before the server drops the oldest
#: (the SDK's default is 1024, half a second of the five kHz topics).
CLIENT_BACKLOG = 20000
#: Name the server gives itself in ``serverInfo``.
SERVER_NAME = 'vt_dynamics'


def ros2msg_schema(type_name):
    """
    Return the ``foxglove.Schema`` of ROS 2 message ``type_name`` (``'pkg/msg/Name'``).

    The text is the ``ros2msg`` profile of MCAP (what ``ros2 bag`` and ``foxglove_bridge``
    send): the type's definition, then each nested type's after a line of 80 ``=`` and
    ``MSG: pkg/Name``, generated from the Jazzy typestore.
    """
    import foxglove

    from vt_dynamics.io.bags import typestore
    text, _ = typestore().generate_msgdef(type_name, ros_version=2)
    return foxglove.Schema(name=type_name, encoding='ros2msg', data=text.encode('utf-8'))


def forwarded_topics(namespace='/'):
    """Return ``[(absolute topic, type name), ...]`` that a view in ``namespace`` forwards."""
    return [(contract.absolute(topic, namespace), type_name)
            for topic, type_name in contract.VEHICLE_TOPICS]


class FoxgloveView(InProcessNode):
    """
    Forward the vehicle's topics to a Foxglove WebSocket server until :meth:`close`.

    Parameters
    ----------
    domain_id : int or None
        ROS domain (None: ``ROS_DOMAIN_ID`` of the environment).
    namespace : str
        Namespace of the vehicle (``'/'`` or e.g. ``'/train_1'``); ``/diagnostics`` stays at
        the root.
    host, port : str, int
        Where the server listens (port 0: any free port, see :attr:`port`).
    localhost : bool
        Restrict DDS discovery of this process to localhost.
    tls : tuple of bytes, optional
        ``(certificate, private key)`` in PEM: serve ``wss://`` (foxglove-sdk ``tls_cert`` /
        ``tls_key``).

    Call :meth:`pump` in a loop (the caller's thread takes the samples: no executor, no
    callbacks), or :meth:`start_pumping` for a thread of its own.

    """

    def __init__(self, domain_id=None, namespace='/', host='127.0.0.1', port=8765,
                 localhost=False, tls=None):
        import foxglove  # first: without the [viewer] extra nothing is started
        if not namespace.startswith('/'):
            raise ValueError(f'namespace {namespace!r} must start with /')
        self.topics = forwarded_topics(namespace)
        self.forwarded = [0] * len(self.topics)
        self._foxglove = foxglove.Context()
        self._channels = [
            foxglove.Channel(topic, schema=ros2msg_schema(type_name), message_encoding='cdr',
                             context=self._foxglove)
            for topic, type_name in self.topics]
        self.server = None
        self._pump_thread = None
        self._pump_stop = threading.Event()
        self._next_qos_check_s = 0.0
        super().__init__(domain_id, 'vt_dynamics_view', executor=None, localhost=localhost,
                         spin_thread=False)
        try:
            # tls: (certificate, key) PEM bytes: the server then speaks wss:// only.
            cert, key = tls if tls is not None else (None, None)
            self.server = foxglove.start_server(
                name=SERVER_NAME, host=host, port=port, context=self._foxglove,
                message_backlog_size=CLIENT_BACKLOG, tls_cert=cert, tls_key=key)
        except BaseException:
            super().close()
            raise
        self.host = host
        self.scheme = 'ws' if tls is None else 'wss'

    def create_entities(self, node):
        """Create the raw subscriptions, reliable until a publisher says otherwise."""
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEPTH,
                         reliability=ReliabilityPolicy.RELIABLE)
        self.reader = StreamReader(node)
        for topic, type_name in self.topics:
            self.reader.add(message_class(type_name), topic, qos, adaptive=True)

    @property
    def port(self):
        """Port the server listens on."""
        return self.server.port

    @property
    def url(self):
        """``ws://host:port`` of the server (``wss://`` with TLS)."""
        return f'{self.scheme}://{self.host}:{self.port}'

    def pump(self, timeout_s):
        """Wait up to ``timeout_s`` for samples and forward what is ready; returns how many."""
        now_s = time.monotonic()
        if now_s >= self._next_qos_check_s:
            self._next_qos_check_s = now_s + QOS_CHECK_PERIOD_S
            for topic, old, new in self.reader.adapt():
                self.node.get_logger().info(f'{topic}: subscription switched from {old} to '
                                            f'{new} to match the publishers')
        forwarded = 0
        for index in self.reader.wait(timeout_s):
            channel = self._channels[index]
            taken = self.reader.take_received(index, TAKE_BATCH)
            for data, _lost_before, received_ns in taken:
                # Log time = the DDS reception time (system clock), not header.stamp: the
                # stamps are the simulation's (track passage, replayed bags), several topics
                # have no header, and the Foxglove app orders and plots live data by receive
                # time, so one time base for every channel keeps the panels in step.
                channel.log(data, log_time=received_ns or time.time_ns())
            self.forwarded[index] += len(taken)
            forwarded += len(taken)
        return forwarded

    def start_pumping(self, period_s=0.05):
        """Pump in a background thread until :meth:`close` (for a program busy otherwise)."""
        def loop():
            while not self._pump_stop.is_set():
                self.pump(period_s)
        self._pump_thread = threading.Thread(target=loop, name='vt_view_pump', daemon=True)
        self._pump_thread.start()

    def drain(self):
        """Forward everything already received (before closing)."""
        while self.pump(0.0):
            pass

    def summary(self):
        """
        Return ``{topic: {'forwarded': n, 'lost': n, 'missed_at_start': n, 'writers': n}}``.

        ``lost``: samples missing between received ones (from the publication sequence
        numbers); ``missed_at_start``: published before this view matched the writer;
        ``writers``: writers seen (a restarted publisher is a new one, numbering from 1).
        """
        return {topic: {'forwarded': self.forwarded[index],
                        'lost': self.reader.loss[index].lost,
                        'missed_at_start': self.reader.loss[index].missed_at_start,
                        'writers': self.reader.loss[index].streams_started}
                for index, (topic, _) in enumerate(self.topics)}

    def summary_line(self):
        """One line: messages forwarded and lost in total, then per topic that had any."""
        summary = self.summary()
        total = sum(entry['forwarded'] for entry in summary.values())
        lost = sum(entry['lost'] for entry in summary.values())
        parts = [f'{topic}: {entry["forwarded"]}'
                 + (f' (lost {entry["lost"]})' if entry['lost'] else '')
                 + (f' (missed at start {entry["missed_at_start"]})'
                    if entry['missed_at_start'] else '')
                 + (f' ({entry["writers"]} writers)' if entry['writers'] > 1 else '')
                 for topic, entry in summary.items() if entry['forwarded'] or entry['lost']]
        return (f'{contract.VIEW_SUMMARY_LOG}{total} messages, lost {lost}: '
                + (', '.join(parts) or 'no messages'))

    def close(self):
        """Stop the server, destroy the subscriptions and the node (idempotent)."""
        if self._closed:
            return
        try:
            if self._pump_thread is not None:
                self._pump_stop.set()
                self._pump_thread.join(timeout=5.0)
            self.drain()
            if self.server is not None:
                self.server.stop()
            for channel in self._channels:
                channel.close()
            self.reader.destroy()
        finally:
            super().close()


def start_view(host, port, namespace='/', domain_id=None, tls=None):
    """
    Start a :class:`FoxgloveView`; returns it.

    Raises
    ------
    ModuleNotFoundError
        rclpy or foxglove missing (the CLI turns it into one line naming the extra).
    ValueError
        Bad port, or the server cannot listen there.

    """
    import foxglove  # noqa: F401 - rclpy is imported above: a missing ROS is named first
    if not 0 <= port <= 65535:
        raise ValueError(f'--port = {port} must be in 0..65535')
    try:
        return FoxgloveView(domain_id, namespace, host, port, tls=tls)
    except RuntimeError as exc:  # the server could not bind (port in use, bad address)
        raise ValueError(f'cannot start the Foxglove server on {host}:{port}: {exc}') from None


def view_until_stopped(view, period_s=0.05):
    """Forward until SIGINT / SIGTERM, then close the view (:meth:`FoxgloveView.pump`)."""
    from vt_dynamics.ros.stop_signal import StopFlag
    try:
        with StopFlag() as stop:
            while not stop.event.is_set():
                view.pump(period_s)
    finally:
        view.close()
