"""
Carbody accelerations and ride comfort, live: replay -> dynamics_node -> record + force_monitor.

Flow-controlled (keep-all on every hop), the three ``carbody/acceleration/*`` topics arrive
complete and equal ``vt-dynamics process`` of the same bag bit for bit; the monitor's live
ride comfort equals the same computation done offline on the recorded accelerations, and
agrees with its prediction from the model within the scatter of a 40 s window.
"""

from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest
from std_msgs.msg import Float64MultiArray

from vt_dynamics import contract
from vt_dynamics.analysis.live_comfort import ComfortWindow
from vt_dynamics.analysis.measure import latest_status_values
from vt_dynamics.io.bags import read_accelerations
from vt_dynamics.testing.bag_chain import ChainSpec, run_chain


VT_DYNAMICS = str(Path(sys.executable).parent / 'vt-dynamics')
SPEED_MPS = 250.0 / 3.6
WINDOW_S = 30.0
COMFORT_STATUS = 'force_monitor' + contract.COMFORT_STATUS_SUFFIX


def _bags(folder, length_km, seed):
    """Make an ORE-low bag at 250 km/h and ``vt-dynamics process`` of it."""
    subprocess.run([VT_DYNAMICS, 'make-profile', str(folder / 'in'), '--length-km',
                    str(length_km), '--speed-kmh', '250', '--seed', str(seed),
                    '--stamp-origin-s', '1000'], check=True, capture_output=True)
    subprocess.run([VT_DYNAMICS, 'process', str(folder / 'in'), str(folder / 'reference')],
                   check=True, capture_output=True)
    return folder / 'in', folder / 'reference'


def test_acceleration_topics_arrive_complete_and_equal_process(ros_probe, ros_env, tmp_path):
    """0.8 km (7 s of output): every step of the three topics recorded, bit for bit."""
    in_bag, reference_bag = _bags(tmp_path, 0.8, 3)
    topics = contract.BAG_ACCELERATION_TOPICS
    run = run_chain(ros_probe, ros_env, ChainSpec(in_bag, tmp_path / 'out', tmp_path, rate=16.0,
                                                  flow_control=True, topics=topics))
    assert run.record_lost == dict.fromkeys(topics, 0), run.record_log
    steps = run.published_steps
    assert steps > 6_000 and all(run.recorded_counts[topic] == steps for topic in topics)
    print(f'chain {run.chain_wall_s:.1f} s for {steps} steps')
    reference_stamps, reference = read_accelerations(reference_bag)
    stamps, recorded = read_accelerations(tmp_path / 'out')
    np.testing.assert_array_equal(stamps, reference_stamps)
    assert np.array_equal(recorded, reference)
    assert 0.05 < np.max(np.abs(recorded)) < 5.0  # m/s^2


@pytest.mark.timing  # the kit's end-of-run check races under CPU contention (see issue 21 report)
def test_monitor_comfort_equals_offline_and_agrees_with_prediction(
        ros_probe, ros_env, tmp_path):
    """
    3 km (43 s of output): the monitor's last 30 s window, live and predicted.

    Only the acceleration batch (one message per input sample) flows; the recorder records
    nothing, so the chain is quick. The node's own engine run offline gives the signal.
    """
    in_bag, reference_bag = _bags(tmp_path, 3.0, 11)
    comfort = ros_probe.collect(contract.absolute(contract.COMFORT_TOPIC), Float64MultiArray)
    diagnostics = ros_probe.collect(contract.DIAGNOSTICS_TOPIC, contract.DIAGNOSTICS_TYPE)
    run = run_chain(ros_probe, ros_env, ChainSpec(
        in_bag, tmp_path / 'out', tmp_path, rate=16.0, flow_control=True, record=False,
        monitor_params={'speed_mps': SPEED_MPS, 'input_history': 'keep_all',
                        'spectrum_window_s': WINDOW_S, 'spectrum_period_s': 0.5,
                        'diagnostics_period_s': 0.25, 'ride_comfort': True}))
    stamps, recorded = read_accelerations(reference_bag)
    steps = run.published_steps
    assert steps == stamps.size > 40_000, (steps, stamps.size)
    print(f'chain {run.chain_wall_s:.1f} s for {steps} steps')

    # The monitor took every step of the batch, and published comfort after that (the
    # chain stops the nodes one second after it settled: two 0.5 s comfort periods).
    values = latest_status_values(diagnostics.messages(), COMFORT_STATUS)
    assert values[contract.ACCELERATIONS_RECEIVED] == str(steps), values
    assert values[contract.ACCELERATIONS_LOST] == '0' and values['window_restarts'] == '0'
    message = comfort.messages()[-1]
    assert [dim.label for dim in message.layout.dim] == [
        'a_wz_mps2|a_wz_predicted_mps2|sperling_wz|sperling_wz_predicted', 'front|centre|rear']
    live_awz, predicted_awz, live_wz, predicted_wz = np.reshape(message.data, (4, 3))

    # Live = the same computation offline on the recorded accelerations (the last 30 s).
    offline = ComfortWindow(WINDOW_S, 4.0)
    offline.update(stamps, recorded)
    expected = offline.evaluate()
    np.testing.assert_allclose(live_awz, expected.a_wz_mps2, rtol=1e-12)
    np.testing.assert_allclose(live_wz, expected.wz, rtol=1e-12)
    # Live against predicted: a 30 s window scatters by 3-6 % (1 sigma; test_live_comfort
    # measured 2.6-3.6 % over 60 s and 4.3-9 % over 20 s windows): 15 % and 0.2 in Wz.
    assert np.all(np.abs(live_awz / predicted_awz - 1.0) < 0.15), (live_awz, predicted_awz)
    assert np.all(np.abs(live_wz - predicted_wz) < 0.2), (live_wz, predicted_wz)
    # The diagnostics say it on the standards' scales.
    assert values[f'{contract.COMFORT_AWZ}_centre'] == f'{live_awz[1]:.4f}'
    assert values['iso2631_comfort_centre'] == 'not uncomfortable'
    assert values['sperling_ride_quality_predicted_centre'] == 'good'
    print([status.message for array in diagnostics.messages() for status in array.status
           if status.name == COMFORT_STATUS][-1])
    print(values)
    print('live a_wz', live_awz, 'predicted', predicted_awz)
    print('live Wz', live_wz, 'predicted', predicted_wz)
