"""
The track estimator (issue 24): its prior, its sensors, its stream, and the validation.

The validation tests run a shortened version of ``estimate-study`` (900 m per case instead
of 1500 m) against the issue's targets; ``test_carbody_only_misses_the_forces`` holds the
finding that the carbody sensors alone cannot give the wheel forces.
"""

import math

import numpy as np
import pytest
from scipy import integrate

from vt_dynamics import contract
from vt_dynamics.engine import StreamingEngine
from vt_dynamics.engine.force_model import output_state_space
from vt_dynamics.estimation.kalman import EstimatorConfig, TrackEstimator
from vt_dynamics.estimation.prior import ore_prior
from vt_dynamics.estimation.report import table_markdown, verdicts
from vt_dynamics.estimation.sensors import ALL_SENSORS, sensor_state_space, sensor_subset
from vt_dynamics.estimation.stream import EstimatorStream
from vt_dynamics.estimation.truth import measured, simulate_truth
from vt_dynamics.estimation.validation import Case, nees, validate
from vt_dynamics.model.irregularity import synthesise_ore_profile
from vt_dynamics.model.ore import ore_psd
from vt_dynamics.model.parameters import VehicleTrackParameters

PARAMS = VehicleTrackParameters()


def test_prior_is_the_ore_psd_times_a_butterworth_high_pass():
    prior = ore_prior('low', 100.0)
    w = np.geomspace(1e-3, 10.0, 50)
    corner = 2.0 * math.pi / 100.0
    high_pass = w ** 4 / (w ** 4 + corner ** 4)  # |H|^2 of the 2nd-order Butterworth
    np.testing.assert_allclose(prior.psd(w), ore_psd(w) * high_pass, rtol=1e-9)
    # Its stationary variance is (1/pi) * integral of S, the package's convention.
    variance = (prior.h @ prior.stationary_covariance() @ prior.h.T).item()
    integral = sum(integrate.quad(lambda x: prior.psd(np.array([x]))[0], a, b, limit=200)[0]
                   for a, b in ((0.0, 0.1), (0.1, 1.0), (1.0, 10.0), (10.0, np.inf)))
    assert variance == pytest.approx(integral / math.pi, rel=1e-6)


def test_prior_transition_keeps_the_stationary_covariance():
    prior = ore_prior('high')
    sigma = prior.stationary_covariance()
    phi, q = prior.transition(0.5)
    np.testing.assert_allclose(np.diag(sigma), 1.0, rtol=1e-9)  # scaled states
    np.testing.assert_allclose(phi @ sigma @ phi.T + q, sigma, rtol=1e-9, atol=1e-12)


