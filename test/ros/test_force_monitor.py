"""
The force monitor as a separate process over DDS, fed by a probe with synthetic force streams.

Closed forms: a white force of variance s^2 at rate fs has the one-sided PSD 2 s^2 / fs; a
sinusoid of amplitude A has the power A^2 / 2. Stamps are synthetic (t0 + k dt), so the probe
publishes faster than the stamps advance; the monitor works on stamps only.
"""

import math
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
import numpy as np
import pytest
from std_msgs.msg import Float64MultiArray

from vt_dynamics.analysis.spectra import band_power, unpack_spectrum, welch_psd

NS = 1_000_000_000
FORCE_TOPICS = [f'/wheel_force/axle_{axle}' for axle in range(1, 5)]


def _publish(probe, publishers, stamps_ns, forces, batch=100, pause_s=0.02):
    """Publish forces[i] (shape (n, len(publishers))) with stamps, paced in batches."""
    message = WrenchStamped()
    for start in range(0, len(stamps_ns), batch):
        for stamp, row in zip(stamps_ns[start:start + batch], forces[start:start + batch]):
            message.header.stamp.sec, message.header.stamp.nanosec = divmod(int(stamp), NS)
            for publisher, value in zip(publishers, row):
                message.wrench.force.z = float(value)
                publisher.publish(message)
        time.sleep(pause_s)


def _start(start_node, ros_probe, params):
    # This test feeds the per-axle topics itself (the batch topic is the dynamics node's).
    monitor = start_node('force_monitor', params={'input_topics': 'per_axle', **params})
    monitor.wait_for_log('ready', timeout_s=20)
    publishers = [ros_probe.publisher(topic, WrenchStamped, 10000) for topic in FORCE_TOPICS]
    for publisher in publishers:
        assert ros_probe.wait_for_matched(publisher, 1, timeout_s=20), publisher.topic_name
    diagnostics = ros_probe.collect('/diagnostics', DiagnosticArray, 100)
    assert ros_probe.wait_for_publishers('/diagnostics', 1, timeout_s=20)
    return monitor, publishers, diagnostics


def _statuses(diagnostics):
    latest = {}
    for array in diagnostics.messages():
        for status in array.status:
            if status.name.startswith('force_monitor: '):
                latest[status.name[len('force_monitor: '):]] = (
                    status.level[0], status.message,
                    {pair.key: pair.value for pair in status.values})
    return latest


def _wait_status(ros_probe, diagnostics, predicate, timeout_s=15.0):
    found = {}

    def check():
        found.update(_statuses(diagnostics))
        return predicate(found)
    assert ros_probe.wait_until(check, timeout_s=timeout_s), found
    return found


