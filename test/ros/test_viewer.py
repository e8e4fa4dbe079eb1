"""
Issue 11, requirement 2: the live view in Foxglove, without a ROS install.

``vt-dynamics view`` runs as a separate process on an isolated domain; an rclpy publisher in
this process sends real messages; a WebSocket client speaking the Foxglove protocol (the one
the Foxglove app speaks: JSON ``serverInfo`` / ``advertise`` / ``subscribe``, binary message
data) subscribes and decodes the CDR payloads with rosbags, independent of rclpy.
"""

import json
from pathlib import Path
import re
import struct
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray

from vt_dynamics import contract
from vt_dynamics.io.bags import typestore
from websockets.sync.client import connect

ROOT = Path(__file__).resolve().parents[2]
#: The subprotocols the client offers: foxglove-sdk's server speaks ``foxglove.sdk.v1``; the
#: original protocol name (foxglove_bridge) is offered too, as the Foxglove app does.
SUBPROTOCOLS = ['foxglove.sdk.v1', 'foxglove.websocket.v1']
#: Opcode of a binary message-data frame (server to client).
MESSAGE_DATA = 0x01
FORCE_TOPIC = contract.absolute(contract.FORCE_TOPICS[0])
SIGMA_TOPIC = contract.absolute(contract.PREDICTED_RMS_TOPICS[0])
BANDS_TOPIC = contract.absolute(contract.PSD_BAND_TOPICS[3])
DIAGNOSTICS_TOPIC = contract.DIAGNOSTICS_TOPIC
#: Force values published after the subscription is known to be live, in this order.
FORCES_N = [1000.0 + 0.5 * index for index in range(200)]
#: Marker published until the first one arrives (the server subscribes asynchronously).
MARKER_N = -1.0


def _wrench(force_z, stamp_ns=0):
    message = WrenchStamped()
    message.header.stamp.sec, message.header.stamp.nanosec = contract.ns_to_sec_nanosec(
        stamp_ns)
    message.header.frame_id = contract.AXLE_FRAMES[0]
    message.wrench.force.z = force_z
    return message


class FoxgloveClient:
    """A minimal client of the Foxglove WebSocket protocol (standard library + websockets)."""

    def __init__(self, socket):
        self.socket = socket
        self.server_info = None
        self.channels = {}
        self.frames = []

    def receive(self, timeout_s):
        """Receive one message; JSON ones update the state, binary ones are kept."""
        message = self.socket.recv(timeout=timeout_s)
        if isinstance(message, str):
            document = json.loads(message)
            if document['op'] == 'serverInfo':
                self.server_info = document
            elif document['op'] == 'advertise':
                self.channels.update({channel['topic']: channel
                                      for channel in document['channels']})
        else:
            self.frames.append(bytes(message))

    def receive_until(self, predicate, timeout_s):
        """Receive until ``predicate()`` holds; return whether it did in time."""
        deadline = time.monotonic() + timeout_s
        while not predicate():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            try:
                self.receive(min(remaining, 1.0))
            except TimeoutError:
                pass
        return True

    def subscribe(self, topics):
        """Subscribe to ``topics``; returns {subscription id: topic}."""
        ids = {index + 1: topic for index, topic in enumerate(topics)}
        self.socket.send(json.dumps({'op': 'subscribe', 'subscriptions': [
            {'id': sub_id, 'channelId': self.channels[topic]['id']}
            for sub_id, topic in ids.items()]}))
        return ids

    def messages(self, ids):
        """Decode the binary frames: [(topic, log time [ns], message)], in arrival order."""
        decoded = []
        for frame in self.frames:
            assert frame[0] == MESSAGE_DATA, frame[:1]
            sub_id, log_time_ns = struct.unpack_from('<IQ', frame, 1)
            topic = ids[sub_id]
            type_name = self.channels[topic]['schemaName']
            decoded.append((topic, log_time_ns,
                            typestore().deserialize_cdr(frame[13:], type_name)))
        return decoded


def _forces(client, ids):
    return [message.wrench.force.z for topic, _, message in client.messages(ids)
            if topic == FORCE_TOPIC]


