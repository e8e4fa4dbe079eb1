"""
The chain between the kit's two hosts over TLS: a discovery server and several processes a host.

``vt-dynamics secure init`` makes the CA, the hosts' certificates and profiles; on host a the
discovery server (``vt-dynamics secure server``), ``dynamics_node``, ``irregularity_source``
and a probe; on host b an honest probe, one with a certificate of another CA and one with plain
TCP. Every process is a separate participant with its own TLS connections (the server only
relays locators), so this is the several-processes-per-host case that simple discovery over
TCP could not do. Checked: the forces reach b, the probes of a and b hear each other, the
rogue and the plain participant receive nothing and inject nothing, and nothing of the honest
traffic is readable on b's veth.
"""

import json
import shutil
import subprocess
import sys
import textwrap

import pytest
from vt_dynamics.ros.domain import isolated_ros_env
from vt_dynamics.ros.processes import console_script, NodeProcess, ros_args
from vt_dynamics.ros.secure_setup import init_secure_dir, secure_env, server_env
from vt_dynamics.ros.tls_profile import stranger_exited
from vt_dynamics.testing.netns import namespace_support, TwoHostNetwork

SOURCE = {'track': 'low', 'seed': 22, 'spacing_m': 0.25, 'length_m': 300.0,
          'speed_mps': 250.0 / 3.6, 'stamp_origin_s': 100.0, 'time_scale': 1.0,
          'wait_for_subscribers': 1, 'exit_when_done': True}
#: Text only the honest probe of host a publishes: readable on the wire only without TLS.
SECRET = 'honest_a_payload'
PROBE = textwrap.dedent("""
    import json, sys, time, rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from geometry_msgs.msg import WrenchStamped
    from std_msgs.msg import String
    name, duration, text = sys.argv[1], float(sys.argv[2]), sys.argv[3]
    rclpy.init(); node = rclpy.create_node('probe_' + name)
    heard, forces = {}, [0]
    def on_probe(message):
        sender = message.data.split()[0]
        heard[sender] = heard.get(sender, 0) + 1
    node.create_subscription(String, 'probe', on_probe, 10)
    force_sub = node.create_subscription(
        WrenchStamped, '/wheel_force/axle_1', lambda m: on_force(m),
        QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    span = []
    def on_force(message):
        forces[0] += 1
        stamp = message.header.stamp.sec * 10**9 + message.header.stamp.nanosec
        span[:] = [span[0] if span else stamp, stamp]
    pub = node.create_publisher(String, 'probe', 10)
    end, sent, next_t, announced = time.monotonic() + duration, 0, time.monotonic(), False
    while time.monotonic() < end:
        if time.monotonic() >= next_t:
            pub.publish(String(data=f'{name} {text} {sent}')); sent += 1; next_t += 0.1
        rclpy.spin_once(node, timeout_sec=0.01)
        if not announced and force_sub.get_publisher_count() >= 1:
            print('matched', flush=True); announced = True
    heard.pop(name, None)
    print('PROBE', json.dumps({'sent': sent, 'heard': heard, 'forces': forces[0],
                               'span_ns': span}), flush=True)
""")
SNIFF = textwrap.dedent("""
    import socket, sys, time
    sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.ntohs(3))
    sock.bind((sys.argv[1], 0)); sock.settimeout(0.2)
    end, frames, hits = time.monotonic() + float(sys.argv[2]), 0, 0
    needles = [text.encode() for text in sys.argv[3:]]
    while time.monotonic() < end:
        try:
            frame = sock.recv(65536)
        except socket.timeout:
            continue
        frames += 1; hits += sum(needle in frame for needle in needles)
    print('SNIFF', json.dumps({'frames': frames, 'hits': hits}), flush=True)
""").replace('import socket, sys, time', 'import json, socket, sys, time')
PROBE_S = 40.0


@pytest.fixture
def network():
    supported, reason = namespace_support()
    if not supported:
        pytest.skip(f'cannot create network namespaces: {reason}')
    if shutil.which('openssl') is None:
        pytest.skip('the openssl command is needed to make the certificates')
    net = TwoHostNetwork(prefix='vttlschain', subnet='10.222.24.0').create()
    yield net
    net.delete()


def _plain(profile_path, out_path):
    """Write the client profile without its ``<tls>`` block: plain TCP to the same server."""
    text = profile_path.read_text()
    out_path.write_text(text[:text.index('<tls>')] + text[text.index('</tls>') + 6:])
    return out_path


def _report(process, tag):
    lines = [line for line in process.log_text().splitlines() if line.startswith(tag + ' ')]
    assert lines, process.log_text()
    return json.loads(lines[-1][len(tag) + 1:])


