"""
Who may change a running node's parameters: anyone on the domain, nobody, or the advisor only.

Without DDS Security (the Fast DDS of the ros-jazzy wheels has none) every participant on the
ROS domain can call a node's ``set_parameters`` service. The read-only option
``parameter_changes`` chosen at start-up narrows that:

- ``'any'`` (default): every dynamic parameter can be set through the parameter services;
- ``'locked'``: every change on the running node is refused, with the reason, whoever asks
  (``set_parameters``, ``set_parameters_atomically``, and the node's own code alike);
- ``'advisor'``: the parameter services refuse as with ``'locked'``; a change is accepted only
  on ``~/signed_set_parameters`` (type ``rcl_interfaces/srv/SetParameters``) when it carries a
  fresh HMAC-SHA256 made with the secret of ``advisor_key_file``, which ``vt-dynamics
  apply-advice --key-file`` signs with. The traffic is not encrypted: a participant can read a
  signed change, but cannot forge one for another value, nor replay it (the nonce is the
  signer's wall clock in ns; it must be newer than the last one accepted and within
  ``NONCE_WINDOW_S`` of the node's clock).

See ``doc/security.md`` for what a participant on the same domain can and cannot do.
"""

import hashlib
import hmac
import time

from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue, SetParametersResult
from rcl_interfaces.srv import SetParameters

from vt_dynamics.contract import NANOSECONDS_PER_SECOND
from vt_dynamics.nodes.options import Option

#: The modes of ``parameter_changes``.
MODES = ('any', 'locked', 'advisor')
#: Names of the two extra parameters of a signed request.
NONCE, SIGNATURE = 'advice_nonce', 'advice_signature'
#: A signed request older or newer than this against the node's wall clock is refused [s].
NONCE_WINDOW_S = 60.0
#: Shortest accepted secret [bytes].
MIN_KEY_BYTES = 16

#: The guard's options (declared by every node that takes a guard).
GUARD_OPTIONS = {
    'parameter_changes': Option(
        'any', "who may change dynamic parameters on the running node: 'any' (any "
        "participant on the domain), 'locked' (nobody: every change refused with the "
        "reason) or 'advisor' (only changes signed with advisor_key_file, as "
        'vt-dynamics apply-advice --key-file sends them)'),
    'advisor_key_file': Option(
        '', "file holding the shared secret of parameter_changes = 'advisor' (at least "
        f'{MIN_KEY_BYTES} bytes; keep it readable by its owner only)'),
}


def read_key(path):
    """Return the secret of a key file (surrounding whitespace stripped); ValueError if unfit."""
    if not path:
        raise ValueError("parameter_changes = 'advisor' needs advisor_key_file (the shared "
                         'secret of vt-dynamics apply-advice --key-file)')
    try:
        with open(path, 'rb') as handle:
            key = handle.read().strip()
    except OSError as exc:
        raise ValueError(f'advisor_key_file {path!r}: {exc.strerror}') from None
    if len(key) < MIN_KEY_BYTES:
        raise ValueError(f'advisor_key_file {path!r} holds {len(key)} bytes, fewer than '
                         f'{MIN_KEY_BYTES}')
    return key


def _value_text(value):
    # repr keeps every bit of a float and tells 1 from 1.0 from '1'.
    return f'{type(value).__name__}:{value!r}'


def signed_text(node_name, nonce, changes):
    """
    Return the bytes a signature covers: the node, the nonce and every change.

    Parameters
    ----------
    node_name : str
        Fully qualified name of the node (``/ns/dynamics_node``).
    nonce : int
        The signer's wall clock [ns].
    changes : dict
        ``{parameter name: value}``.

    """
    lines = [node_name, str(int(nonce))] + [
        f'{name}={_value_text(changes[name])}' for name in sorted(changes)]
    return '\n'.join(lines).encode('utf-8')


def sign(key, node_name, nonce, changes):
    """Return the hex HMAC-SHA256 of :func:`signed_text` under ``key``."""
    return hmac.new(key, signed_text(node_name, nonce, changes), hashlib.sha256).hexdigest()


