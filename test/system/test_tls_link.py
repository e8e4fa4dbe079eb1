"""
An encrypted link between the kit's two hosts: Fast DDS TCPv4 with TLS, mutual verification.

Host a listens (TLS server), host b connects (TLS client), builtin transports off. Certificates
of one CA (made by :mod:`vt_dynamics.ros.secure_setup` with the ``openssl`` command; skipped
without it): a topic crosses the link. A participant on b with a certificate of another CA, or
with plain TCP, receives nothing of a's topic and cannot inject into it (Fast DDS logs
``Handshake failed: certificate verify failed``). Several processes per host:
``test_tls_chain.py``.
"""

import shutil
import sys
import textwrap

import pytest
from vt_dynamics.ros.domain import isolated_ros_env
from vt_dynamics.ros.processes import NodeProcess
from vt_dynamics.ros.secure_setup import make_ca, make_host_certificate
from vt_dynamics.ros.tls_profile import (metatraffic_unicast_port, stranger_exited,
                                         tls_tcp_profile, TlsFiles)
from vt_dynamics.testing.netns import namespace_support, TwoHostNetwork

PORT = 5100
TALKER = textwrap.dedent("""
    import sys, time, rclpy
    from std_msgs.msg import String
    rclpy.init(); node = rclpy.create_node('tls_talker')
    pub = node.create_publisher(String, 'chatter', 10)
    end, sent = time.monotonic() + float(sys.argv[1]), 0
    while time.monotonic() < end:
        pub.publish(String(data=f'hello {sent}')); sent += 1
        rclpy.spin_once(node, timeout_sec=0.05)
    print('talker sent', sent, flush=True)
""")
LISTENER = textwrap.dedent("""
    import sys, time, rclpy
    from std_msgs.msg import String
    rclpy.init(); node = rclpy.create_node('tls_listener'); got = []
    node.create_subscription(String, 'chatter', lambda m: got.append(m.data), 10)
    end = time.monotonic() + float(sys.argv[1])
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    print('listener received', len(got), flush=True)
""")


def _certificates(folder):
    """Make a CA, hosts a and b signed by it, and host r signed by another CA."""
    for ca in ('ca', 'rogue_ca'):
        (folder / ca).mkdir()
        make_ca(folder / ca, name=ca, days=2)
    for host, ca in (('a', 'ca'), ('b', 'ca'), ('r', 'rogue_ca')):
        make_host_certificate(folder / ca, folder / host, f'host_{host}', days=2)


@pytest.fixture
def network():
    supported, reason = namespace_support()
    if not supported:
        pytest.skip(f'cannot create network namespaces: {reason}')
    if shutil.which('openssl') is None:
        pytest.skip('the openssl command is needed to make the test certificates')
    net = TwoHostNetwork(subnet='10.222.23.0').create()
    yield net
    net.delete()


def _run_pair(network, folder, server_script, client_script, client_host):
    """Run the server script on a and the client script on b; return their logs."""
    base = isolated_ros_env()
    for name in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_STATIC_PEERS',
                 'FASTDDS_BUILTIN_TRANSPORTS'):
        base.pop(name, None)
    files = {host: TlsFiles(*(str(folder / host / name)
                              for name in ('key.pem', 'cert.pem', 'ca.crt')))
             for host in 'abr'}
    server_xml = folder / 'a.xml'
    server_xml.write_text(tls_tcp_profile(files['a'], 'SERVER', listening_port=PORT))
    client_xml = folder / f'{client_host}.xml'
    peer = (network.addresses['a'], PORT, metatraffic_unicast_port(base['ROS_DOMAIN_ID']))
    if client_host == 'plain':
        text = tls_tcp_profile(files['b'], 'CLIENT', server=peer)
        text = text[:text.index('<tls>')] + text[text.index('</tls>') + len('</tls>'):]
    else:
        text = tls_tcp_profile(files[client_host], 'CLIENT', server=peer)
    client_xml.write_text(text)
    processes = []
    for side, script, xml, duration in (('a', server_script, server_xml, 12),
                                        ('b', client_script, client_xml, 10)):
        env = dict(base, FASTRTPS_DEFAULT_PROFILES_FILE=str(xml))
        processes.append(NodeProcess(network.ip, network.command(
            side, [sys.executable, '-c', script, duration])[1:], env=env,
            log_path=folder / f'{side}-{client_host}.log').start())
    try:
        for process, host in zip(processes, ('a', client_host)):
            code = process.wait(timeout_s=40.0)
            if host == 'plain':
                # The stranger's own Fast DDS may abort as it exits (tls_profile docs).
                assert stranger_exited(code, process.log_text()), process.log_text()
            else:
                assert code == 0, process.log_text()
    finally:
        for process in processes:
            process.stop()
    return [process.log_text() for process in processes]


def _received(log):
    return int(log.split('listener received ')[1].split()[0])


def test_tls_carries_the_topic_only_between_holders_of_the_ca(network, tmp_path):
    _certificates(tmp_path)
    server, client = _run_pair(network, tmp_path, TALKER, LISTENER, 'b')
    print(client.strip().splitlines()[-1])
    assert _received(client) > 20, (server, client)
    for rogue in ('r', 'plain'):
        # Another CA's certificate, or no TLS at all: it receives nothing ...
        server, client = _run_pair(network, tmp_path, TALKER, LISTENER, rogue)
        print(rogue, client.strip().splitlines()[-1])
        assert _received(client) == 0, (rogue, client)
        if rogue == 'r':
            assert 'Handshake failed: certificate verify failed' in client, client
        # ... and cannot inject.
        server, client = _run_pair(network, tmp_path, LISTENER, TALKER, rogue)
        assert _received(server) == 0, (rogue, server)