def test_chain_crosses_tls_and_strangers_get_nothing(network, tmp_path):
    address = network.addresses['a']
    init_secure_dir(tmp_path / 'rig', ['a', 'b'], address, 5100)
    # Another CA, whose host certificate is valid but not ours; its profile aims at our server.
    init_secure_dir(tmp_path / 'rogue', ['r'], address, 5100)
    base = isolated_ros_env()
    env = {host: secure_env(base, tmp_path / 'rig', host) for host in 'ab'}
    env['r'] = secure_env(base, tmp_path / 'rogue', 'r')
    env['plain'] = dict(env['b'], FASTRTPS_DEFAULT_PROFILES_FILE=str(_plain(
        tmp_path / 'rig' / 'b' / 'client.xml', tmp_path / 'plain.xml')))
    started = {}

    def start(name, side, arguments, process_env):
        started[name] = NodeProcess(network.ip, network.command(side, arguments)[1:],
                                    env=process_env, log_path=tmp_path / f'{name}.log').start()
        return started[name]

    try:
        start('server', 'a', [console_script('vt-dynamics'), 'secure', 'server',
                              tmp_path / 'rig'], server_env(base, tmp_path / 'rig'))
        start('sniffer', 'b', [sys.executable, '-c', SNIFF, network.devices['b'], PROBE_S,
                               SECRET, 'dynamics_node'], base)
        dynamics = start('dynamics_node', 'a', [console_script('dynamics_node')], env['a'])
        for name, side in (('a', 'a'), ('b', 'b'), ('r', 'b'), ('plain', 'b')):
            text = SECRET if name == 'a' else 'x'
            start(name, side, [sys.executable, '-c', PROBE, name, PROBE_S, text], env[name])
        dynamics.wait_for_log('ready: ', timeout_s=30.0)
        for name in ('a', 'b'):
            started[name].wait_for_log('matched', timeout_s=30.0)
        source = start('source', 'a', [console_script('irregularity_source'),
                                       *ros_args(SOURCE)], env['a'])
        assert source.wait(timeout_s=60.0) == 0, source.log_text()
        for name in ('a', 'b', 'r', 'plain', 'sniffer'):
            code = started[name].wait(timeout_s=PROBE_S + 30.0)
            log = started[name].log_text()
            # The plain stranger's own Fast DDS may abort as it exits (tls_profile docs).
            assert stranger_exited(code, log) if name == 'plain' else code == 0, log
        assert dynamics.is_running() and started['server'].is_running()
    finally:
        for process in started.values():
            process.stop()
    probes = {name: _report(started[name], 'PROBE') for name in ('a', 'b', 'r', 'plain')}
    sniffed = _report(started['sniffer'], 'SNIFF')
    print(json.dumps({'probes': probes, 'sniffed': sniffed}))
    # The chain's forces cross to b: as many as reach the probe beside the node on a (about
    # 4000 of axle 1 for the 300 m at 250 km/h, 3981 in the first run here).
    assert probes['a']['forces'] > 3000, probes
    # b may match the node's writer later than a (through the discovery server) and miss the
    # start: what it missed before its first force is not loss. From its first force to its
    # last it gets every 1 ms step, and it ends with a.
    first_ns, last_ns = probes['b']['span_ns']
    assert probes['b']['forces'] == (last_ns - first_ns) // 1_000_000 + 1, probes
    assert probes['b']['span_ns'][1] == probes['a']['span_ns'][1], probes
    assert probes['b']['forces'] >= 0.8 * probes['a']['forces'], probes
    assert probes['a']['heard'].get('b', 0) > 20 and probes['b']['heard'].get('a', 0) > 20
    for stranger in ('r', 'plain'):
        # Nothing reaches them, and nothing of theirs reaches anyone.
        assert (probes[stranger]['forces'], probes[stranger]['heard']) == (0, {}), probes
        assert all(stranger not in probes[name]['heard'] for name in ('a', 'b')), probes
    assert 'Handshake failed' in started['r'].log_text(), started['r'].log_text()
    # The honest traffic crossed b's veth, none of it readable.
    assert sniffed['frames'] > 500 and sniffed['hits'] == 0, sniffed


@pytest.mark.timing  # the demo at real time
def test_demo_secure_runs_the_chain_over_tls(ros_env, tmp_path):
    """``demo --secure DIR`` on one host: its children, its listener and a probe over TLS."""
    if shutil.which('openssl') is None:
        pytest.skip('the openssl command is needed to make the certificates')
    # A port of this test's domain: loopback is shared with whatever else runs here.
    port = 15000 + int(ros_env['ROS_DOMAIN_ID'])
    init_secure_dir(tmp_path / 'rig', ['a'], '127.0.0.1', port)
    init_secure_dir(tmp_path / 'rogue', ['r'], '127.0.0.1', port)
    probes = {name: NodeProcess(sys.executable, ['-c', PROBE, name, 25.0, 'x'],
                                env=secure_env(ros_env, tmp_path / folder, name),
                                log_path=tmp_path / f'{name}.log')
              for name, folder in (('a', 'rig'), ('r', 'rogue'))}
    try:
        for probe in probes.values():
            probe.start()
        completed = subprocess.run(
            [console_script('vt-dynamics'), 'demo', '--duration', '5', '--secure',
             str(tmp_path / 'rig'), '--out', str(tmp_path / 'demo')], env=ros_env,
            capture_output=True, text=True, timeout=150)
        for probe in probes.values():
            assert probe.wait(timeout_s=60.0) == 0, probe.log_text()
    finally:
        for probe in probes.values():
            probe.stop()
    assert completed.returncode == 0, completed.stderr[-2000:] + completed.stdout[-2000:]
    assert f'over TLS: the discovery server at 127.0.0.1:{port}' in completed.stdout
    summary = json.loads((tmp_path / 'demo' / 'demo_summary.json').read_text())
    assert all(entry['samples'] > 4000 for entry in summary['axles']), summary['axles']
    report = {name: _report(probe, 'PROBE') for name, probe in probes.items()}
    print(json.dumps(report))
    # The chain's forces reach another TLS client of the rig; the stranger gets nothing.
    assert report['a']['forces'] > 4000 and report['r']['forces'] == 0, report
    assert report['r']['heard'] == {} and 'r' not in report['a']['heard'], report
    server_log = (tmp_path / 'demo' / 'logs' / 'discovery_server.log').read_text()
    assert 'discovery server running' in server_log, server_log
