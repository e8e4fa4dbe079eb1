"""
``vt-dynamics apply-advice``: set the monitor's advised primary damping on the running node.

The force monitor advises, per speed band, the primary damping ratio zeta_b that minimises the
rear-axle sigma_Q (``best_primary_damping_ratio`` in its axle statuses). This command waits for
that advice on the monitor's typed state topic (``~/state``), then
sets it on the dynamics node through the node's
``set_parameters`` service (``primary_damping_ratio`` is a dynamic parameter: the node rebuilds
its model without a jump in the forces). The monitor follows the node's model, so its
prediction switches at once and the measured RMS approaches the new prediction over the next
window.
"""

import math
import sys
import time

from vt_dynamics import contract
from vt_dynamics.analysis.measure import state_group, state_values
from vt_dynamics.cli.main import CliError

#: The axle whose sigma_Q the advice minimises (nodes/monitor_prediction.py: ADVISED_AXLE).
ADVISED_AXLE = 4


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
    parser.add_argument('--timeout', type=float, default=30.0, metavar='S',
                        help='longest wait for the advice and the node [s] (default 30)')
    parser.set_defaults(func=run_apply_advice)


def _advice(state):
    values = state_group(state, f'axle_{ADVISED_AXLE}')
    ratio = float(values.get('best_primary_damping_ratio', math.nan))
    speed_mps = float(values.get('speed_mps', math.nan))
    return (ratio, speed_mps) if math.isfinite(ratio) and ratio > 0.0 else None


def run_apply_advice(args):
    """Set the advised (or the given) primary damping ratio; returns the exit code."""
    import rclpy  # noqa: F401 - first: a missing ROS gives the one-line install hint
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from std_msgs.msg import Float64MultiArray

    from vt_dynamics.ros.background import InProcessNode
    from vt_dynamics.ros.launch_plan import normalise_namespace

    if not args.timeout > 0.0:
        raise CliError(f'--timeout must be > 0 s, got {args.timeout!r}')
    if args.ratio is not None and not (math.isfinite(args.ratio) and args.ratio > 0.0):
        raise CliError(f'--ratio must be a positive damping ratio, got {args.ratio!r}')
    namespace = normalise_namespace(args.namespace)
    target = contract.absolute(args.node, namespace)
    state_topic = contract.state_topic(args.monitor, namespace)
    state = {}

    def on_state(message):
        state.update(state_values(message))

    ros = InProcessNode(None, 'vt_dynamics_apply_advice', executor='multithreaded',
                        localhost=False)
    try:
        ros.node.create_subscription(Float64MultiArray, state_topic, on_state, 10)
        client = ros.node.create_client(SetParameters, f'{target}/set_parameters')
        deadline = time.monotonic() + args.timeout
        if args.ratio is None:
            if not ros.wait_until(lambda: _advice(state) is not None, timeout_s=args.timeout):
                raise CliError(f'no advice on {state_topic} within {args.timeout:g} s (is '
                               'the force monitor running, with a speed?)')
            ratio, speed_mps = _advice(state)
            source = f'advised by {args.monitor} at {speed_mps:.2f} m/s'
        else:
            ratio, source = args.ratio, 'given'
        if not client.wait_for_service(timeout_sec=max(deadline - time.monotonic(), 0.1)):
            raise CliError(f'no parameter service {target}/set_parameters (is the dynamics '
                           'node running?)')
        request = SetParameters.Request(parameters=[Parameter(
            name='primary_damping_ratio', value=ParameterValue(
                type=ParameterType.PARAMETER_DOUBLE, double_value=float(ratio)))])
        future = client.call_async(request)
        if not ros.wait_until(future.done, timeout_s=max(deadline - time.monotonic(), 1.0)):
            raise CliError(f'{target}/set_parameters did not answer')
        result = future.result().results[0]
        if not result.successful:
            raise CliError(f'{target} refused primary_damping_ratio = {ratio!r}: '
                           f'{result.reason}')
    finally:
        ros.close()
    print(f'apply-advice: primary_damping_ratio = {ratio:.4f} set on {target} ({source})',
          file=sys.stdout, flush=True)
    return 0
