"""
The ``secure`` subcommands: TLS between hosts for the chain (Fast DDS TCPv4 + TLS).

``secure init DIR --hosts a,b --server-address ADDR`` makes a CA, each host's certificate and
its Fast DDS profiles (the first host runs the discovery server); ``secure server DIR`` runs
that server on the first host; ``secure env DIR --host B`` prints the ``export`` lines that
give a shell's nodes the host's TLS profile (``eval "$(vt-dynamics secure env DIR --host b)"``).
Parsing and printing only: the work is in :mod:`vt_dynamics.ros.secure_setup`. See
``doc/secure_links.md``.
"""

import shlex
import signal
import time

from vt_dynamics.checks import parse_positive


def register(subparsers):
    """Add ``secure init``, ``secure server`` and ``secure env``."""
    secure = subparsers.add_parser(
        'secure', help='TLS between hosts: CA, certificates, Fast DDS profiles, discovery '
                       'server',
        description='Encrypted, mutually authenticated DDS between hosts: Fast DDS TCPv4 with '
                    'TLS and a discovery server (doc/secure_links.md).')
    commands = secure.add_subparsers(dest='secure_command', metavar='SECURE_COMMAND')
    commands.required = True
    init = commands.add_parser(
        'init', help='make a CA, host certificates and profiles in DIR',
        description='Make a CA (DIR/ca.key: keep it off the hosts), a key and certificate '
                    'per host (copy DIR/HOST/ and DIR/secure.json to that host) and the '
                    'Fast DDS profiles.')
    init.add_argument('dir', metavar='DIR', help='an empty or new folder')
    init.add_argument('--hosts', required=True, metavar='A,B',
                      help='host names; the first runs the discovery server')
    init.add_argument('--server-address', required=True, metavar='ADDR',
                      help="the first host's address on the link the others reach it at")
    init.add_argument('--server-port', type=int, default=5100, metavar='PORT',
                      help='TCP port of the discovery server (default 5100)')
    init.add_argument('--days', default='365', metavar='N',
                      help='validity of the certificates [days] (default 365)')
    init.set_defaults(func=run_init)
    server = commands.add_parser(
        'server', help="run the discovery server (on DIR's first host) until Ctrl-C",
        description='Run the TLS discovery server participant until Ctrl-C or SIGTERM.')
    server.add_argument('dir', metavar='DIR')
    server.add_argument('--duration', default=None, metavar='S',
                        help='stop after S seconds of wall time (default: run until stopped)')
    server.set_defaults(func=run_server)
    env = commands.add_parser(
        'env', help="print export lines with the host's TLS profile for a shell",
        description='Print the environment (export lines) that makes every ROS process '
                    "started from the shell a TLS client of DIR's discovery server.")
    env.add_argument('dir', metavar='DIR')
    env.add_argument('--host', required=True, help="this host's name in DIR")
    env.set_defaults(func=run_env)


def run_init(args):
    """Make the folder and print what is where."""
    from vt_dynamics.ros.secure_setup import init_secure_dir, parse_hosts
    days = parse_positive('--days', args.days)
    hosts = parse_hosts(args.hosts)
    config = init_secure_dir(args.dir, hosts, args.server_address, args.server_port,
                             days=int(days))
    print(f'CA: {args.dir}/ca.crt (its key {args.dir}/ca.key: keep it off the hosts)')
    for host in config['hosts']:
        extra = ', server.xml (the discovery server)' if host == config['server_host'] else ''
        print(f'host {host}: {args.dir}/{host}/ (key.pem, cert.pem, ca.crt, client.xml'
              f'{extra}): copy it and {args.dir}/secure.json to {host}')
    print(f"discovery server: host {config['server_host']} at "
          f"{config['server_address']}:{config['server_port']} "
          f'(vt-dynamics secure server {args.dir})')
    return 0


def run_server(args):
    """Run the discovery server: this process is the server participant."""
    import os
    from vt_dynamics.ros.secure_setup import run_discovery_server, server_env
    duration = None if args.duration is None else parse_positive('--duration', args.duration)
    env = server_env(os.environ, args.dir)
    os.environ.clear()
    os.environ.update(env)
    stopped = []
    signal.signal(signal.SIGTERM, lambda signum, frame: stopped.append(signum))
    end = None if duration is None else time.monotonic() + duration
    print(f"discovery server running with {env['FASTRTPS_DEFAULT_PROFILES_FILE']}", flush=True)
    run_discovery_server(lambda: bool(stopped) or (end is not None and time.monotonic() > end))
    print('discovery server stopped', flush=True)
    return 0


def run_env(args):
    """Print ``export`` / ``unset`` lines of the host's environment."""
    import os
    from vt_dynamics.ros.secure_setup import CLEARED_VARIABLES, secure_env
    env = secure_env(os.environ, args.dir, args.host)
    for name in CLEARED_VARIABLES:
        print(f'unset {name}')
    for name in ('FASTRTPS_DEFAULT_PROFILES_FILE', 'ROS_AUTOMATIC_DISCOVERY_RANGE'):
        print(f'export {name}={shlex.quote(env[name])}')
    return 0
