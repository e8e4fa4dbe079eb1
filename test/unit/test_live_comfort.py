"""The monitor's ride comfort without ROS: the sliding window, its values, the scales."""

import numpy as np
import pytest

from vt_dynamics.analysis.comfort import (iso2631_comfort, sperling_index_from_psd,
                                          sperling_index_from_time_series, sperling_ride_quality,
                                          weight_time_series, weighted_rms_from_psd)
from vt_dynamics.analysis.live_comfort import ComfortWindow, predicted_comfort
from vt_dynamics.engine import StreamingEngine
from vt_dynamics.model.carbody_response import predicted_acceleration_spectrum
from vt_dynamics.model.irregularity import synthesise_ore_profile
from vt_dynamics.model.parameters import VehicleTrackParameters

PARAMS = VehicleTrackParameters()
SPEED_MPS = 250.0 / 3.6
PERIOD_NS = 1_000_000


@pytest.fixture(scope='module')
def engine_run():
    """Run 90 s of ORE low at 250 km/h through the engine: stamps and accelerations (up)."""
    profile = synthesise_ore_profile(6300.0, seed=4)
    chainage, z = profile.sample_uniform(0.25, 6250.0)
    stamps = np.round(chainage / SPEED_MPS * 1e9).astype(np.int64)
    output = StreamingEngine(PARAMS).push(stamps, chainage, z)
    return output.stamps_ns, output.accelerations_up_mps2


def _fill(window, stamps, values, chunk=37):
    for start in range(0, stamps.size, chunk):
        window.update(stamps[start:start + chunk], values[start:start + chunk])


def test_window_value_equals_an_independent_offline_computation(engine_run):
    """
    Live (Welch PSD, Wb by its frequency form) against the time-domain Wb filter.

    The filter runs over the whole signal (settled) and its RMS is taken over the window's
    samples. The two estimators weight the samples differently (Hann segments at 50 % overlap
    do not sum to a constant): over 40 s windows of a 20 km run the ratio scatters with a
    standard deviation of 0.8-1.2 % around a mean within 0.7 % of 1, so within 4 % (3 sigma).
    """
    stamps, acceleration = engine_run
    window = ComfortWindow(40.0, 4.0)
    _fill(window, stamps, acceleration)
    values = window.evaluate()
    assert window.samples == 40_000 and values.duration_s == pytest.approx(40.0)
    np.testing.assert_array_equal(window.signal(), acceleration[-40_000:])
    weighted = weight_time_series(acceleration, 1000.0)[-40_000:]
    offline = np.sqrt(np.mean(weighted ** 2, axis=0))
    assert np.all(np.abs(values.a_wz_mps2 / offline - 1.0) < 0.04), (values.a_wz_mps2, offline)
    for point in range(3):
        offline_wz = sperling_index_from_time_series(acceleration[-40_000:, point], 1000.0)
        assert values.wz[point] == pytest.approx(offline_wz, abs=0.05)


def test_window_waits_until_full_and_restarts_off_the_grid(engine_run):
    stamps, acceleration = engine_run
    window = ComfortWindow(10.0, 4.0)
    _fill(window, stamps[:9_999], acceleration[:9_999])
    assert window.evaluate() is None
    _fill(window, stamps[9_999:12_000], acceleration[9_999:12_000])
    assert window.evaluate() is not None and window.samples == 10_000
    # A gap (a lost message, a re-synchronisation): the window starts again after it.
    window.update(stamps[12_500:12_600], acceleration[12_500:12_600])
    assert window.restarts == 1 and window.samples == 100 and window.evaluate() is None
    # Stamps going back restart it too.
    window.update(stamps[12_000:12_010], acceleration[12_000:12_010])
    assert window.restarts == 2 and window.samples == 10
    # A decimated stream is a uniform grid of its own step.
    decimated = ComfortWindow(10.0, 4.0)
    _fill(decimated, stamps[::2][:6_000], acceleration[::2][:6_000])
    assert decimated.restarts == 0 and decimated.period_s == pytest.approx(2e-3)
    assert decimated.evaluate() is not None


def test_window_rejects_bad_configuration():
    with pytest.raises(ValueError, match='segment_s'):
        ComfortWindow(2.0, 4.0)
    with pytest.raises(ValueError, match='window_s'):
        ComfortWindow(float('nan'), 4.0)


def test_live_value_agrees_with_the_prediction_within_its_scatter(engine_run):
    """
    The prediction is the model's PSD through the same functions as the live value.

    Over 40 s windows (after the 5 s start transient) the live a_wz scatters around the
    prediction with a standard deviation of a few percent (measured 2.6-3.6 % over 60 s
    windows, 4.3-9 % over 20 s): within 15 % here, Wz within 0.15.
    """
    stamps, acceleration = engine_run
    predicted = predicted_comfort(PARAMS, SPEED_MPS)
    frequency, psd = predicted_acceleration_spectrum(PARAMS, SPEED_MPS)
    np.testing.assert_allclose(predicted.a_wz_mps2, weighted_rms_from_psd(frequency, psd))
    np.testing.assert_allclose(predicted.wz, sperling_index_from_psd(frequency, psd))
    # The measured figures of doc/comfort.md (250 km/h, ORE low, 3-100 m).
    np.testing.assert_allclose(predicted.a_wz_mps2, [0.1021, 0.1006, 0.1185], atol=1e-4)
    for start in (5_000, 45_000):
        window = ComfortWindow(40.0, 4.0)
        _fill(window, stamps[start:start + 40_000], acceleration[start:start + 40_000], 500)
        live = window.evaluate()
        assert np.all(np.abs(live.a_wz_mps2 / predicted.a_wz_mps2 - 1.0) < 0.15), live
        assert np.all(np.abs(live.wz - predicted.wz) < 0.15), live


@pytest.mark.parametrize('a_w, words', [
    (0.1, 'not uncomfortable'), (0.315, 'a little uncomfortable'),
    (0.55, 'a little uncomfortable to fairly uncomfortable'),
    (0.9, 'fairly uncomfortable to uncomfortable'), (1.3, 'uncomfortable to very uncomfortable'),
    (2.2, 'very uncomfortable to extremely uncomfortable'), (3.0, 'extremely uncomfortable'),
    (float('nan'), 'unknown')])
def test_iso2631_annex_c_scale(a_w, words):
    assert iso2631_comfort(a_w) == words


@pytest.mark.parametrize('wz, grade', [(0.8, 'very good'), (1.0, 'very good'), (1.9, 'good'),
                                       (2.5, 'satisfactory'), (3.9, 'acceptable for running'),
                                       (4.2, 'not acceptable for running'),
                                       (4.8, 'not running-safe'), (5.5, 'dangerous')])
def test_sperling_ride_quality_scale(wz, grade):
    assert sperling_ride_quality(wz) == grade
