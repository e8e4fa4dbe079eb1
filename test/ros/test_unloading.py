"""
Wheel unloading and the limits of the linear model, live: an isolated dip unloads the wheels.

A 5 mm cosine dip over 1 m at 250 km/h gives dQ down to about -390 kN against Q0 = 58 kN: the
linear model then predicts a negative wheel load (lift-off), which it cannot represent. The
node and the monitor count those samples and warn; the counts equal an offline run of the
same engine over the same profile (the source's profile is ``build_profile``'s, exactly).
"""

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest

from vt_dynamics import contract
from vt_dynamics.io.processing import compute_forces, EngineSettings
from vt_dynamics.model.parameters import VehicleTrackParameters
from vt_dynamics.model.profile_source import build_profile, build_schedule, relative_stamps_ns

NS = contract.NANOSECONDS_PER_SECOND
PROFILE = {'track': 'low', 'spacing_m': 0.25, 'length_m': 150.0, 'defect_chainage_m': 60.0,
           'defect_length_m': 1.0, 'defect_depth_m': 0.005}
SPEED_MPS = 250.0 / 3.6


def _latest(diagnostics):
    latest = {}
    for array in diagnostics.messages():
        for status in array.status:
            latest[status.name] = (status.level[0], status.message,
                                   {pair.key: pair.value for pair in status.values})
    return latest


def test_wheel_unloading_counted_and_warned(start_node, ros_probe):
    chainage, z_up = build_profile(**PROFILE)
    stamps = NS + relative_stamps_ns(build_schedule(SPEED_MPS, None, float(chainage[0])),
                                     chainage)
    params = VehicleTrackParameters()
    q0 = params.static_wheel_load_n
    _, forces = compute_forces(stamps, chainage, z_up, params)[:2]
    expected = np.count_nonzero(forces < -q0, axis=0)
    assert np.all(expected > 0)

    diagnostics = ros_probe.collect(contract.DIAGNOSTICS_TOPIC, DiagnosticArray, 500)
    start_node('force_monitor', params={'window_s': 60.0, 'diagnostics_period_s': 0.5,
                                        'speed_mps': SPEED_MPS}).wait_for_log('ready', 20)
    # Lossless input (keep_all both ends): the counts are compared exactly, and a loaded
    # machine must not drop samples on the way.
    start_node('dynamics_node', params={'diagnostics_period_s': 0.5, 'input_history': 'keep_all'}
               ).wait_for_log('ready', 20)
    start_node('irregularity_source', params={
        **PROFILE, 'speed_mps': SPEED_MPS, 'stamp_origin_s': 1.0, 'wait_for_subscribers': 1,
        'output_history': 'keep_all'})

    def counted():
        latest = _latest(diagnostics)
        node = latest.get(f'dynamics_node{contract.NODE_STATUS_SUFFIX}', (0, '', {}))[2]
        axles = [latest.get(f'force_monitor: axle {axle}', (0, '', {}))[2].get(
            contract.CONTACT_LOSS_SAMPLES) for axle in contract.AXLES]
        return node.get(contract.CONTACT_LOSS_SAMPLES) == str(int(expected.sum())) \
            and axles == [str(count) for count in expected]
    assert ros_probe.wait_until(counted, timeout_s=30), _latest(diagnostics)
    latest = _latest(diagnostics)
    node = latest[f'dynamics_node{contract.NODE_STATUS_SUFFIX}']
    assert node[2][contract.CONTACT_LOSS_SAMPLES] == str(int(expected.sum()))
    # The node said so in the period that saw it.
    assert any('wheel unloaded' in status.message and status.level[0] == contract.WARN
               for array in diagnostics.messages() for status in array.status
               if status.name == f'dynamics_node{contract.NODE_STATUS_SUFFIX}')
    for axle in contract.AXLES:
        level, message, values = latest[f'force_monitor: axle {axle}']
        assert level >= contract.WARN and 'wheel unloaded' in message, message
        assert float(values['min_total_force_n']) == pytest.approx(
            q0 + forces[:, axle - 1].min(), rel=1e-9)
        assert float(values['window_unloading_ratio']) == pytest.approx(
            -forces[:, axle - 1].min() / q0, rel=1e-9)
        assert float(values['window_unloading_ratio']) > 1.0


def test_hertz_contact_lift_off_is_zero_force_counted_live_and_offline(start_node, ros_probe):
    """With ``contact: hertz`` the same dip lifts the wheels off: Q0 + dQ is exactly 0 there."""
    chainage, z_up = build_profile(**PROFILE)
    stamps = NS + relative_stamps_ns(build_schedule(SPEED_MPS, None, float(chainage[0])),
                                     chainage)
    params = VehicleTrackParameters()
    q0 = params.static_wheel_load_n
    _, forces = compute_forces(stamps, chainage, z_up, params,
                               EngineSettings(contact='hertz'))[:2]
    assert (q0 + forces).min() == 0.0  # no pull: the wheel leaves the rail
    expected = np.count_nonzero(q0 + forces <= 0.0, axis=0)
    assert np.all(expected > 0)

    diagnostics = ros_probe.collect(contract.DIAGNOSTICS_TOPIC, DiagnosticArray, 500)
    start_node('force_monitor', params={'window_s': 60.0, 'diagnostics_period_s': 0.5,
                                        'speed_mps': SPEED_MPS}).wait_for_log('ready', 20)
    start_node('dynamics_node', params={'diagnostics_period_s': 0.5, 'contact': 'hertz',
                                        'input_history': 'keep_all'}
               ).wait_for_log('hertz contact', 20)
    start_node('irregularity_source', params={
        **PROFILE, 'speed_mps': SPEED_MPS, 'stamp_origin_s': 1.0, 'wait_for_subscribers': 1,
        'output_history': 'keep_all'})

    def counted():
        latest = _latest(diagnostics)
        node = latest.get(f'dynamics_node{contract.NODE_STATUS_SUFFIX}', (0, '', {}))[2]
        axles = [latest.get(f'force_monitor: axle {axle}', (0, '', {}))[2].get(
            contract.CONTACT_LOSS_SAMPLES) for axle in contract.AXLES]
        return node.get(contract.CONTACT_LOSS_SAMPLES) == str(int(expected.sum())) \
            and axles == [str(count) for count in expected]
    assert ros_probe.wait_until(counted, timeout_s=60), _latest(diagnostics)
    assert any('wheel off the rail' in status.message and status.level[0] == contract.WARN
               for array in diagnostics.messages() for status in array.status
               if status.name == f'dynamics_node{contract.NODE_STATUS_SUFFIX}')
    latest = _latest(diagnostics)
    for axle in contract.AXLES:
        level, message, values = latest[f'force_monitor: axle {axle}']
        assert level >= contract.WARN and 'wheel off the rail' in message, message
        assert float(values['min_total_force_n']) == 0.0
        assert float(values['max_total_force_n']) == pytest.approx(
            q0 + forces[:, axle - 1].max(), rel=1e-9)
