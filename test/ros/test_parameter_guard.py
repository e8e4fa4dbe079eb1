"""
Who may change what: ``parameter_changes`` 'locked' and 'advisor' on live nodes, over DDS.

Another participant on the domain (the probe) calls the node's parameter services the way any
ROS tool does; ``vt-dynamics apply-advice`` sets the damping with and without the key.
"""

import time

from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically

from vt_dynamics.nodes.parameter_guard import NONCE, sign, SIGNATURE
from vt_dynamics.nodes.ros_parameters import DEFAULT_DAMPING_RATIOS

NODE = '/dynamics_node'
DEFAULT_RATIO = DEFAULT_DAMPING_RATIOS['primary_damping_ratio']


def _double(name, value):
    return Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                     double_value=value))


def _ratio(probe, node=NODE):
    response = probe.call_service(f'{node}/get_parameters', GetParameters,
                                  GetParameters.Request(names=['primary_damping_ratio']))
    return response.values[0].double_value


def _set(probe, parameters, service='set_parameters', node=NODE):
    response = probe.call_service(f'{node}/{service}', SetParameters,
                                  SetParameters.Request(parameters=parameters))
    return response.results


def _signed(key, ratio, nonce):
    return [_double('primary_damping_ratio', ratio),
            Parameter(name=NONCE, value=ParameterValue(
                type=ParameterType.PARAMETER_INTEGER, integer_value=nonce)),
            Parameter(name=SIGNATURE, value=ParameterValue(
                type=ParameterType.PARAMETER_STRING,
                string_value=sign(key, NODE, nonce, {'primary_damping_ratio': ratio})))]


def test_locked_node_refuses_every_change_with_the_reason(start_node, ros_probe):
    start_node('dynamics_node', params={'parameter_changes': 'locked'}).wait_for_log('ready', 20)
    monitor = start_node('force_monitor', params={'parameter_changes': 'locked'})
    monitor.wait_for_log('ready', 20)
    assert _ratio(ros_probe) == DEFAULT_RATIO
    for name, value in (('primary_damping_ratio', 0.1), ('secondary_damping_ratio', 0.2)):
        result = _set(ros_probe, [_double(name, value)])[0]
        assert not result.successful
        assert f"{name}: refused, parameter_changes = 'locked'" in result.reason, result.reason
    atomic = ros_probe.call_service(
        f'{NODE}/set_parameters_atomically', SetParametersAtomically,
        SetParametersAtomically.Request(parameters=[_double('primary_damping_ratio', 0.1)]))
    assert not atomic.result.successful and 'locked' in atomic.result.reason
    # A dynamic option of the monitor, too.
    result = _set(ros_probe, [_double('rms_limit_n', 1000.0)], node='/force_monitor')[0]
    assert not result.successful and 'locked' in result.reason
    applied = start_node('vt-dynamics', ['apply-advice', '--ratio', '0.1', '--timeout', '20'])
    assert applied.wait(timeout_s=40) == 1
    assert 'refused primary_damping_ratio = 0.1: primary_damping_ratio: refused, ' \
        "parameter_changes = 'locked'" in applied.log_text(), applied.log_text()
    assert _ratio(ros_probe) == DEFAULT_RATIO


def test_advisor_mode_takes_only_signed_fresh_changes(start_node, ros_probe, tmp_path):
    key = b'0123456789abcdef0123456789abcdef'
    (tmp_path / 'advisor.key').write_bytes(key + b'\n')
    (tmp_path / 'other.key').write_bytes(b'fedcba9876543210fedcba9876543210')
    start_node('dynamics_node', params={
        'parameter_changes': 'advisor',
        'advisor_key_file': str(tmp_path / 'advisor.key')}).wait_for_log('ready', 20)
    # The parameter service refuses whoever calls it.
    result = _set(ros_probe, [_double('primary_damping_ratio', 0.1)])[0]
    assert not result.successful and "parameter_changes = 'advisor'" in result.reason
    unsigned = start_node('vt-dynamics', ['apply-advice', '--ratio', '0.1', '--timeout', '20'])
    assert unsigned.wait(timeout_s=40) == 1 and 'advisor' in unsigned.log_text()
    wrong = start_node('vt-dynamics', ['apply-advice', '--ratio', '0.1', '--timeout', '20',
                                       '--key-file', str(tmp_path / 'other.key')])
    assert wrong.wait(timeout_s=40) == 1
    assert 'the signature does not match' in wrong.log_text(), wrong.log_text()
    assert _ratio(ros_probe) == DEFAULT_RATIO

    signed = start_node('vt-dynamics', ['apply-advice', '--ratio', '0.1', '--timeout', '20',
                                        '--key-file', str(tmp_path / 'advisor.key')])
    assert signed.wait(timeout_s=40) == 0, signed.log_text()
    assert _ratio(ros_probe) == 0.1

    # A captured signed request sent again is refused; so is a forged value, and a stale nonce.
    nonce = time.time_ns()
    request = _signed(key, 0.15, nonce)
    assert _set(ros_probe, request, 'signed_set_parameters')[0].successful
    assert _ratio(ros_probe) == 0.15
    replayed = _set(ros_probe, request, 'signed_set_parameters')[0]
    assert not replayed.successful and 'replayed' in replayed.reason
    forged = _signed(key, 0.15, nonce + 1)
    forged[0] = _double('primary_damping_ratio', 0.05)
    result = _set(ros_probe, forged, 'signed_set_parameters')[0]
    assert not result.successful and 'signature does not match' in result.reason
    stale = _set(ros_probe, _signed(key, 0.12, nonce - 120 * 10**9),
                 'signed_set_parameters')[0]
    assert not stale.successful and 'away from this node' in stale.reason
    assert _ratio(ros_probe) == 0.15


def test_advisor_mode_without_a_usable_key_does_not_start(start_node, tmp_path):
    (tmp_path / 'short.key').write_bytes(b'short')
    for key_file, text in ((None, 'needs advisor_key_file'),
                           (str(tmp_path / 'short.key'), 'fewer than 16'),
                           (str(tmp_path / 'absent.key'), 'No such file')):
        params = {'parameter_changes': 'advisor'}
        if key_file is not None:
            params['advisor_key_file'] = key_file
        node = start_node('dynamics_node', params=params)
        assert node.wait(timeout_s=30) == 1
        assert text in node.log_text(), node.log_text()
        assert node.log_text().count('error: ') == 1, node.log_text()