def test_welch_and_rms_through_the_node(start_node, ros_probe):
    rate_hz, sigma_n, amplitude_n, tone_hz = 200.0, 1000.0, 1500.0, 25.0
    n = 8000  # 40 s of stamps
    params = {'spectrum_window_s': 40.0, 'spectrum_segment_s': 2.0, 'spectrum_period_s': 1.0,
              'window_s': 5.0, 'speed_mps': 69.44}
    _, publishers, diagnostics = _start(start_node, ros_probe, params)
    psd = [ros_probe.collect(f'{topic}/psd', Float64MultiArray, 10) for topic in FORCE_TOPICS]
    rms = ros_probe.collect(f'{FORCE_TOPICS[0]}/rms', WrenchStamped, 10)
    rng = np.random.default_rng(11)
    noise = rng.normal(0.0, sigma_n, n)
    stamps = 100 * NS + np.arange(n, dtype=np.int64) * int(NS / rate_hz)
    tone = amplitude_n * np.sin(2 * np.pi * tone_hz * np.arange(n) / rate_hz + 0.3)
    _publish(ros_probe, publishers[:2], stamps, np.column_stack([noise, tone]))
    done_s = time.monotonic()
    assert ros_probe.wait_until(lambda: all(
        any(s.receive_ns * 1e-9 > done_s + 1.2 for s in c.samples()) for c in psd[:2]),
        timeout_s=15)
    frequency, noise_psd, label = unpack_spectrum(psd[0].messages()[-1].layout.dim,
                                                  psd[0].messages()[-1].data)
    assert label == 'psd_n2_per_hz'
    reference_f, reference = welch_psd(noise, rate_hz, 400)
    np.testing.assert_allclose(frequency, reference_f, rtol=1e-12)
    np.testing.assert_allclose(noise_psd, reference, rtol=1e-9)
    level = 2.0 * sigma_n ** 2 / rate_hz
    assert np.mean(noise_psd[1:-1]) == pytest.approx(level, rel=0.02)
    assert band_power(frequency, noise_psd) == pytest.approx(sigma_n ** 2, rel=0.02)
    message = psd[1].messages()[-1]
    frequency, tone_psd, _ = unpack_spectrum(message.layout.dim, message.data)
    assert frequency[np.argmax(tone_psd)] == pytest.approx(tone_hz)
    assert band_power(frequency, tone_psd, (tone_hz - 2.0, tone_hz + 2.0)) == pytest.approx(
        amplitude_n ** 2 / 2.0, rel=0.02)
    # The RMS is published at 1 Hz on its own timer: under load the message that covers the
    # last sample can come after the spectra, so wait for it rather than take the latest.
    assert ros_probe.wait_until(lambda: int(stamps[-1]) in set(rms.stamps_ns().tolist()),
                                timeout_s=15), rms.stamps_ns()[-3:]
    latest = next(m for m in reversed(rms.messages())
                  if m.header.stamp.sec * NS + m.header.stamp.nanosec == stamps[-1])
    window = int(5.0 * rate_hz)
    assert latest.wrench.force.z == pytest.approx(
        math.sqrt(np.mean(noise[-window:] ** 2)), rel=1e-9)
    statuses = _wait_status(ros_probe, diagnostics,
                            lambda s: s.get('axle 1', (0, '', {}))[2].get('samples') == str(n))
    values = statuses['axle 1'][2]
    assert float(values['rms_run_n']) == pytest.approx(math.sqrt(np.mean(noise ** 2)),
                                                       rel=1e-9)
    assert float(values['predicted_sigma_n']) > 1000.0
    assert statuses['stream'][2]['lost_samples'] == '0'


def test_gaps_restart_limits_and_stale(start_node, ros_probe):
    params = {'dynamic_force_limit_n': 5000.0, 'rms_limit_n': 3000.0,
              'stale_timeout_s': 1.0, 'speed_mps': 69.44}
    _, publishers, diagnostics = _start(start_node, ros_probe, params)
    period = 1_000_000
    first = 100 * NS + np.r_[np.arange(1000), np.arange(1050, 2000)].astype(np.int64) * period
    _publish(ros_probe, publishers, first, np.full((first.size, 4), 1000.0))
    # The dynamics node restarts: a new grid 50 s earlier, then one force per limit.
    second = 50 * NS + np.arange(2000, dtype=np.int64) * period
    limit_forces = np.tile([270e3, 0.0, 3200.0, 1000.0], (second.size, 1))
    limit_forces[::100, 1] = 4700.0  # peaks in the warn band, RMS 470 N far below its limit
    _publish(ros_probe, publishers, second, limit_forces)
    statuses = _wait_status(ros_probe, diagnostics, lambda s: all(
        s.get(f'axle {axle}', (0, '', {}))[2].get('samples') == '2000' for axle in range(1, 5))
        and s.get('stream', (0, '', {}))[2].get('restarts') == '1')
    stream = statuses['stream'][2]
    assert stream['gaps'] == '1'
    assert stream['lost_samples'] == str(4 * 50)
    level, message, values = statuses['axle 1']
    assert level == 2 and 'total vertical wheel force' in message and 'GM/TT0088' in message
    assert float(values['max_total_force_n']) == pytest.approx(270e3 + 58182.85445, rel=1e-6)
    level, message, _ = statuses['axle 2']
    assert level == 1 and 'dynamic wheel force' in message
    level, message, _ = statuses['axle 3']
    assert level == 2 and 'RMS' in message
    assert statuses['axle 4'][0] == 0
    stale = _wait_status(ros_probe, diagnostics,
                         lambda s: 'stale input' in s.get('stream', (0, '', {}))[1])
    assert stale['stream'][0] == 1 and stale['stream'][2]['stale'] == 'true'


