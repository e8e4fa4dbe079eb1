"""
Experiment (issue 22, requirement 6): a Fast DDS discovery server over TCPv4 + TLS.

Two network namespaces (the kit's two hosts); on host a a discovery SERVER participant and two
mesh processes, on host b two mesh processes, all CLIENTs of the server, TLS TCPv4 only. Every
mesh process publishes on ``mesh`` and counts what it receives from every other one. Then a
rogue-CA client and a plain-TCP client on b. Writes the XML, the logs and a ``counts.json`` to
the folder given. Run as root: ``python experiment.py OUT [--variant NAME]``.
"""

import argparse
import json
from pathlib import Path
import subprocess
import sys
import textwrap
import time

from vt_dynamics.ros.domain import isolated_ros_env
from vt_dynamics.ros.processes import NodeProcess
from vt_dynamics.testing.netns import TwoHostNetwork

SERVER_PREFIX = '44.53.00.5f.45.50.52.4f.53.49.4d.41'
SERVER_PORT = 5100
MESH = textwrap.dedent("""
    import json, sys, time, rclpy
    from std_msgs.msg import String
    name, duration = sys.argv[1], float(sys.argv[2])
    rclpy.init(); node = rclpy.create_node('mesh_' + name); got = {}; first = {}
    start = time.monotonic()
    def take(message):
        sender = message.data.split()[0]
        got[sender] = got.get(sender, 0) + 1
        first.setdefault(sender, round(time.monotonic() - start, 2))
    node.create_subscription(String, 'mesh', take, 10)
    pub = node.create_publisher(String, 'mesh', 10)
    end, sent, next_t = time.monotonic() + duration, 0, time.monotonic()
    while time.monotonic() < end:
        if time.monotonic() >= next_t:
            pub.publish(String(data=f'{name} {sent}')); sent += 1; next_t += 0.1
        rclpy.spin_once(node, timeout_sec=0.02)
    got.pop(name, None)
    first.pop(name, None)
    print('MESH', json.dumps({'name': name, 'sent': sent, 'received': got, 'first_s': first,
                              'cpu_s': round(time.process_time(), 2),
                              'seen': sorted(info.node_name for info in
                                             node.get_publishers_info_by_topic('mesh'))}),
          flush=True)
""")
SNIFF = textwrap.dedent("""
    import socket, sys, time
    # Every frame on host b's veth for the run: is any of the chain's text readable on the wire?
    sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.ntohs(3))
    sock.bind((sys.argv[1], 0)); sock.settimeout(0.2)
    end, frames, size, hits = time.monotonic() + float(sys.argv[2]), 0, 0, {}
    needles = [n.encode() for n in sys.argv[3:]]
    while time.monotonic() < end:
        try:
            frame = sock.recv(65536)
        except socket.timeout:
            continue
        frames += 1; size += len(frame)
        for needle in needles:
            if needle in frame:
                hits[needle.decode()] = hits.get(needle.decode(), 0) + 1
    print('SNIFF', frames, 'frames', size, 'bytes', 'plaintext hits', hits, flush=True)
""")
SERVER = textwrap.dedent("""
    import sys, time, rclpy
    rclpy.init(); node = rclpy.create_node('discovery_server')
    end = time.monotonic() + float(sys.argv[1])
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.1)
    print('server done, cpu_s', round(time.process_time(), 2), flush=True)
""")


def openssl(folder, *arguments):
    subprocess.run(['openssl', *arguments], cwd=folder, check=True, capture_output=True)


def certificates(folder):
    """CA 'ca' signs hosts a and b; 'rogue_ca' signs host r."""
    for ca in ('ca', 'rogue_ca'):
        openssl(folder, 'ecparam', '-name', 'prime256v1', '-genkey', '-noout', '-out',
                f'{ca}.key')
        openssl(folder, 'req', '-new', '-x509', '-sha256', '-key', f'{ca}.key', '-out',
                f'{ca}.crt', '-days', '2', '-subj', f'/CN={ca}')
    for host, ca in (('a', 'ca'), ('b', 'ca'), ('r', 'rogue_ca')):
        openssl(folder, 'ecparam', '-name', 'prime256v1', '-genkey', '-noout', '-out',
                f'{host}.key')
        openssl(folder, 'req', '-new', '-sha256', '-key', f'{host}.key', '-out', f'{host}.csr',
                '-subj', f'/CN=host_{host}')
        openssl(folder, 'x509', '-req', '-in', f'{host}.csr', '-CA', f'{ca}.crt', '-CAkey',
                f'{ca}.key', '-CAcreateserial', '-out', f'{host}.crt', '-days', '2', '-sha256')


def tls_block(folder, host, role):
    if host == 'plain':
        return ''
    ca = 'rogue_ca' if host == 'r' else 'ca'
    return f"""<tls>
     <private_key_file>{folder}/{host}.key</private_key_file>
     <cert_chain_file>{folder}/{host}.crt</cert_chain_file>
     <verify_file>{folder}/{ca}.crt</verify_file>
     <verify_mode><verify>VERIFY_PEER</verify><verify>VERIFY_FAIL_IF_NO_PEER_CERT</verify></verify_mode>
     <options><option>DEFAULT_WORKAROUNDS</option><option>NO_COMPRESSION</option><option>NO_SSLV2</option><option>NO_SSLV3</option></options>
     <handshake_role>{role}</handshake_role>
    </tls>"""


