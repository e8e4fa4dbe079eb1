"""
``vt-dynamics apply-advice``: set the monitor's advised primary damping on the running node.

The force monitor advises, per speed band, the primary damping ratio zeta_b that minimises the
rear-axle sigma_Q (``best_primary_damping_ratio`` in its axle statuses). This command waits for
that advice on the monitor's typed state topic (``~/state``), then
sets it on the dynamics node through the node's
``set_parameters`` service (``primary_damping_ratio`` is a dynamic parameter: the node rebuilds
its model without a jump in the forces). The monitor follows the node's model, so its
prediction switches at once and the measured RMS approaches the new prediction over the next
window. Parsing, checks and printing only: the runtime is
:func:`vt_dynamics.ros.damping_advice.apply_advice`.
"""

import math
import sys

from vt_dynamics import contract
from vt_dynamics.cli.main import CliError


def register(subparsers):
    """Add the ``apply-advice`` subcommand."""
    parser = subparsers.add_parser(
        'apply-advice', help="set the monitor's advised primary damping on the running node",
        description="Wait for the force monitor's best_primary_damping_ratio on its state "
                    f'topic ({contract.STATE_TOPIC}) and set it as primary_damping_ratio on the '
                    'dynamics node (its set_parameters service).')
    parser.add_argument('--namespace', default='/', help="the vehicle's namespace (default /)")
    parser.add_argument('--node', default='dynamics_node', help='dynamics node name')
    parser.add_argument('--monitor', default='force_monitor', help='force monitor name')
    parser.add_argument('--ratio', type=float, default=None, metavar='ZETA_B',
                        help='set this primary damping ratio instead of the advice')
    parser.add_argument('--key-file', default=None, metavar='PATH',
                        help='sign the change with this secret, for a node started with '
                             "parameter_changes = 'advisor' and the same advisor_key_file "
                             '(sent to its signed_set_parameters service)')
    parser.add_argument('--timeout', type=float, default=30.0, metavar='S',
                        help='longest wait for the advice and the node [s] (default 30)')
    parser.set_defaults(func=run_apply_advice)


def _read_key(key_file):
    """Return the secret of ``--key-file`` (None without one); an unfit file is a CliError."""
    from vt_dynamics.nodes.parameter_guard import read_key
    if key_file is None:
        return None
    try:
        return read_key(key_file)
    except ValueError as exc:
        raise CliError(str(exc).replace('advisor_key_file', '--key-file')) from None


def run_apply_advice(args):
    """Set the advised (or the given) primary damping ratio; returns the exit code."""
    import rclpy  # noqa: F401 - first: a missing ROS gives the one-line install hint
    from vt_dynamics.nodes.parameter_guard import set_parameters_request
    from vt_dynamics.ros.damping_advice import AdviceError, AdviceRequest, apply_advice
    if not args.timeout > 0.0:
        raise CliError(f'--timeout must be > 0 s, got {args.timeout!r}')
    if args.ratio is not None and not (math.isfinite(args.ratio) and args.ratio > 0.0):
        raise CliError(f'--ratio must be a positive damping ratio, got {args.ratio!r}')
    key = _read_key(args.key_file)  # an unusable key file fails before any wait
    try:
        result = apply_advice(
            AdviceRequest(args.namespace, args.node, args.monitor, args.ratio, args.timeout,
                          signed=args.key_file is not None),
            lambda target, ratio: set_parameters_request(
                target, {'primary_damping_ratio': ratio}, key))
    except AdviceError as exc:
        raise CliError(str(exc)) from None
    print(f'apply-advice: primary_damping_ratio = {result.ratio:.4f} set on {result.target} '
          f'({result.source})', file=sys.stdout, flush=True)
    return 0