@pytest.mark.timing  # a pace bound: 10 s of 4 x 1 kHz within 20 s
def test_no_loss_at_4_by_1_khz(start_node, ros_probe):
    _, publishers, diagnostics = _start(start_node, ros_probe, {'speed_mps': 69.44})
    n = 10_000
    stamps = 100 * NS + np.arange(n, dtype=np.int64) * 1_000_000
    forces = np.random.default_rng(5).normal(0.0, 1500.0, (n, 4))
    started = time.monotonic()
    _publish(ros_probe, publishers, stamps, forces, batch=10, pause_s=0.01)
    wall_s = time.monotonic() - started
    statuses = _wait_status(ros_probe, diagnostics, lambda s: s.get(
        'stream', (0, '', {}))[2].get('received') == str(4 * n), timeout_s=20)
    stream = statuses['stream'][2]
    assert (stream['lost_samples'], stream['gaps'], stream['restarts']) == ('0', '0', '0')
    # The probe paces 10 s of 4 x 1 kHz; this only checks it was not far slower (at least
    # half real time: 2,000 messages/s), so the no-loss result above was taken under load.
    # 14 s was too tight with one core busy (14.2 s in a CI-like run: the probe's own pace).
    assert wall_s < 20.0, f'the probe published 4 x {n} messages in {wall_s:.1f} s'


def test_best_effort_dynamics_node_still_feeds_the_monitor(start_node, ros_probe):
    # A reliable reader never matches a best-effort writer, silently: the monitor ('auto')
    # follows what the dynamics node offers. Started first, it switches when the node comes.
    monitor = start_node('force_monitor', params={'window_s': 1.0})
    monitor.wait_for_log('ready', timeout_s=20)
    diagnostics = ros_probe.collect('/diagnostics', DiagnosticArray, 100)
    node = start_node('dynamics_node', params={'output_reliability': 'best_effort'})
    node.wait_for_log('ready', timeout_s=20)
    assert monitor.wait_for_log('subscription switched from reliable to best_effort',
                                timeout_s=20), monitor.log_text()
    start_node('irregularity_source', params={'length_m': 200.0, 'time_scale': 2.0,
                                              'wait_for_subscribers': 1})
    statuses = _wait_status(ros_probe, diagnostics, lambda s: int(
        s.get('stream', (0, '', {}))[2].get('received', '0')) >= 4 * 500, timeout_s=30)
    values = statuses['stream'][2]
    assert values['input_reliability'] == 'best_effort'
    assert values['matched_topics'] == '1'


def test_forced_reliable_monitor_reports_the_unmatched_best_effort_node(start_node, ros_probe):
    # Forced reliable (the old behaviour): nothing matches, and the diagnostics say so.
    start_node('force_monitor', params={'input_reliability': 'reliable'}).wait_for_log(
        'ready', timeout_s=20)
    diagnostics = ros_probe.collect('/diagnostics', DiagnosticArray, 100)
    start_node('dynamics_node', params={'output_reliability': 'best_effort'}).wait_for_log(
        'ready', timeout_s=20)
    statuses = _wait_status(ros_probe, diagnostics, lambda s: 'stream' in s)
    level, message, values = statuses['stream']
    assert values['input_reliability'] == 'reliable'
    assert values['matched_topics'] == '0' and 'no force message yet' in message