def set_parameters_request(node_name, changes, key=None):
    """
    Return the ``SetParameters`` request of ``changes`` for a node, signed if ``key`` is given.

    ``changes`` is ``{parameter name: float}``; ``node_name`` the node's fully qualified name
    (the signature covers it); signed, the request carries :data:`NONCE` (the wall clock now
    [ns]) and :data:`SIGNATURE`, for the node's ``~/signed_set_parameters`` service.
    """
    parameters = [Parameter(name=name, value=ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE, double_value=float(value)))
        for name, value in changes.items()]
    if key is None:
        return SetParameters.Request(parameters=parameters)
    nonce = time.time_ns()
    signature = sign(key, node_name, nonce, {name: float(value)
                                             for name, value in changes.items()})
    parameters += [
        Parameter(name=NONCE, value=ParameterValue(
            type=ParameterType.PARAMETER_INTEGER, integer_value=nonce)),
        Parameter(name=SIGNATURE, value=ParameterValue(
            type=ParameterType.PARAMETER_STRING, string_value=signature))]
    return SetParameters.Request(parameters=parameters)


class ParameterGuard:
    """
    Refuse parameter changes according to ``parameter_changes``; serve signed changes.

    Install it after every parameter of the node has been declared (rclpy runs the set
    callbacks for declarations too) and after the node's own set callback: rclpy calls the
    newest callback first, so a refused change never reaches the model.

    Parameters
    ----------
    node : rclpy.node.Node
        A node on which :data:`GUARD_OPTIONS` were declared.

    Raises
    ------
    ValueError
        An unknown mode, or an unusable key file in ``'advisor'`` mode.

    """

    def __init__(self, node):
        self.node = node
        self.mode = node.get_parameter('parameter_changes').value
        if self.mode not in MODES:
            raise ValueError(f'parameter_changes = {self.mode!r} must be one of '
                             + ', '.join(repr(mode) for mode in MODES))
        self.refused = 0
        self._authorised = False
        self._last_nonce = 0
        self._key = None
        if self.mode == 'advisor':
            self._key = read_key(node.get_parameter('advisor_key_file').value)
            node.create_service(SetParameters, '~/signed_set_parameters', self._on_signed)
        if self.mode != 'any':
            node.add_on_set_parameters_callback(self._check)

    @property
    def node_name(self):
        """Fully qualified name of the guarded node."""
        return self.node.get_fully_qualified_name()

    def _check(self, parameters):
        if self._authorised:
            return SetParametersResult(successful=True)
        self.refused += 1
        names = ', '.join(parameter.name for parameter in parameters)
        how = ('changes are accepted only when signed with advisor_key_file '
               '(vt-dynamics apply-advice --key-file) on ~/signed_set_parameters'
               if self.mode == 'advisor' else 'no parameter can change on the running node')
        return SetParametersResult(successful=False, reason=(
            f"{names}: refused, parameter_changes = '{self.mode}' (set at start-up): {how}"))

    def _verify(self, nonce, signature, changes):
        """Return None for a valid signed request, else the reason it is refused."""
        if not isinstance(nonce, int) or not isinstance(signature, str):
            return f'a signed request needs {NONCE} (integer) and {SIGNATURE} (string)'
        if abs(nonce - time.time_ns()) > NONCE_WINDOW_S * NANOSECONDS_PER_SECOND:
            return (f"{NONCE} is more than {NONCE_WINDOW_S:g} s away from this node's clock "
                    '(a stale or replayed request, or unsynchronised clocks)')
        if nonce <= self._last_nonce:
            return f'{NONCE} is not newer than the last accepted one (a replayed request)'
        expected = sign(self._key, self.node_name, nonce, changes)
        if not hmac.compare_digest(expected, signature):
            return 'the signature does not match advisor_key_file (wrong key or altered request)'
        return None

    def _on_signed(self, request, response):
        from rclpy.parameter import Parameter
        parameters = [Parameter.from_parameter_msg(message) for message in request.parameters]
        extra = {p.name: p.value for p in parameters if p.name in (NONCE, SIGNATURE)}
        changes = [p for p in parameters if p.name not in (NONCE, SIGNATURE)]
        reason = self._verify(extra.get(NONCE), extra.get(SIGNATURE),
                              {p.name: p.value for p in changes})
        if reason is not None:
            self.refused += 1
            self.node.get_logger().warning(f'signed parameter change refused: {reason}')
            response.results = [SetParametersResult(successful=False, reason=reason)
                                for _ in changes]
            return response
        self._last_nonce = extra[NONCE]
        self._authorised = True
        try:
            response.results = self.node.set_parameters(changes)
        finally:
            self._authorised = False
        self.node.get_logger().info('signed parameter change: ' + ', '.join(
            f'{p.name} = {p.value!r}' for p in changes))
        return response


__all__ = ['GUARD_OPTIONS', 'MODES', 'NONCE', 'ParameterGuard', 'read_key',
           'set_parameters_request', 'sign', 'SIGNATURE', 'signed_text']
