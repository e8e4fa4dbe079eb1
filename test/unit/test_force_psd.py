"""The model's predicted force PSD: its convention against sigma_Q and against a simulated run."""

import numpy as np
import pytest

from vt_dynamics.analysis.bands import band_power
from vt_dynamics.analysis.spectra import welch_psd
from vt_dynamics.engine import StreamingEngine
from vt_dynamics.model.frequency import force_psd, ModalForceResponse, sigma_q
from vt_dynamics.model.parameters import VehicleTrackParameters
from vt_dynamics.model.profile_source import build_profile, build_schedule, relative_stamps_ns
from vt_dynamics.nodes.monitor_prediction import PredictionCache

PARAMS = VehicleTrackParameters()
BAND_M = (3.0, 100.0)


@pytest.fixture(scope='module')
def modal():
    return ModalForceResponse.from_parameters(PARAMS)


@pytest.mark.parametrize('speed_kmh, track', [(72.0, 'low'), (250.0, 'high'), (300.0, 'low'),
                                              (160.0, 2.0e-7)])
def test_integral_of_the_psd_is_sigma_q_squared(modal, speed_kmh, track):
    speed = speed_kmh / 3.6
    frequency = np.linspace(speed / BAND_M[1], speed / BAND_M[0], 40_001)
    psd = force_psd(PARAMS, speed, frequency, track, BAND_M, modal=modal)
    assert psd.shape == (frequency.size, 4) and np.all(psd > 0.0)
    variance = np.trapezoid(psd, frequency, axis=0)
    np.testing.assert_allclose(variance, sigma_q(PARAMS, speed, track, BAND_M, modal=modal) ** 2,
                               rtol=0.005)


def test_psd_is_zero_outside_the_wavelength_band_and_takes_any_grid(modal):
    speed = 250.0 / 3.6
    frequency = np.arange(1001) * 0.5
    psd = force_psd(PARAMS, speed, frequency, 'low', BAND_M, modal=modal)
    inside = (frequency >= speed / 100.0) & (frequency <= speed / 3.0)
    assert np.all(psd[~inside] == 0.0) and np.all(psd[inside] > 0.0)
    assert psd[0].tolist() == [0.0] * 4
    # The same values whether computed on the whole grid or point by point, with or without a
    # precomputed decomposition.
    some = frequency[inside][::7]
    np.testing.assert_allclose(force_psd(PARAMS, speed, some, 'low', BAND_M),
                               psd[inside][::7], rtol=1e-10)
    # Four times the level A, four times the PSD.
    np.testing.assert_allclose(force_psd(PARAMS, speed, some, 4 * 4.032e-7, BAND_M),
                               4 * psd[inside][::7], rtol=1e-12)
    assert force_psd(PARAMS, speed, [], 'low', BAND_M).shape == (0, 4)
    assert np.all(force_psd(PARAMS, speed, [0.1, 30.0], 'low', BAND_M, modal=modal) == 0.0)


@pytest.mark.parametrize('kwargs, match', [
    ({'speed_mps': 0.0}, 'speed'),
    ({'frequency_hz': [-1.0, 2.0]}, 'frequency_hz'),
    ({'frequency_hz': [np.nan]}, 'frequency_hz'),
    ({'wavelength_band_m': (10.0, 3.0)}, 'wavelength band'),
    ({'track': 'no such level'}, 'track level'),
])
def test_psd_refuses_bad_arguments(kwargs, match):
    arguments = {'params': PARAMS, 'speed_mps': 50.0, 'frequency_hz': [1.0, 2.0],
                 'track': 'low', 'wavelength_band_m': BAND_M}
    arguments.update(kwargs)
    with pytest.raises(ValueError, match=match):
        force_psd(**arguments)


def test_psd_matches_a_welch_psd_of_a_simulated_run(modal):
    """A 72 s run at 250 km/h through the streaming engine, Welch-estimated like the monitor."""
    speed = 250.0 / 3.6
    chainage, z_up = build_profile(track='low', wavelength_min_m=BAND_M[0],
                                   wavelength_max_m=BAND_M[1], seed=1, spacing_m=0.25,
                                   length_m=5000.0)
    stamps = relative_stamps_ns(build_schedule(speed, [], 0.0), chainage) + 10 ** 9
    engine = StreamingEngine(PARAMS, 1000.0)
    forces = engine.push(stamps, chainage, z_up).forces_n
    assert forces.shape[0] > 60_000
    bins = np.column_stack([welch_psd(forces[:, j], 1000.0, 2000)[1] for j in range(4)])
    frequency = np.arange(1001) * 0.5
    # The prediction integrated finely over the same bands (its peaks are narrower than a bin).
    # Seen: within 3.3 % in 5-10 Hz, 0.5 % in 10-20 Hz, 1.1 % in 5-23 Hz (one seed, 71 s).
    for low, high in ((5.0, 10.0), (10.0, 20.0), (5.0, 23.0)):
        fine = np.linspace(low, high, 20_001)
        predicted = np.trapezoid(force_psd(PARAMS, speed, fine, 'low', BAND_M, modal=modal),
                                 fine, axis=0)
        measured = band_power(frequency, bins, [low, high])[0]
        np.testing.assert_allclose(measured / predicted, 1.0, atol=0.06)


