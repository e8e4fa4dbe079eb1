"""
The ``view`` subcommand: the vehicle's topics live in the Foxglove app, without a ROS install.

Parsing and printing only: runs :class:`vt_dynamics.ros.foxglove_view.FoxgloveView` (the
``[viewer]`` extra) on ``$ROS_DOMAIN_ID`` until Ctrl-C or SIGTERM
(:func:`vt_dynamics.ros.foxglove_view.view_until_stopped`), then prints how many messages it
forwarded and lost per topic. Open ``ws://localhost:8765`` in the Foxglove app and import
``config/foxglove_layout.json``.
"""

from vt_dynamics import contract
from vt_dynamics.cli.main import CliError

DEFAULT_HOST = '127.0.0.1'
DEFAULT_PORT = 8765
#: Longest wait for samples per loop [s]; bounds the reaction to a stop signal.
PUMP_PERIOD_S = 0.05


def register(subparsers):
    """Add the ``view`` subcommand."""
    parser = subparsers.add_parser(
        'view', help='forward the live topics to the Foxglove app (WebSocket, [viewer] extra)',
        description='Forward the force, RMS, spectrum and diagnostics topics of one vehicle '
                    'to a Foxglove WebSocket server (ros2msg schemas, CDR) until Ctrl-C.')
    add_view_arguments(parser)
    parser.add_argument('--tls-cert', metavar='CERT.pem', default=None,
                        help='serve wss:// (TLS) with this PEM certificate (chain); needs '
                             '--tls-key')
    parser.add_argument('--tls-key', metavar='KEY.pem', default=None,
                        help='the PEM private key of --tls-cert')
    parser.add_argument('--namespace', default='/',
                        help='namespace of the vehicle (default /; e.g. /train_1)')
    parser.set_defaults(func=run_view)


def add_view_arguments(parser):
    """Add ``--host`` and ``--port`` (shared with ``demo --view``)."""
    parser.add_argument('--host', default=DEFAULT_HOST,
                        help=f'address the server listens on (default {DEFAULT_HOST}; '
                             '0.0.0.0 for other machines)')
    parser.add_argument('--port', type=int, default=DEFAULT_PORT,
                        help=f'WebSocket port (default {DEFAULT_PORT}; 0: any free port)')


def read_tls(cert_path, key_path):
    """Return ``(certificate, key)`` PEM bytes of --tls-cert / --tls-key, or None for neither."""
    if cert_path is None and key_path is None:
        return None
    if cert_path is None or key_path is None:
        raise CliError('--tls-cert and --tls-key go together (a certificate and its key)')
    pems = []
    for option, path in (('--tls-cert', cert_path), ('--tls-key', key_path)):
        try:
            with open(path, 'rb') as handle:
                pems.append(handle.read())
        except OSError as exc:
            raise CliError(f'{option} {path!r}: {exc.strerror}') from None
        if b'-----BEGIN' not in pems[-1]:
            raise CliError(f'{option} {path!r} is not a PEM file')
    return tuple(pems)


def start_view(host, port, namespace='/', domain_id=None, tls=None):
    """Start a Foxglove view (:func:`vt_dynamics.ros.foxglove_view.start_view`); returns it."""
    import rclpy  # noqa: F401 - first: a missing ROS is named before a missing foxglove
    from vt_dynamics.ros.foxglove_view import start_view as start
    return start(host, port, namespace, domain_id, tls)


def run_view(args):
    """Forward until Ctrl-C / SIGTERM; returns 0."""
    from vt_dynamics.ros.foxglove_view import view_until_stopped
    view = start_view(args.host, args.port, args.namespace,
                      tls=read_tls(args.tls_cert, args.tls_key))
    try:
        print(f'{contract.READY_LOG}Foxglove WebSocket server at {view.url}: open it in the '
              f'Foxglove app ({len(view.topics)} channels, namespace {args.namespace})',
              flush=True)
    except BaseException:
        view.close()
        raise
    view_until_stopped(view, PUMP_PERIOD_S)
    print(view.summary_line(), flush=True)
    return 0
