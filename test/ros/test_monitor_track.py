"""The monitor's track quality, live: D1 standard deviations per 200 m window of the stream."""

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
import numpy as np
import pytest

from vt_dynamics import contract
from vt_dynamics.analysis.track_quality import d1_band_std_m, d1_window_std
from vt_dynamics.model.profile_source import build_profile

PROFILE = {'track': 'high', 'spacing_m': 0.25, 'length_m': 1200.0, 'seed': 3}


def test_track_quality_windows_equal_the_batch_computation(start_node, ros_probe):
    chainage, z_up = build_profile(**PROFILE)
    expected = d1_window_std(chainage, z_up)
    assert len(expected) >= 20
    quality = ros_probe.collect(contract.absolute(contract.TRACK_QUALITY_TOPIC), PointStamped,
                                1000)
    diagnostics = ros_probe.collect(contract.DIAGNOSTICS_TOPIC, DiagnosticArray, 100)
    start_node('force_monitor', params={'track_quality': True}).wait_for_log('ready', 20)
    start_node('irregularity_source', params={
        **PROFILE, 'time_scale': 4.0, 'wait_for_subscribers': 1})
    # The last windows need the profile's end: every window is published once it is final.
    assert quality.wait_for(len(expected), timeout_s=40), (len(quality), len(expected))
    published = quality.messages()
    centres = np.array([message.point.x for message in published])
    stds = np.array([message.point.z for message in published])
    np.testing.assert_allclose(
        centres, [0.5 * (w.window_start_m + w.window_end_m) for w in expected], atol=1e-9)
    np.testing.assert_allclose(stds, [w.std_m for w in expected], rtol=1e-9)
    lost = [status for array in diagnostics.messages() for status in array.status
            if status.name == 'force_monitor: stream']
    assert lost and {kv.key: kv.value for kv in lost[-1].values}['track_input_lost'] == '0'
    assert all(message.header.frame_id == contract.TRACK_FRAME for message in published)
    # ORE high over 3-100 m: about 0.91 mm in D1; 1.2 km of one realisation is within 15 %.
    assert np.sqrt(np.mean(stds ** 2)) == pytest.approx(d1_band_std_m('high'), rel=0.15)
