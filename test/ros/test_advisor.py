"""
The best-damping advisor loop, closed, over DDS.

advice -> ``vt-dynamics apply-advice`` -> the dynamics node's ``primary_damping_ratio`` -> the
monitor follows -> the measured RMS approaches the new prediction.
"""

import math
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
import numpy as np
import pytest
from rcl_interfaces.msg import ParameterEvent

from vt_dynamics import contract
from vt_dynamics.model.frequency import sigma_q
from vt_dynamics.model.parameters import VehicleTrackParameters

NS = contract.NANOSECONDS_PER_SECOND
SPEED_MPS = 250.0 / 3.6
WINDOW_S = 120.0
PERIOD_S = 0.5
#: After the switch the forces settle (the damped bogie modes, about 1 s) before the window
#: that is compared starts.
SETTLE_S = 2.0


def _axle4(diagnostics):
    found = []
    for array in diagnostics.samples():
        for status in array.message.status:
            if status.name == f'force_monitor: axle {contract.AXLES[-1]}':
                found.append((contract.stamp_to_ns(array.message.header.stamp),
                              {pair.key: pair.value for pair in status.values}))
    return found


def test_apply_advice_closes_the_loop(start_node, ros_probe):
    diagnostics = ros_probe.collect(contract.DIAGNOSTICS_TOPIC, DiagnosticArray, 500)
    events = ros_probe.collect(contract.PARAMETER_EVENTS_TOPIC, ParameterEvent, 100)
    rms = ros_probe.collect(contract.absolute(contract.RMS_TOPICS[-1]), WrenchStamped, 500)
    start_node('force_monitor', params={'window_s': WINDOW_S, 'diagnostics_period_s': PERIOD_S,
                                        'publish_hz': 4.0}).wait_for_log('ready', 20)
    # Lossless (keep_all: the source is held back rather than the node dropping input), as
    # fast as the machine allows up to 10x real time: only the stamps matter here. 24 km
    # (345 s): the apply-advice process may take seconds (tens of simulated seconds) to start
    # on a loaded machine, and the 122 s after its change must still be on the profile.
    start_node('dynamics_node', params={'input_history': 'keep_all'}).wait_for_log(
        'ready', timeout_s=20)
    start_node('irregularity_source', params={
        'length_m': 24000.0, 'speed_mps': SPEED_MPS, 'time_scale': 10.0,
        'wait_for_subscribers': 1, 'output_history': 'keep_all'})

    def advised():
        latest = _axle4(diagnostics)
        return latest and math.isfinite(float(latest[-1][1]['best_primary_damping_ratio']))
    assert ros_probe.wait_until(advised, timeout_s=60), _axle4(diagnostics)[-1:]
    before = _axle4(diagnostics)[-1][1]
    advice = float(before['best_primary_damping_ratio'])
    params = VehicleTrackParameters()
    assert float(before['predicted_sigma_n']) == pytest.approx(
        sigma_q(params, SPEED_MPS)[3], rel=1e-9)
    assert 0.03 < advice < 0.22

    applied = start_node('vt-dynamics', ['apply-advice', '--timeout', '30'])
    assert applied.wait(timeout_s=60) == 0, applied.log_text()
    assert f'primary_damping_ratio = {advice:.4f} set on /dynamics_node' in applied.log_text()

    def changes():
        return [event for event in events.messages() if event.node == '/dynamics_node' and any(
            p.name == 'primary_damping_ratio' for p in event.changed_parameters)]
    assert ros_probe.wait_until(changes, timeout_s=10)
    change = changes()[0]
    change_ns = contract.stamp_to_ns(change.stamp)
    expected = sigma_q(params.with_damping_ratios(primary=advice), SPEED_MPS)[3]

    # The prediction switches within one diagnostics period of the change.
    def switched():
        return [(stamp, values) for stamp, values in _axle4(diagnostics) if stamp >= change_ns
                and float(values['predicted_sigma_n']) == pytest.approx(expected, rel=1e-9)]
    assert ros_probe.wait_until(switched, timeout_s=10), _axle4(diagnostics)[-3:]
    assert (switched()[0][0] - change_ns) / NS <= PERIOD_S, (switched()[0][0] - change_ns)
    assert float(switched()[0][1]['best_primary_damping_ratio']) == pytest.approx(advice)

    # The measured window RMS of axle 4 over the next window approaches the new prediction.
    # The last RMS received before the change carries the node's output stamp then.
    change_monotonic_ns = change_ns - (time.time_ns() - time.monotonic_ns())
    received_at_change = [m for m in rms.samples() if m.receive_ns <= change_monotonic_ns]
    switch_stamp_ns = contract.stamp_to_ns(received_at_change[-1].message.header.stamp)
    target_ns = switch_stamp_ns + int((SETTLE_S + WINDOW_S) * NS)
    assert ros_probe.wait_until(lambda: rms.stamps_ns().size and rms.stamps_ns()[-1]
                                >= target_ns, timeout_s=60), (rms.stamps_ns()[-1:], target_ns)
    after = next(m for m in rms.messages() if contract.stamp_to_ns(m.header.stamp) >= target_ns)
    ratio = after.wrench.force.z / expected
    print(f'zeta_b 0.22 -> {advice:.4f}: sigma_Q4 predicted '
          f'{float(before["predicted_sigma_n"]):.1f} -> {expected:.1f} N, measured over the '
          f'next {WINDOW_S:g} s window '
          f'{after.wrench.force.z:.1f} N ({100 * (ratio - 1):+.2f} %)')
    assert abs(ratio - 1.0) < 0.03
    assert np.isfinite(ratio)
