"""
The runtime of ``vt-dynamics apply-advice``: the monitor's advised damping set on the node.

The force monitor advises, per speed band, the primary damping ratio zeta_b that minimises the
rear-axle sigma_Q (``best_primary_damping_ratio`` of its axle state). :func:`apply_advice`
waits for that advice on the monitor's typed state topic (``~/state``), then sets it on the
dynamics node through the node's ``set_parameters`` service (``primary_damping_ratio`` is a
dynamic parameter: the node rebuilds its model without a jump in the forces).
"""

from dataclasses import dataclass
import math
import time

from vt_dynamics import contract
from vt_dynamics.analysis.measure import state_group, state_values
from vt_dynamics.ros.background import InProcessNode
from vt_dynamics.ros.launch_plan import normalise_namespace

#: The axle whose sigma_Q the advice minimises (nodes/monitor_prediction.py: ADVISED_AXLE).
ADVISED_AXLE = 4


class AdviceError(RuntimeError):
    """No advice, no node, or the node refused the value (the message says which)."""


@dataclass(frozen=True)
class AdviceRequest:
    """
    Where to take the advice from and where to set it.

    The monitor ``monitor`` and the dynamics node ``node`` of the vehicle in ``namespace``;
    ``ratio`` set instead of the advice when given; ``timeout_s`` the longest wait for the
    advice and the node [s]; ``signed``: through the node's ``signed_set_parameters`` service
    (a node started with ``parameter_changes = 'advisor'``).
    """

    namespace: str = '/'
    node: str = contract.DYNAMICS_NODE_NAME
    monitor: str = contract.MONITOR_NODE_NAME
    ratio: float = None
    timeout_s: float = 30.0
    signed: bool = False

    @property
    def service(self):
        """Return the name of the node's service the change goes to."""
        return 'signed_set_parameters' if self.signed else 'set_parameters'


@dataclass(frozen=True)
class AdviceResult:
    """What was set, on which node, from where."""

    ratio: float
    target: str
    source: str


def advice_of(state):
    """Return (ratio, speed [m/s]) of the monitor's advice in its state, or None before one."""
    values = state_group(state, f'axle_{ADVISED_AXLE}')
    ratio = float(values.get('best_primary_damping_ratio', math.nan))
    speed_mps = float(values.get('speed_mps', math.nan))
    return (ratio, speed_mps) if math.isfinite(ratio) and ratio > 0.0 else None


def plain_request(target, ratio):
    """Return the unsigned ``SetParameters`` request that sets ``primary_damping_ratio``."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    return SetParameters.Request(parameters=[Parameter(
        name='primary_damping_ratio', value=ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE, double_value=float(ratio)))])


def _set_ratio(ros, client, deadline, target, ratio, request, make_request):
    service = request.service
    if not client.wait_for_service(timeout_sec=max(deadline - time.monotonic(), 0.1)):
        raise AdviceError(f'no parameter service {target}/{service} (is the dynamics node '
                          'running' + (" with parameter_changes = 'advisor'?)"
                                       if request.signed else '?)'))
    # Made last: a signed request's nonce is the wall clock, checked against the node's.
    future = client.call_async(make_request(target, ratio))
    if not ros.wait_until(future.done, timeout_s=max(deadline - time.monotonic(), 1.0)):
        raise AdviceError(f'{target}/{service} did not answer')
    result = future.result().results[0]
    if not result.successful:
        raise AdviceError(f'{target} refused primary_damping_ratio = {ratio!r}: '
                          f'{result.reason}')


def apply_advice(request, make_request=plain_request):
    """
    Set the advised (or the given) primary damping ratio on the dynamics node.

    ``make_request(target, ratio)`` builds the ``SetParameters`` request (the CLI signs it
    for a ``signed`` request).

    Returns
    -------
    AdviceResult

    Raises
    ------
    AdviceError
        No advice within the timeout, no parameter service, or the node refused the value.

    """
    from rcl_interfaces.srv import SetParameters
    from std_msgs.msg import Float64MultiArray
    namespace = normalise_namespace(request.namespace)
    target = contract.absolute(request.node, namespace)
    state_topic = contract.state_topic(request.monitor, namespace)
    state = {}

    def on_state(message):
        state.update(state_values(message))

    ros = InProcessNode(None, 'vt_dynamics_apply_advice', executor='multithreaded',
                        localhost=False)
    try:
        ros.node.create_subscription(Float64MultiArray, state_topic, on_state, 10)
        client = ros.node.create_client(SetParameters, f'{target}/{request.service}')
        deadline = time.monotonic() + request.timeout_s
        if request.ratio is None:
            if not ros.wait_until(lambda: advice_of(state) is not None,
                                  timeout_s=request.timeout_s):
                raise AdviceError(f'no advice on {state_topic} within {request.timeout_s:g} s '
                                  '(is the force monitor running, with a speed?)')
            ratio, speed_mps = advice_of(state)
            source = f'advised by {request.monitor} at {speed_mps:.2f} m/s'
        else:
            ratio, source = request.ratio, 'given'
        _set_ratio(ros, client, deadline, target, ratio, request, make_request)
    finally:
        ros.close()
    return AdviceResult(ratio, target, source)