def test_compact_and_predicted_spectra(start_node, ros_probe):
    from vt_dynamics import contract
    from vt_dynamics.analysis.bands import band_power as bands_power
    from vt_dynamics.analysis.bands import third_octave_bands, unpack_band_levels
    from vt_dynamics.model.frequency import force_psd, sigma_q
    from vt_dynamics.model.parameters import VehicleTrackParameters

    rate_hz, speed_mps, n = 200.0, 69.44, 2400  # 12 s of stamps
    params = {'spectrum_window_s': 10.0, 'spectrum_segment_s': 2.0, 'spectrum_period_s': 1.0,
              'window_s': 5.0, 'speed_mps': speed_mps, 'diagnostics_period_s': 0.5}
    _, publishers, _ = _start(start_node, ros_probe, params)
    absolute = contract.absolute
    psd = ros_probe.collect(absolute(contract.PSD_TOPICS[0]), Float64MultiArray, 10)
    bands = ros_probe.collect(absolute(contract.PSD_BAND_TOPICS[0]), Float64MultiArray, 10)
    predicted_psd = ros_probe.collect(absolute(contract.PREDICTED_PSD_TOPICS[2]),
                                      Float64MultiArray, 10)
    predicted_bands = ros_probe.collect(absolute(contract.PREDICTED_PSD_BAND_TOPICS[2]),
                                        Float64MultiArray, 10)
    predicted_rms = ros_probe.collect(absolute(contract.PREDICTED_RMS_TOPICS[3]),
                                      WrenchStamped, 10)
    forces = np.random.default_rng(5).normal(0.0, 800.0, (n, 4))
    stamps = 100 * NS + np.arange(n, dtype=np.int64) * int(NS / rate_hz)
    _publish(ros_probe, publishers, stamps, forces, batch=200)
    assert ros_probe.wait_until(lambda: len(bands) and len(predicted_bands)
                                and len(predicted_rms), timeout_s=30), (
        len(bands), len(predicted_bands), len(predicted_rms))

    # Measured bands: <= 40 values, centres in the label, the band sums equal the PSD's.
    message = bands.messages()[-1]
    nominal_hz, rms = unpack_band_levels(message.layout.dim, message.data)
    _, edges_hz, expected_nominal = third_octave_bands()
    np.testing.assert_array_equal(nominal_hz, expected_nominal)
    assert rms.size <= 40 and message.layout.dim[0].label.startswith('third_octave_rms_n@hz:')
    frequency, density, _ = unpack_spectrum(psd.messages()[-1].layout.dim,
                                            psd.messages()[-1].data)
    resolved = np.isfinite(rms)
    # The 200 Hz stamps give bins to 100 Hz: the bands above are NaN, the rest resolved.
    assert resolved.sum() >= 20 and np.all(~resolved[nominal_hz > 100.0])
    np.testing.assert_allclose(rms[resolved] ** 2, bands_power(frequency, density, edges_hz)[
        resolved], rtol=1e-9)

    # Predicted: the model's PSD of axle 3 on the same bins, its bands, and sigma_Q4.
    model = VehicleTrackParameters()
    message = predicted_psd.messages()[-1]
    predicted_hz, predicted, label = unpack_spectrum(message.layout.dim, message.data)
    assert label == 'predicted_psd_n2_per_hz'
    np.testing.assert_array_equal(predicted_hz, frequency)
    np.testing.assert_allclose(predicted, force_psd(model, speed_mps, frequency)[:, 2],
                               rtol=1e-9)
    _, predicted_band_rms = unpack_band_levels(predicted_bands.messages()[-1].layout.dim,
                                               predicted_bands.messages()[-1].data)
    np.testing.assert_allclose(predicted_band_rms[resolved] ** 2, bands_power(
        frequency, predicted, edges_hz)[resolved], rtol=1e-9)
    assert predicted_rms.messages()[-1].wrench.force.z == pytest.approx(
        sigma_q(model, speed_mps)[3], rel=1e-9)


def test_speed_from_the_typed_topic_and_no_diagnostics_subscription(start_node, ros_probe):
    from geometry_msgs.msg import TwistStamped

    from vt_dynamics import contract
    from vt_dynamics.analysis.measure import latest_state, state_group
    from vt_dynamics.ros.state_topic import LATCHED_QOS
    monitor = start_node('force_monitor', params={'diagnostics_period_s': 0.2})
    monitor.wait_for_log('ready', timeout_s=20)
    state = ros_probe.collect(contract.state_topic(contract.MONITOR_NODE_NAME),
                              Float64MultiArray, 10)
    # Latched: published before the monitor's reader matched, it still arrives.
    speed = ros_probe.publisher(contract.absolute(contract.SPEED_TOPIC), TwistStamped,
                                LATCHED_QOS)
    message = TwistStamped()
    message.header.frame_id = contract.VEHICLE_FRAME
    message.twist.linear.x = 61.25
    speed.publish(message)
    assert ros_probe.wait_until(lambda: state_group(latest_state(state.messages()), 'stream')
                                .get('speed_mps') == 61.25, timeout_s=20), state.messages()[-1:]
    subscribed = dict(ros_probe.node.get_subscriber_names_and_types_by_node(
        contract.MONITOR_NODE_NAME, '/'))
    assert contract.absolute(contract.SPEED_TOPIC) in subscribed
    assert contract.DIAGNOSTICS_TOPIC not in subscribed, sorted(subscribed)
    # The axle statuses carry the prediction at that speed, as numbers.
    axle = state_group(latest_state(state.messages()), 'axle_4')
    assert axle['speed_mps'] == 61.25 and axle['received'] == 0