def profile(folder, host, discovery, listen_port, server_address, role='DEFAULT'):
    """XML of one process: the server (discovery 'SERVER') or a client."""
    listen = f'<listening_ports><port>{listen_port}</port></listening_ports>'
    locator = (f'<locator><tcpv4><address>{server_address}</address>'
               f'<physical_port>{SERVER_PORT}</physical_port><port>{SERVER_PORT}</port>'
               '</tcpv4></locator>')
    if discovery == 'SERVER':
        rtps_head = f'<prefix>{SERVER_PREFIX}</prefix>'
        builtin = ('<discovery_config><discoveryProtocol>SERVER</discoveryProtocol>'
                   f'</discovery_config><metatrafficUnicastLocatorList>{locator}'
                   '</metatrafficUnicastLocatorList>')
    else:
        rtps_head = ''
        builtin = (f'<discovery_config><discoveryProtocol>{discovery}</discoveryProtocol>'
                   f'<discoveryServersList><RemoteServer prefix="{SERVER_PREFIX}">'
                   f'<metatrafficUnicastLocatorList>{locator}</metatrafficUnicastLocatorList>'
                   '</RemoteServer></discoveryServersList></discovery_config>')
    return f"""<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
 <profiles>
  <transport_descriptors>
   <transport_descriptor>
    <transport_id>vt_tls_tcp</transport_id>
    <type>TCPv4</type>
    {listen}
    {tls_block(folder, host, role)}
   </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="vt_tls_participant" is_default_profile="true">
   <rtps>
    {rtps_head}
    <userTransports><transport_id>vt_tls_tcp</transport_id></userTransports>
    <useBuiltinTransports>false</useBuiltinTransports>
    <builtin>{builtin}</builtin>
   </rtps>
  </participant>
 </profiles>
</dds>
"""


def run(out, variant, duration):
    out.mkdir(parents=True, exist_ok=True)
    folder = out.resolve()
    certificates(folder)
    net = TwoHostNetwork(prefix='vtls81', subnet='10.222.81.0').create()
    try:
        base = isolated_ros_env(domain_id=81)
        for name in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_STATIC_PEERS',
                     'FASTDDS_BUILTIN_TRANSPORTS', 'ROS_DISCOVERY_SERVER'):
            base.pop(name, None)
        address = net.addresses['a']
        discovery = variant.get('discovery', 'CLIENT')
        role = variant.get('role', 'DEFAULT')
        # name: (side, cert host, profile kind, listening port)
        members = {'a1': ('a', 'a', 5101), 'a2': ('a', 'a', 5102),
                   'b1': ('b', 'b', 5111), 'b2': ('b', 'b', 5112)}
        if variant.get('plain_all'):
            members = {k: (s, 'plain', p) for k, (s, _, p) in members.items()}
        if variant.get('auto_ports'):
            members = {k: (s, h, 0) for k, (s, h, _) in members.items()}
        for extra in variant.get('extra', ()):
            members[extra] = ('b', extra, 5120 if extra == 'r' else 5121)
        processes = []
        xml = folder / 'server.xml'
        xml.write_text(profile(folder, 'plain' if variant.get('plain_all') else 'a', 'SERVER',
                               SERVER_PORT, address, role))
        processes.append(('server', NodeProcess(net.ip, net.command(
            'a', [sys.executable, '-c', SERVER, duration + 6])[1:],
            env=dict(base, FASTRTPS_DEFAULT_PROFILES_FILE=str(xml)),
            log_path=folder / 'server.log').start()))
        processes.append(('sniffer', NodeProcess(net.ip, net.command(
            'b', [sys.executable, '-c', SNIFF, net.devices['b'], duration + 4, 'rt/mesh',
                  'b1 1', 'a1 1', 'std_msgs'])[1:], env=base,
            log_path=folder / 'sniffer.log').start()))
        time.sleep(1.0)
        for name, (side, host, port) in members.items():
            xml = folder / f'{name}.xml'
            xml.write_text(profile(folder, host, discovery, port, address, role))
            processes.append((name, NodeProcess(net.ip, net.command(
                side, [sys.executable, '-c', MESH, name, duration,
                       *variant.get('ros_args', ())])[1:],
                env=dict(base, FASTRTPS_DEFAULT_PROFILES_FILE=str(xml)),
                log_path=folder / f'{name}.log').start()))
        counts = {}
        try:
            for name, process in processes:
                code = process.wait(timeout_s=duration + 40)
                text = process.log_text()
                line = next((ln for ln in text.splitlines() if ln.startswith('MESH ')), None)
                counts[name] = {'returncode': code,
                                **(json.loads(line[5:]) if line else {})}
                if name in ('server', 'sniffer'):
                    counts[name]['last_line'] = text.strip().splitlines()[-1]
        finally:
            for _, process in processes:
                process.stop()
        (folder / 'counts.json').write_text(json.dumps(
            {'variant': variant, 'counts': counts}, indent=1) + '\n')
        print(json.dumps({'variant': variant, 'counts': counts}, indent=1))
    finally:
        net.delete()


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument('out', type=Path)
    parser.add_argument('--variant', default='{}', help='JSON: discovery, role, auto_ports, extra')
    parser.add_argument('--duration', type=float, default=12.0)
    args = parser.parse_args()
    run(args.out, json.loads(args.variant), args.duration)


if __name__ == '__main__':
    main()
