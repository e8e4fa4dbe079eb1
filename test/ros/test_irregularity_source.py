"""
The irregularity source over DDS: the published profile, its stamps, pacing and errors.

The synthesis itself (band variance 1.32 mm for 3-100 m at the low level, Welch PSD against
(36)) is tested in test_irregularity.py; here the node must publish exactly that synthesis.
"""

from pathlib import Path
import re
import signal

from geometry_msgs.msg import PointStamped
import numpy as np
import pytest

from vt_dynamics.model.irregularity import cosine_dip, SpeedSchedule, synthesise_ore_profile
from vt_dynamics.model.irregularity import write_profile_csv
from vt_dynamics.ros.domain import isolated_ros_env
from vt_dynamics.ros.processes import NodeProcess


CONFIG_DIR = Path(__file__).resolve().parents[2] / 'config'


def collect_profile(ros_probe, start_node, params, expected_count, timeout_s=30.0):
    """Run the source to the end; return (stamps_ns, x, z) of what arrived, and its log."""
    collector = ros_probe.collect('/track/irregularity', PointStamped)
    params = dict(params, wait_for_subscribers=1, exit_when_done=True)
    source = start_node('irregularity_source', params=params)
    assert collector.wait_for(expected_count, timeout_s=timeout_s), (
        len(collector), source.log_text())
    assert source.wait(timeout_s=10.0) == 0
    assert 'end of profile' in source.log_text()
    messages = collector.messages()
    assert len(messages) == expected_count
    assert all(m.header.frame_id == 'track' for m in messages)
    return (collector.stamps_ns(), np.array([m.point.x for m in messages]),
            np.array([m.point.z for m in messages]), source.log_text())


def test_publishes_the_synthesis_with_time_at_stamps(ros_probe, start_node):
    params = {'track': 'high', 'seed': 7, 'spacing_m': 0.5, 'length_m': 200.0,
              'wavelength_min_m': 2.0, 'wavelength_max_m': 80.0, 'stamp_origin_s': 100.0,
              'speed_profile': [20.0, 30.0, 180.0, 60.0], 'time_scale': 20.0}
    stamps, x, z, _ = collect_profile(ros_probe, start_node, params, 400)
    expected_x, expected_z = synthesise_ore_profile(
        200.0, track='high', wavelength_band_m=(2.0, 80.0), seed=7).sample_uniform(0.5, 200.0)
    np.testing.assert_array_equal(x, expected_x)
    np.testing.assert_array_equal(z, expected_z)
    schedule = SpeedSchedule([(20.0, 30.0), (180.0, 60.0)], start_chainage_m=0.0)
    expected_stamps = 100 * 10**9 + np.round(schedule.time_at(x) * 1e9).astype(np.int64)
    np.testing.assert_array_equal(stamps, expected_stamps)
    # Another seed is another profile.
    other = synthesise_ore_profile(200.0, track='high', wavelength_band_m=(2.0, 80.0),
                                   seed=8).sample_uniform(0.5, 200.0)[1]
    assert np.abs(other - z).max() > 1e-4


def test_csv_profile_with_defect(ros_probe, start_node, tmp_path):
    chainage = 100.0 + 0.2 * np.arange(150)
    height = 1e-3 * np.sin(chainage / 3.0)
    path = tmp_path / 'profile.csv'
    write_profile_csv(path, chainage, height)
    params = {'csv_path': str(path), 'defect_chainage_m': 110.0, 'defect_length_m': 2.0,
              'defect_depth_m': 0.004, 'speed_mps': 40.0, 'stamp_origin_s': 0.0,
              'time_scale': 10.0}
    stamps, x, z, _ = collect_profile(ros_probe, start_node, params, 150)
    np.testing.assert_array_equal(x, chainage)
    expected_z = height + cosine_dip(chainage, 110.0, 2.0, 0.004)
    np.testing.assert_array_equal(z, expected_z)
    assert z.min() < -0.003
    np.testing.assert_array_equal(
        stamps, np.round((chainage - 100.0) / 40.0 * 1e9).astype(np.int64))


@pytest.mark.timing  # measures the publishing pace
def test_time_scale_paces_publishing(ros_probe, start_node):
    # 2 s of travel (100 m at 50 m/s) at time_scale 4 must take 0.5 s of wall time. Measured
    # on the source's own log stamps (start and end of publishing): DDS delivery to the
    # probe adds its own bursts (retransmissions), which would say nothing about the pace.
    params = {'spacing_m': 0.5, 'length_m': 100.0, 'speed_mps': 50.0, 'time_scale': 4.0}
    stamps, _, _, log = collect_profile(ros_probe, start_node, params, 200)
    assert (stamps[-1] - stamps[0]) / 1e9 == pytest.approx(1.99, abs=1e-9)
    begin = float(re.search(r'\[(\d+\.\d+)\] \[irregularity_source\]: publishing', log)[1])
    end = float(re.search(r'\[(\d+\.\d+)\] \[irregularity_source\]: end of profile',
                          log)[1])
    assert end - begin == pytest.approx(1.99 / 4.0, abs=0.05)


def test_params_file_and_override_then_sigint(ros_probe, start_node):
    collector = ros_probe.collect('/track/irregularity', PointStamped)
    source = start_node('irregularity_source', params={'length_m': 1000.0},
                        args=['--ros-args', '--params-file',
                              str(CONFIG_DIR / 'irregularity_source.yaml')])
    source.wait_for_log('publishing', timeout_s=30.0)
    assert collector.wait_for(20, timeout_s=10.0)
    assert 'profile of 4000 samples' in source.log_text()
    source.send_signal(signal.SIGINT)
    assert source.wait(timeout_s=10.0) == 0


@pytest.mark.parametrize('params, fragment', [
    ({'track': 'medium'}, "track = 'medium'"),
    ({'spacing_m': -0.25}, 'spacing_m = -0.25'),
    ({'speed_mps': 0.0}, 'speed_mps = 0.0'),
    ({'speed_profile': [0.0, 30.0, 100.0]}, 'speed_profile'),
    ({'speed_profile': [0.0, 30.0, 100.0, -5.0]}, 'speed_profile'),
    ({'time_scale': 0.0}, 'time_scale = 0.0'),
    ({'wait_for_subscribers': -1}, 'wait_for_subscribers = -1'),
    ({'defect_depth_m': -0.01}, 'defect_depth_m = -0.01'),
    ({'csv_path': 'no/such/profile.csv'}, 'no/such/profile.csv'),
    ({'speed_mps': 70}, 'speed_mps'),
])
def test_bad_parameters_exit_1_with_one_line(tmp_path, params, fragment):
    # The node exits while starting; its domain is still one of this worker's own.
    source = NodeProcess('irregularity_source', params=params, log_path=tmp_path / 'log',
                         env=isolated_ros_env()).start()
    assert source.wait(timeout_s=30.0) == 1
    lines = source.log_text().strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('error: ') and fragment in lines[0], lines