def test_view_forwards_real_messages_decodable_as_published(start_node, ros_probe):
    started = time.monotonic()
    view = start_node('vt-dynamics', ['view', '--port', '0'])
    ready = view.wait_for_log(rf'{contract.READY_LOG}.*(ws://127\.0\.0\.1:(\d+))',
                              timeout_s=60)
    url = ready.group(1)
    force = ros_probe.publisher(FORCE_TOPIC, WrenchStamped)  # reliable, as the nodes
    sigma = ros_probe.publisher(SIGMA_TOPIC, WrenchStamped, QoSProfile(
        depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))  # matched once the view adapts
    bands = ros_probe.publisher(BANDS_TOPIC, Float64MultiArray)
    diagnostics = ros_probe.publisher(DIAGNOSTICS_TOPIC, DiagnosticArray)
    for publisher in (force, sigma, bands, diagnostics):
        assert ros_probe.wait_for_matched(publisher, timeout_s=30), publisher.topic_name

    with connect(url, subprotocols=SUBPROTOCOLS, open_timeout=20) as socket:
        client = FoxgloveClient(socket)
        # Every topic of the contract is advertised from the start, with its ros2msg schema.
        expected = {contract.absolute(topic): type_name
                    for topic, type_name in contract.VEHICLE_TOPICS}
        assert client.receive_until(lambda: set(client.channels) >= set(expected), 20), \
            sorted(set(expected) - set(client.channels))
        assert client.server_info is not None
        assert client.socket.subprotocol in SUBPROTOCOLS
        assert set(client.channels) == set(expected)
        for topic, channel in client.channels.items():
            assert channel['encoding'] == 'cdr', channel
            assert channel['schemaEncoding'] == 'ros2msg', channel
            assert channel['schemaName'] == expected[topic], channel
            schema, _ = typestore().generate_msgdef(expected[topic], ros_version=2)
            assert channel['schema'] == schema, channel
        assert '\nMSG: geometry_msgs/Vector3\n' in client.channels[FORCE_TOPIC]['schema']

        ids = client.subscribe([FORCE_TOPIC, SIGMA_TOPIC, BANDS_TOPIC, DIAGNOSTICS_TOPIC])
        # The server applies a subscription asynchronously: markers until one comes through.
        markers = 0
        deadline = time.monotonic() + 20
        while MARKER_N not in _forces(client, ids):
            assert time.monotonic() < deadline, 'no marker arrived'
            force.publish(_wrench(MARKER_N))
            markers += 1
            client.receive_until(lambda: MARKER_N in _forces(client, ids), 0.1)
        sent_ns = time.time_ns()
        for index, value in enumerate(FORCES_N):
            force.publish(_wrench(value, stamp_ns=index * 1_000_000))
        sigma.publish(_wrench(123.25))
        bands.publish(Float64MultiArray(data=[1.5, 2.5, 4.0]))
        diagnostics.publish(DiagnosticArray(status=[DiagnosticStatus(
            level=DiagnosticStatus.WARN, name='force_monitor: stream', message='viewer test',
            values=[KeyValue(key=contract.RECEIVED, value='7')])]))

        def all_arrived():
            topics = [topic for topic, _, _ in client.messages(ids)]
            return (_forces(client, ids)[-1:] == FORCES_N[-1:]
                    and {SIGMA_TOPIC, BANDS_TOPIC, DIAGNOSTICS_TOPIC} <= set(topics))
        assert client.receive_until(all_arrived, 30), _forces(client, ids)[-5:]
        decoded = client.messages(ids)

    # The forces arrive complete and in order, after the markers.
    forces = [value for value in _forces(client, ids) if value != MARKER_N]
    assert forces == FORCES_N
    force_messages = [message for topic, _, message in decoded if topic == FORCE_TOPIC
                      and message.wrench.force.z != MARKER_N]
    assert [contract.stamp_to_ns(m.header.stamp) for m in force_messages] == [
        index * 1_000_000 for index in range(len(FORCES_N))]
    assert force_messages[0].header.frame_id == contract.AXLE_FRAMES[0]
    # Log time = receive time (system clock), not the simulated header stamps.
    log_times = [log_ns for topic, log_ns, _ in decoded if topic == FORCE_TOPIC]
    assert log_times == sorted(log_times)
    assert sent_ns - 60e9 < log_times[-1] < time.time_ns() + 1e9
    by_topic = {topic: message for topic, _, message in decoded}
    assert by_topic[SIGMA_TOPIC].wrench.force.z == 123.25
    assert list(by_topic[BANDS_TOPIC].data) == [1.5, 2.5, 4.0]
    (status,) = [status for topic, _, message in decoded if topic == DIAGNOSTICS_TOPIC
                 for status in message.status if status.message == 'viewer test']
    assert (status.name, status.level, status.message) == (
        'force_monitor: stream', contract.WARN, 'viewer test')
    assert [(pair.key, pair.value) for pair in status.values] == [(contract.RECEIVED, '7')]

    # On SIGINT the view says what it forwarded and that it lost nothing.
    assert view.stop() == 0, view.log_text()[-2000:]
    summary = re.search(rf'{contract.VIEW_SUMMARY_LOG}(\d+) messages, lost (\d+): (.*)',
                        view.log_text())
    assert summary, view.log_text()[-2000:]
    assert int(summary.group(2)) == 0, summary.group(0)
    counts = dict(part.split(': ') for part in summary.group(3).split(', '))
    assert counts[FORCE_TOPIC] == str(markers + len(FORCES_N)), summary.group(0)
    assert (counts[SIGMA_TOPIC], counts[BANDS_TOPIC]) == ('1', '1'), summary.group(0)
    assert int(counts[DIAGNOSTICS_TOPIC]) >= 1, summary.group(0)
    print(f'viewer test: {time.monotonic() - started:.1f} s, {markers} marker(s)')
