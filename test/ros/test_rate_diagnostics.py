"""
The input rate and stamp delay statuses of the dynamics node and the monitor, live.

diagnostic_updater's FrequencyStatus / TimeStampStatus conventions (keys, levels, messages):
the semantics are unit-tested in test_rate_status.py; here the nodes report them over DDS.
"""

from diagnostic_msgs.msg import DiagnosticArray
import pytest

from vt_dynamics import contract

RATE = {'diagnostics_period_s': 0.5, 'input_rate_window': 4}
SPEED_MPS, SPACING_M = 250.0 / 3.6, 0.25


def _history(diagnostics, name):
    return [(status.level[0], status.message, {kv.key: kv.value for kv in status.values})
            for array in diagnostics.messages() for status in array.status
            if status.name == name]


@pytest.mark.timing  # measured rates and stamp delays
def test_rate_and_stamp_delay_statuses(start_node, ros_probe):
    diagnostics = ros_probe.collect(contract.DIAGNOSTICS_TOPIC, DiagnosticArray, 500)
    start_node('force_monitor', params=RATE).wait_for_log('ready', timeout_s=20)
    start_node('dynamics_node', params=RATE).wait_for_log('ready', timeout_s=20)
    node_rate = 'dynamics_node: input rate'
    assert ros_probe.wait_until(lambda: _history(diagnostics, node_rate), timeout_s=20)
    level, message, _ = _history(diagnostics, node_rate)[0]
    assert (level, message) == (contract.ERROR, 'No events recorded.')

    # Real time: 250 km/h over 0.25 m is 277.8 samples/s of stamp time.
    source = start_node('irregularity_source', params={
        'length_m': 400.0, 'spacing_m': SPACING_M, 'speed_mps': SPEED_MPS,
        'wait_for_subscribers': 1})
    source.wait_for_log('end of profile', timeout_s=30)

    def in_band(name):
        return [entry[2] for entry in _history(diagnostics, name) if entry[1] ==
                'Desired frequency met' and 'Target frequency (Hz)' in entry[2]]

    def met(name):
        return bool(in_band(name))
    assert ros_probe.wait_until(lambda: met(node_rate) and met('force_monitor: input rate'),
                                timeout_s=20), _history(diagnostics, node_rate)
    values = in_band(node_rate)[-1]
    assert float(values['Target frequency (Hz)']) == pytest.approx(SPEED_MPS / SPACING_M,
                                                                   rel=1e-3)
    assert {'Events in window', 'Events since startup', 'Duration of window (s)',
            'Actual frequency (Hz)'} <= set(values)
    monitor = in_band('force_monitor: input rate')[-1]
    # The monitor sees the node's 1 kHz output steps (per axle).
    assert float(monitor['Target frequency (Hz)']) == pytest.approx(1000.0, rel=1e-3)
    delays = [entry for entry in _history(diagnostics, 'dynamics_node: input stamp delay')
              if entry[1] == 'Timestamps are reasonable.']
    assert delays and -1.0 <= float(delays[-1][2]['Earliest timestamp delay:']) <= 5.0

    # Three times real time is not real time: the node says so.
    start_node('irregularity_source', params={
        'length_m': 400.0, 'spacing_m': SPACING_M, 'speed_mps': SPEED_MPS, 'time_scale': 3.0,
        'wait_for_subscribers': 1}).wait_for_log('end of profile', timeout_s=30)
    assert ros_probe.wait_until(lambda: any(
        entry[:2] == (contract.WARN, 'Frequency too high.')
        for entry in _history(diagnostics, node_rate)), timeout_s=10)
