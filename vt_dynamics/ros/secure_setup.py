"""
A folder of TLS material for the chain between hosts: CA, host certificates, Fast DDS profiles.

:func:`init_secure_dir` makes a CA and, for each host, a key and a certificate signed by it
(ECDSA P-256, the ``openssl`` command), and writes ``secure.json`` (hosts, the discovery
server's address and TCP port). :func:`secure_env` gives a process the Fast DDS profile of its
host: TLS TCPv4 only, a CLIENT of the discovery server; :func:`server_env` the profile of the
server itself, which :func:`run_discovery_server` runs. Every participant presents its host's
certificate and accepts only peers with a certificate of the same CA, so a participant without
one neither receives nor injects anything (``test/system/test_tls_chain.py``). See
``doc/secure_links.md``.

Layout::

    DIR/secure.json         hosts, server host, address and port
    DIR/ca.crt, DIR/ca.key  the CA (keep ca.key off the hosts: only adding hosts needs it)
    DIR/HOST/key.pem, cert.pem, ca.crt   one host's files (copy DIR/HOST and DIR/secure.json
                                         into a DIR of that host)
    DIR/HOST/client.xml (server.xml)     the profiles, rewritten where the folder is used
"""

import json
import os
from pathlib import Path
import re
import shutil
import subprocess

from vt_dynamics.ros.tls_profile import (discovery_client_profile, discovery_server_profile,
                                         TlsFiles)

#: TCP port of the discovery server unless told otherwise.
DEFAULT_SERVER_PORT = 5100
#: Validity of the certificates unless told otherwise [days].
DEFAULT_DAYS = 365
_HOST_NAME = re.compile(r'^[A-Za-z0-9][A-Za-z0-9_.-]{0,62}$')
#: Variables that would bring another discovery or transport (plain UDP) into the process.
CLEARED_VARIABLES = ('ROS_STATIC_PEERS', 'FASTDDS_BUILTIN_TRANSPORTS',
                     'ROS_DISCOVERY_SERVER', 'ROS_SUPER_CLIENT')


def _openssl(folder, *arguments):
    if shutil.which('openssl') is None:
        raise OSError('the openssl command is needed to make the certificates (apt-get '
                      'install openssl)')
    result = subprocess.run(['openssl', *arguments], cwd=folder, capture_output=True,
                            text=True, check=False)
    if result.returncode != 0:
        raise OSError(f'openssl {arguments[0]} failed: {result.stderr.strip()}')


def make_ca(folder, name='vt_dynamics rig CA', days=DEFAULT_DAYS):
    """Write ``ca.key`` and the self-signed ``ca.crt`` (ECDSA P-256) into ``folder``."""
    _openssl(folder, 'ecparam', '-name', 'prime256v1', '-genkey', '-noout', '-out', 'ca.key')
    _openssl(folder, 'req', '-new', '-x509', '-sha256', '-key', 'ca.key', '-out', 'ca.crt',
             '-days', str(int(days)), '-subj', f'/CN={name}')


def make_host_certificate(ca_folder, out_folder, host, days=DEFAULT_DAYS):
    """Write ``key.pem``, ``cert.pem`` (CN ``host``, signed by the CA) and ``ca.crt``."""
    out = Path(out_folder)
    out.mkdir(parents=True, exist_ok=True)
    ca = Path(ca_folder).resolve()
    _openssl(out, 'ecparam', '-name', 'prime256v1', '-genkey', '-noout', '-out', 'key.pem')
    os.chmod(out / 'key.pem', 0o600)
    _openssl(out, 'req', '-new', '-sha256', '-key', 'key.pem', '-out', 'host.csr', '-subj',
             f'/CN={host}')
    _openssl(out, 'x509', '-req', '-in', 'host.csr', '-CA', str(ca / 'ca.crt'), '-CAkey',
             str(ca / 'ca.key'), '-CAcreateserial', '-CAserial', str(ca / 'ca.srl'),
             '-out', 'cert.pem', '-days', str(int(days)), '-sha256')
    (out / 'host.csr').unlink()
    shutil.copyfile(ca / 'ca.crt', out / 'ca.crt')


def parse_hosts(text):
    """Return the host names of ``'a,b'``; a clear ValueError for a bad or repeated name."""
    hosts = [name.strip() for name in str(text).split(',') if name.strip()]
    if not hosts:
        raise ValueError(f'hosts = {text!r}: give at least one host name, e.g. a,b')
    for name in hosts:
        if not _HOST_NAME.match(name):
            raise ValueError(f'host name {name!r} must be letters, digits, _ . - '
                             '(at most 63)')
    if len(set(hosts)) != len(hosts):
        raise ValueError(f'hosts = {text!r} names a host twice')
    return hosts