WELCH_BINS_HZ = np.arange(1001) * 0.5
SPEED_MPS = 250.0 / 3.6


def _settle(cache, speed_mps=SPEED_MPS, track='low'):
    cache.update(speed_mps, track, BAND_M)
    cache.wait_idle(timeout_s=60.0)


def test_prediction_cache_predicts_the_psd_on_the_grid_it_is_given():
    cache = PredictionCache(PARAMS, speed_band_mps=1.0)
    try:
        _settle(cache)
        # No grid, no PSD (and sigma_Q as before).
        assert cache.predicted_psd() is None and np.isnan(cache.predicted_psd_speed_mps())
        assert np.all(np.isfinite(cache.predicted_sigma_n()))
        cache.set_frequency_grid(WELCH_BINS_HZ)
        assert cache.predicted_psd() is None
        _settle(cache)
        frequency, psd = cache.predicted_psd()
        np.testing.assert_array_equal(frequency, WELCH_BINS_HZ)
        np.testing.assert_array_equal(psd, force_psd(PARAMS, SPEED_MPS, WELCH_BINS_HZ, 'low',
                                                     BAND_M))
        assert not psd.flags.writeable and not frequency.flags.writeable
        assert cache.predicted_psd_speed_mps() == SPEED_MPS
        assert cache.error == ''
        # The same grid again keeps the PSD; the same speed does not recompute it.
        cache.set_frequency_grid(list(WELCH_BINS_HZ))
        _settle(cache, SPEED_MPS * (1 + 1e-4))
        assert cache.predicted_psd()[1] is psd
        # A new speed recomputes it.
        faster = 300.0 / 3.6
        _settle(cache, faster)
        np.testing.assert_array_equal(cache.predicted_psd()[1],
                                      force_psd(PARAMS, faster, WELCH_BINS_HZ, 'low', BAND_M))
        assert cache.predicted_psd_speed_mps() == faster
        # Another grid drops it until the next update.
        cache.set_frequency_grid(WELCH_BINS_HZ[:101])
        assert cache.predicted_psd() is None
        _settle(cache, faster)
        assert cache.predicted_psd()[1].shape == (101, 4)
        cache.set_frequency_grid(None)
        assert cache.predicted_psd() is None
        _settle(cache, faster)
        assert cache.predicted_psd() is None
    finally:
        cache.close()


def test_prediction_cache_drops_the_psd_on_reset():
    cache = PredictionCache(PARAMS, speed_band_mps=1.0)
    try:
        cache.set_frequency_grid(WELCH_BINS_HZ)
        _settle(cache)
        before = cache.predicted_psd()[1]
        stiffer = PARAMS.with_damping_ratios(primary=0.35)
        cache.reset(stiffer)
        assert cache.predicted_psd() is None
        _settle(cache)
        after = cache.predicted_psd()[1]
        np.testing.assert_array_equal(after, force_psd(stiffer, SPEED_MPS, WELCH_BINS_HZ, 'low',
                                                       BAND_M))
        assert not np.array_equal(before, after)
    finally:
        cache.close()


def test_prediction_cache_ignores_a_psd_job_for_an_older_model_or_grid():
    cache = PredictionCache(PARAMS, speed_band_mps=1.0)
    try:
        cache.set_frequency_grid(WELCH_BINS_HZ)
        cache.update(SPEED_MPS, 'low', BAND_M)
        # Reset and regrid while the jobs may still be queued: their results must not land.
        cache.reset(PARAMS.with_damping_ratios(primary=0.35))
        cache.set_frequency_grid(WELCH_BINS_HZ[:11])
        cache.wait_idle(timeout_s=60.0)
        assert cache.predicted_psd() is None
        _settle(cache)
        assert cache.predicted_psd()[0].shape == (11,)
    finally:
        cache.close()


def test_prediction_cache_reports_a_failed_psd_job_and_refuses_a_bad_grid():
    cache = PredictionCache(PARAMS, speed_band_mps=1.0)
    try:
        cache.set_frequency_grid(WELCH_BINS_HZ)
        _settle(cache, track='no such level')
        assert cache.predicted_psd() is None
        assert 'failed: ' in cache.error
        with pytest.raises(ValueError, match='frequency_hz'):
            cache.set_frequency_grid([-1.0, 0.0])
        # A failed job leaves nothing pending: the next update tries again.
        _settle(cache)
        assert cache.predicted_psd() is not None
    finally:
        cache.close()