def test_sensor_rows_are_the_engine_rows_and_the_contract_names():
    assert ALL_SENSORS == contract.SENSOR_NAMES
    forward = output_state_space(PARAMS)
    space = sensor_state_space(PARAMS, ALL_SENSORS)
    # The carbody sensors are the engine's carbody accelerations; forces are unchanged.
    np.testing.assert_array_equal(space.c[:4], forward.c[:4])
    np.testing.assert_allclose(space.c[-3:], forward.c[4:], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(space.d[-3:], forward.d[4:], atol=1e-12)
    # An axle box sees the irregularity directly (contact spring), a bogie does not.
    assert np.all(np.abs(space.d[4:8].diagonal()) > 1e5)
    assert np.all(space.d[8:10] == 0.0)
    with pytest.raises(ValueError, match='sensors'):
        sensor_subset('axle_box_5')


def test_truth_engine_gives_the_forward_engines_forces():
    profile = synthesise_ore_profile(200.0, seed=3)
    chainage, z_up = profile.sample_uniform(0.25, 200.0)
    speed = 250.0 / 3.6
    stamps = np.round(chainage / speed * contract.NANOSECONDS_PER_SECOND).astype(np.int64)
    plain = StreamingEngine(PARAMS).push(stamps, chainage, z_up)
    truth = simulate_truth(PARAMS, speed, 200.0, seed=3)
    np.testing.assert_array_equal(truth.stamps_ns, plain.stamps_ns)
    scale = np.max(np.abs(plain.forces_n))
    assert np.max(np.abs(truth.forces_n - plain.forces_n)) < 1e-9 * scale
    np.testing.assert_allclose(truth.accelerations_mps2[:, -3:], plain.accelerations_up_mps2,
                               atol=1e-9)


def test_nees_band_holds_a_consistent_error_and_flags_a_wrong_sigma():
    rng = np.random.default_rng(0)
    errors = rng.standard_normal(4000) * 2.0
    mean, low, high, n = nees(errors, np.full(4000, 2.0))
    assert low <= mean <= high and n > 1000
    mean_small, low, high, _ = nees(errors, np.full(4000, 1.0))  # sigma stated too small
    assert mean_small > high
    # Correlated errors are decimated: a slow sine counts as few samples.
    slow = np.sin(np.arange(4000) / 200.0)
    assert nees(slow, np.ones(4000))[3] < 50


def _readings(length_m=120.0, speed_kmh=250.0):
    truth = simulate_truth(PARAMS, speed_kmh / 3.6, length_m, seed=2)
    return truth, measured(truth, ALL_SENSORS, 0.02, 0.05, seed=2)


def test_stream_result_does_not_depend_on_message_order():
    truth, readings = _readings()
    speed = truth.speed_mps
    config = EstimatorConfig()
    outputs = []
    for order in (1, -1):
        stream = EstimatorStream(PARAMS, config, 0.0)
        steps = stream.add_speed(truth.stamps_ns[0], speed)
        for k, stamp in enumerate(truth.stamps_ns[:400]):
            if k % 10 == 0:
                steps += stream.add_speed(stamp + 1, speed)
            for i in range(len(ALL_SENSORS))[::order]:
                steps += stream.add_acceleration(ALL_SENSORS[i], stamp, readings[k, i])
        steps += stream.add_speed(truth.stamps_ns[400], speed)
        outputs.append(np.array([np.concatenate([s.forces_n, s.irregularity_up_m])
                                 for s in steps]))
    assert outputs[0].shape[0] == 400
    np.testing.assert_array_equal(outputs[0], outputs[1])


def test_stream_bridges_a_lost_sample_and_counts_late_messages():
    truth, readings = _readings()
    stream = EstimatorStream(PARAMS, EstimatorConfig(), 0.0)
    stream.add_speed(truth.stamps_ns[0], truth.speed_mps)
    stream.add_speed(truth.stamps_ns[100], truth.speed_mps)
    steps = []
    for k in range(50):
        if k == 20:
            continue  # every sensor lost for this stamp
        for i, name in enumerate(ALL_SENSORS):
            steps += stream.add_acceleration(name, truth.stamps_ns[k], readings[k, i])
    assert [s.stamp_ns for s in steps] == list(truth.stamps_ns[:50])
    assert stream.counts['bridged'] == 1 and not steps[20].measured
    assert stream.add_acceleration(ALL_SENSORS[0], truth.stamps_ns[3], 0.0) == []
    assert stream.counts['late'] == 1


def test_stream_leaves_out_a_sensor_whose_message_was_lost():
    truth, readings = _readings()
    stream = EstimatorStream(PARAMS, EstimatorConfig(), 0.0)
    stream.add_speed(truth.stamps_ns[0], truth.speed_mps)
    stream.add_speed(truth.stamps_ns[100], truth.speed_mps)
    steps = []
    for k in range(30):
        for i, name in enumerate(ALL_SENSORS):
            if not (k == 10 and i == 4):
                steps += stream.add_acceleration(name, truth.stamps_ns[k], readings[k, i])
    # Sample 10 waited for bogie_1 until that sensor sent sample 11, then went without it.
    assert len(steps) == 30 and not steps[10].measured and steps[11].measured
    assert stream.counts['incomplete'] == 1


def test_estimator_refuses_bad_input_with_a_clear_message():
    estimator = TrackEstimator(PARAMS, EstimatorConfig(sensors='axle_boxes'))
    with pytest.raises(ValueError, match=r'shape \(4,\)'):
        estimator.step(0, np.zeros(9), 50.0)
    with pytest.raises(ValueError, match='speed_mps'):
        estimator.step(0, np.zeros(4), -1.0)
    with pytest.raises(ValueError, match='noise_mps2'):
        TrackEstimator(PARAMS, EstimatorConfig(noise_mps2=0.0))


@pytest.mark.slow
@pytest.mark.parametrize('speed_kmh, noise', [(300.0, 0.1), (160.0, 0.02)])
def test_shortened_validation_meets_the_targets_with_every_sensor(speed_kmh, noise):
    figures = validate(PARAMS, Case(speed_kmh, noise, 'all', length_m=900.0))
    met = verdicts(figures)
    assert met['d1_std'] and met['d1_correlation'] and met['force_rms'], figures
    assert '| all |' in table_markdown([figures])


@pytest.mark.slow
def test_carbody_only_misses_the_forces():
    figures = validate(PARAMS, Case(300.0, 0.1, 'carbody', length_m=900.0))
    assert figures['force_rms_error_pct'] > 20.0, figures


@pytest.mark.slow
def test_estimator_is_consistent_on_a_profile_from_its_own_prior():
    figures = validate(PARAMS, Case(250.0, 0.02, 'all', length_m=900.0, truth='prior'))
    for key in ('profile_nees', 'axle_nees'):
        mean, low, high, _ = figures[key]
        assert low <= mean <= high, (key, figures[key])


@pytest.mark.slow
def test_steady_state_follows_the_full_recursion_and_leaves_it_for_a_missing_sensor():
    speed = 300.0 / 3.6  # 6 samples per 0.5 m node spacing
    truth = simulate_truth(PARAMS, speed, speed * 7.5 + 30.0, seed=5)
    readings = measured(truth, ALL_SENSORS, 0.02, 0.05, seed=5)
    readings[6000, 4] = np.nan  # bogie_1 lost once after the switch
    runs = {}
    for tolerance in (0.0, 1e-4):
        estimator = TrackEstimator(PARAMS, EstimatorConfig(steady_tolerance=tolerance))
        steps = [estimator.step(truth.stamps_ns[k], readings[k], speed) for k in range(7500)]
        runs[tolerance] = estimator, steps
    steady, steps = runs[1e-4]
    full_steps = runs[0.0][1]
    assert runs[0.0][0].steady_samples == 0 and steady.period_samples == 6
    # The switch came within the run, left for the lost sensor and came back.
    assert 1000 < steady.steady_samples < 7500 - 5000
    assert not steps[6000].measured
    # Estimates within 2 % of their stated std of the full recursion's, every sample; the
    # stated std within 1 % (z) and 5 % (forces: their std of about 25 N keeps falling in the
    # full recursion by 1 % per 3000 samples as the biases are learned, 1/t, when the
    # steady state has frozen it; measured 3.6 % at most in this run).
    for name, std_name, rtol in (('irregularity_up_m', 'irregularity_std_m', 0.01),
                                 ('forces_n', 'forces_std_n', 0.05)):
        std = np.array([getattr(s, std_name) for s in full_steps])
        diff = np.array([getattr(a, name) - getattr(b, name) for a, b in zip(steps, full_steps)])
        assert np.max(np.abs(diff) / std) < 0.02, name
        stated = np.array([getattr(s, std_name) for s in steps])
        np.testing.assert_allclose(stated, std, rtol=rtol)
    profile, full_profile = (np.vstack([s.profile for s in run]) for run in (steps, full_steps))
    np.testing.assert_array_equal(profile[:, 0], full_profile[:, 0])
    assert np.max(np.abs(profile[:, 1] - full_profile[:, 1]) / full_profile[:, 2]) < 0.02
    np.testing.assert_allclose(profile[:, 2], full_profile[:, 2], rtol=0.01)