def init_secure_dir(folder, hosts, server_address, server_port=DEFAULT_SERVER_PORT,
                    days=DEFAULT_DAYS):
    """
    Make the CA, every host's certificate and profiles, and ``secure.json`` in ``folder``.

    The first host runs the discovery server, reached by the others at ``server_address``
    (its address on the link) and TCP ``server_port``. Refuses a folder that has a CA
    already: a new CA would lock out every host holding the old one's certificates.
    Returns the written ``secure.json`` as a dict.
    """
    folder = Path(folder)
    if (folder / 'ca.key').exists() or (folder / 'secure.json').exists():
        raise ValueError(f'{folder} already has a CA (ca.key or secure.json): choose an '
                         'empty folder')
    hosts = parse_hosts(','.join(hosts) if not isinstance(hosts, str) else hosts)
    if not 1 <= int(server_port) <= 65535:
        raise ValueError(f'server port = {server_port!r} must be in 1..65535')
    if int(days) < 1:
        raise ValueError(f'days = {days!r} must be at least 1')
    folder.mkdir(parents=True, exist_ok=True)
    make_ca(folder, days=days)
    os.chmod(folder / 'ca.key', 0o600)
    for host in hosts:
        make_host_certificate(folder, folder / host, host, days=days)
    config = {'hosts': hosts, 'server_host': hosts[0], 'server_address': str(server_address),
              'server_port': int(server_port)}
    (folder / 'secure.json').write_text(json.dumps(config, indent=1) + '\n')
    for host in hosts:
        write_profiles(folder, host)
    return config


def load_secure_dir(folder):
    """Return ``secure.json`` of ``folder`` as a dict (a clear ValueError if it is not one)."""
    path = Path(folder) / 'secure.json'
    try:
        config = json.loads(path.read_text())
        hosts, port = list(config['hosts']), int(config['server_port'])
        config['server_host'], config['server_address'] = (str(config['server_host']),
                                                           str(config['server_address']))
    except FileNotFoundError:
        raise ValueError(f'{folder} is not a secure folder (no secure.json): make one with '
                         'vt-dynamics secure init') from None
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f'{path} is not a valid secure.json: {exc}') from None
    config['hosts'], config['server_port'] = hosts, port
    return config


def write_profiles(folder, host):
    """
    (Re)write the profiles of ``host`` with the absolute paths its files have now.

    Returns ``{'client': path}`` plus ``'server'`` on the server's host. Fast DDS reads the
    PEM paths as given (relative ones from the process's working folder), so they are made
    absolute where the folder is used, not where it was made.
    """
    config = load_secure_dir(folder)
    if host not in config['hosts']:
        raise ValueError(f'host {host!r} is not one of {", ".join(config["hosts"])} '
                         f'in {folder}')
    own = (Path(folder) / host).resolve()
    files = TlsFiles(str(own / 'key.pem'), str(own / 'cert.pem'), str(own / 'ca.crt'))
    for name in ('key.pem', 'cert.pem', 'ca.crt'):
        if not (own / name).is_file():
            raise ValueError(f'{own / name} is missing (copy the whole folder {host}/)')
    address, port = config['server_address'], config['server_port']
    paths = {'client': own / 'client.xml'}
    paths['client'].write_text(discovery_client_profile(files, address, port))
    if host == config['server_host']:
        paths['server'] = own / 'server.xml'
        paths['server'].write_text(discovery_server_profile(files, address, port))
    return paths


def _profile_env(env, path):
    env = dict(env)
    for name in CLEARED_VARIABLES:
        env.pop(name, None)
    # rmw_fastrtps rewrites the participant for LOCALHOST (adds shared-memory and UDP
    # transports: plain traffic) and OFF (no other participant); SUBNET leaves the profile's
    # TLS transport and discovery server as they are.
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'
    env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(path)
    return env


def secure_env(env, folder, host):
    """Return ``env`` for a process on ``host``: its TLS profile, a client of the server."""
    return _profile_env(env, write_profiles(folder, host)['client'])


def server_env(env, folder):
    """Return ``env`` for the discovery server on the server host of ``folder``."""
    config = load_secure_dir(folder)
    return _profile_env(env, write_profiles(folder, config['server_host'])['server'])


def run_discovery_server(stop, poll_s=0.2):
    """
    Run the discovery server participant until ``stop()`` is true (or Ctrl-C).

    The process must have been started with :func:`server_env` (the profile is read when
    rclpy creates the participant); this only keeps the participant alive.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    rclpy.init()
    node = rclpy.create_node('vt_discovery_server')
    try:
        while not stop():
            rclpy.spin_once(node, timeout_sec=poll_s)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
