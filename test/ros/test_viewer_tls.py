"""
``vt-dynamics view --tls-cert/--tls-key``: the Foxglove server over ``wss://``.

A self-signed certificate for 127.0.0.1 (made with the ``openssl`` command; skipped without
it); a WebSocket client that trusts exactly that certificate subscribes over TLS and decodes
a force published over DDS; a plain ``ws://`` client gets no session.
"""

import json
import shutil
import ssl
import struct
import subprocess
import time

from geometry_msgs.msg import WrenchStamped
import pytest
from vt_dynamics import contract
from vt_dynamics.io.bags import typestore
from websockets.sync.client import connect

SUBPROTOCOLS = ['foxglove.sdk.v1', 'foxglove.websocket.v1']
FORCE_TOPIC = contract.absolute(contract.FORCE_TOPICS[0])


@pytest.fixture
def certificate(tmp_path):
    """Make a self-signed certificate and key for 127.0.0.1; return their paths."""
    if shutil.which('openssl') is None:
        pytest.skip('the openssl command is needed to make the test certificate')
    cert, key = tmp_path / 'view.crt', tmp_path / 'view.key'
    subprocess.run(['openssl', 'req', '-x509', '-newkey', 'ec', '-pkeyopt',
                    'ec_paramgen_curve:prime256v1', '-nodes', '-keyout', str(key), '-out',
                    str(cert), '-days', '2', '-subj', '/CN=127.0.0.1', '-addext',
                    'subjectAltName=IP:127.0.0.1'], check=True, capture_output=True)
    return cert, key


def _receive_json(socket, op, timeout_s=20.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        message = socket.recv(timeout=timeout_s)
        if isinstance(message, str) and json.loads(message)['op'] == op:
            return json.loads(message)
    raise TimeoutError(op)


def test_view_serves_wss_with_the_given_certificate(start_node, ros_probe, certificate):
    cert, key = certificate
    view = start_node('vt-dynamics', ['view', '--port', '0', '--tls-cert', cert,
                                      '--tls-key', key])
    ready = view.wait_for_log(rf'{contract.READY_LOG}.*(wss://127\.0\.0\.1:(\d+))', 60)
    url, port = ready.group(1), ready.group(2)
    force = ros_probe.publisher(FORCE_TOPIC, WrenchStamped)
    assert ros_probe.wait_for_matched(force, timeout_s=30)
    context = ssl.create_default_context(cafile=str(cert))
    with connect(url, subprotocols=SUBPROTOCOLS, ssl=context, open_timeout=20) as socket:
        assert _receive_json(socket, 'serverInfo')['name'] == 'vt_dynamics'
        channels = {}
        while FORCE_TOPIC not in channels:
            channels.update({c['topic']: c for c in _receive_json(socket, 'advertise')[
                'channels']})
        socket.send(json.dumps({'op': 'subscribe', 'subscriptions': [
            {'id': 1, 'channelId': channels[FORCE_TOPIC]['id']}]}))
        received = []
        deadline = time.monotonic() + 20.0
        while not received and time.monotonic() < deadline:
            message = WrenchStamped()
            message.wrench.force.z = 1234.5
            force.publish(message)
            try:
                frame = socket.recv(timeout=0.5)
            except TimeoutError:
                continue
            if isinstance(frame, bytes) and frame[0] == 0x01:
                assert struct.unpack_from('<I', frame, 1)[0] == 1
                received.append(typestore().deserialize_cdr(
                    frame[13:], 'geometry_msgs/msg/WrenchStamped'))
        assert received and received[0].wrench.force.z == 1234.5
    # Without TLS the server answers no WebSocket session.
    with pytest.raises(Exception):
        with connect(f'ws://127.0.0.1:{port}', subprotocols=SUBPROTOCOLS,
                     open_timeout=5) as plain:
            plain.recv(timeout=5)


def test_view_refuses_half_a_tls_setup(start_node, certificate):
    cert, _ = certificate
    view = start_node('vt-dynamics', ['view', '--port', '0', '--tls-cert', cert])
    assert view.wait(timeout_s=30) == 1
    assert 'error: --tls-cert and --tls-key go together' in view.log_text(), view.log_text()
