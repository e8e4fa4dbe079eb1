"""
``vt-dynamics simulate-sensors`` and ``vt-dynamics estimate``: real bags in, real bags out.

Also: the force monitor's track quality (its :class:`TrackQualityEstimator`) takes the
estimated profile as it is published (PointStamped every node spacing), so a monitor remapped
to ``estimate/track/irregularity`` reports the D1 of the estimate.
"""

import numpy as np
import pytest

from vt_dynamics import contract
from vt_dynamics.analysis.track_quality import d1_window_std, TrackQualityEstimator
from vt_dynamics.cli.main import main
from vt_dynamics.io.bags import BagWriter, iter_raw_messages, write_irregularity
from vt_dynamics.io.cdr import decode_point_stamped


def test_estimate_writes_every_topic_of_a_simulated_bag(tmp_path, capsys):
    sensors, out = tmp_path / 'sensors', tmp_path / 'out'
    assert main(['simulate-sensors', str(sensors), '--length-m', '80', '--sensors',
                 'axle_boxes']) == 0
    assert main(['estimate', str(sensors), str(out)]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert line.startswith('estimate: ') and '4 sensors' in line
    counts = {}
    for topic, _, _, _ in iter_raw_messages(out):
        counts[topic] = counts.get(topic, 0) + 1
    samples = counts[contract.absolute(contract.ESTIMATE_FORCE_TOPICS[0])]
    assert samples > 600
    for topic in (contract.ESTIMATE_AXLE_IRREGULARITY_TOPICS
                  + contract.ESTIMATE_AXLE_IRREGULARITY_STD_TOPICS
                  + contract.ESTIMATE_FORCE_TOPICS + contract.ESTIMATE_FORCE_STD_TOPICS):
        assert counts[contract.absolute(topic)] == samples, topic
    assert counts[contract.absolute(contract.ESTIMATE_IRREGULARITY_TOPIC)] > 50
    # An existing output is refused, not overwritten.
    assert main(['estimate', str(sensors), str(out)]) == 1
    assert 'exists' in capsys.readouterr().err


def test_estimate_refuses_a_bag_without_sensors_and_bad_options(tmp_path, capsys):
    profile_bag = tmp_path / 'profile'
    with BagWriter(profile_bag) as bag:
        write_irregularity(bag, np.arange(10) * 1_000_000, np.arange(10) * 0.25, np.zeros(10))
    assert main(['estimate', str(profile_bag), str(tmp_path / 'out')]) == 1
    err = capsys.readouterr().err
    assert err.startswith('error: ') and 'sensors/acceleration' in err and err.count('\n') == 1
    assert not (tmp_path / 'out').exists()
    sensors = tmp_path / 'sensors'
    assert main(['simulate-sensors', str(sensors), '--length-m', '60']) == 0
    assert main(['estimate', str(sensors), str(tmp_path / 'out'), '--noise-mps2', '0']) == 1
    assert 'noise_mps2' in capsys.readouterr().err
    assert main(['estimate', str(sensors), str(tmp_path / 'out'), '--sensors', 'wheel']) == 1
    assert not (tmp_path / 'out').exists()


@pytest.mark.slow  # 700 m of estimation: about 20 s
def test_monitor_track_quality_takes_the_estimated_profile(tmp_path):
    sensors, out = tmp_path / 'sensors', tmp_path / 'out'
    assert main(['simulate-sensors', str(sensors), '--length-m', '700', '--speed-kmh',
                 '300']) == 0
    assert main(['estimate', str(sensors), str(out)]) == 0
    rows = np.array([decode_point_stamped(data)[1:] for topic, _, _, data in
                     iter_raw_messages(out, [contract.absolute(
                         contract.ESTIMATE_IRREGULARITY_TOPIC)])])
    chainage, z = rows[:, 0], rows[:, 2]
    streaming = TrackQualityEstimator()
    windows = []
    for begin in range(0, chainage.size, 37):  # as messages arrive: a few at a time
        windows += streaming.update(chainage[begin:begin + 37], z[begin:begin + 37])
    batch = d1_window_std(chainage, z)
    assert len(windows) == len(batch) >= 2
    np.testing.assert_allclose([w.std_m for w in windows], [w.std_m for w in batch],
                               rtol=1e-9)
    assert all(2e-4 < w.std_m < 1.5e-3 for w in windows)


def _config_for(sensors):
    from vt_dynamics.estimation.kalman import EstimatorConfig
    return EstimatorConfig(sensors=sensors)


def test_fleet_estimates_many_bags_as_the_single_bag_command(tmp_path):
    from vt_dynamics.fleet.estimate_batch import estimate_many
    from vt_dynamics.model.parameters import VehicleTrackParameters
    bags = []
    for seed in (1, 2):
        bags.append(tmp_path / f'run_{seed}')
        assert main(['simulate-sensors', str(bags[-1]), '--length-m', '60', '--seed',
                     str(seed), '--sensors', 'axle_boxes']) == 0
    (tmp_path / 'broken').mkdir()
    rows = estimate_many(bags + [tmp_path / 'broken'], tmp_path / 'out',
                         VehicleTrackParameters(), _config_for)
    assert [row['status'] for row in rows] == ['ok', 'ok', 'failed']
    assert rows[2]['error']
    assert main(['estimate', str(bags[0]), str(tmp_path / 'single')]) == 0
    fleet = [data for _, _, _, data in iter_raw_messages(tmp_path / 'out' / 'run_1')]
    single = [data for _, _, _, data in iter_raw_messages(tmp_path / 'single')]
    assert fleet == single
