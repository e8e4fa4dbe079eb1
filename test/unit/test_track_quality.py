"""The D1 track quality of a profile: filter, streaming = batch, and the PSD's prediction."""

import math

import numpy as np
import pytest

from vt_dynamics.analysis.track_quality import d1_band_std_m
from vt_dynamics.analysis.track_quality import d1_filter_gain
from vt_dynamics.analysis.track_quality import d1_filter_taps
from vt_dynamics.analysis.track_quality import d1_window_std
from vt_dynamics.analysis.track_quality import d1_window_std_cv
from vt_dynamics.analysis.track_quality import TrackQualityEstimator
from vt_dynamics.model.ore import ore_band_variance
from vt_dynamics.model.ore import track_level
from vt_dynamics.model.profile_source import build_profile

SPACING_M = 0.25


def as_array(windows):
    """Return windows as an (n, 3) array of start, end, std."""
    return np.array([tuple(w) for w in windows], dtype=float).reshape(-1, 3)


def filtered_valid(z_m, taps):
    """Return the filtered signal of ``z_m`` where the taps' support lies inside it."""
    return np.convolve(z_m, taps, mode='valid')


def stream(estimator, chainage_m, z_m, sizes):
    """Feed a profile in chunks of the given sizes (cycled) and collect the windows."""
    out, begin, k = [], 0, 0
    while begin < chainage_m.size:
        stop = begin + sizes[k % len(sizes)]
        out.extend(estimator.update(chainage_m[begin:stop], z_m[begin:stop]))
        begin, k = stop, k + 1
    return as_array(out)


@pytest.fixture(scope='module')
def profile_5km():
    return build_profile(track='high', seed=3, length_m=5000.0, spacing_m=SPACING_M)


def test_filter_has_its_minus_3_db_points_at_the_band_limits():
    gain_db = 20.0 * np.log10(d1_filter_gain([3.0, 25.0, 8.66, 100.0, 1.5], SPACING_M))
    assert gain_db[:2] == pytest.approx([-3.0, -3.0], abs=0.01)
    assert abs(gain_db[2]) < 0.05
    assert gain_db[3] < -80.0 and gain_db[4] < -40.0
    taps = d1_filter_taps(SPACING_M)
    assert taps.size % 2 == 1
    np.testing.assert_allclose(taps, taps[::-1], atol=1e-15)
    # An offset and a constant gradient are rejected exactly (zero DC gain, symmetric taps).
    assert abs(taps.sum()) < 1e-14
    ramp = 5.0 + 0.01 * SPACING_M * np.arange(5 * taps.size)
    assert np.max(np.abs(filtered_valid(ramp, taps))) < 1e-12
    # Another spacing, the same edges (the design is exact at any spacing).
    gain_db = 20.0 * np.log10(d1_filter_gain([3.0, 25.0], 0.5))
    assert gain_db == pytest.approx([-3.0, -3.0], abs=0.01)


def test_stream_equals_batch_whatever_the_chunking(profile_5km):
    chainage, z = profile_5km
    batch = as_array(d1_window_std(chainage, z))
    assert batch.shape[0] > 150
    np.testing.assert_allclose(np.diff(batch[:, 0]), 25.0)
    np.testing.assert_allclose(batch[:, 1] - batch[:, 0], 200.0)
    for sizes in ([chainage.size], [1000], [7, 4001, 13, 999]):
        result = stream(TrackQualityEstimator(), chainage, z, sizes)
        assert result.shape == batch.shape
        np.testing.assert_allclose(result[:, :2], batch[:, :2], rtol=0, atol=1e-9)
        np.testing.assert_allclose(result[:, 2], batch[:, 2], rtol=1e-9)
    # Two samples at a time, over the first 1.2 km (one call per 0.5 m).
    n_short = int(1200.0 / SPACING_M)
    result = stream(TrackQualityEstimator(), chainage[:n_short], z[:n_short], [2])
    short = as_array(d1_window_std(chainage[:n_short], z[:n_short]))
    assert short.shape[0] >= 25
    np.testing.assert_allclose(result, short, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(short, batch[:short.shape[0]], rtol=1e-9, atol=1e-12)


def test_latency_a_window_is_emitted_once_its_filtered_values_are_final(profile_5km):
    chainage, z = profile_5km
    estimator = TrackQualityEstimator(spacing_m=SPACING_M)
    latency = estimator.latency_m
    assert latency == pytest.approx(d1_filter_taps(SPACING_M).size // 2 * SPACING_M)
    assert 100.0 < latency < 250.0
    first = d1_window_std(chainage, z)[0]
    # The first window starts where the filter's look-back is full.
    assert latency <= first.window_start_m < latency + 25.0
    n_before = int(round((first.window_end_m - SPACING_M + latency) / SPACING_M))
    assert estimator.update(chainage[:n_before], z[:n_before]) == []
    emitted = estimator.update(chainage[n_before:n_before + 1], z[n_before:n_before + 1])
    assert len(emitted) == 1 and emitted[0].window_start_m == first.window_start_m


def test_gap_and_spacing_change_restart_and_are_counted(profile_5km):
    chainage, z = profile_5km
    keep = (chainage < 2000.0) | (chainage >= 2010.0)
    x_gap, z_gap = chainage[keep], z[keep]
    # Past 4000 m, every second sample: a spacing change (0.5 m).
    coarse = (x_gap < 4000.0) | (np.arange(x_gap.size) % 2 == 0)
    x_gap, z_gap = x_gap[coarse], z_gap[coarse]
    estimator = TrackQualityEstimator()
    result = stream(estimator, x_gap, z_gap, [777])
    assert estimator.restarts == 2
    assert estimator.spacing_m == pytest.approx(0.5)
    batch = as_array(d1_window_std(x_gap, z_gap))
    np.testing.assert_allclose(result, batch, rtol=1e-9, atol=1e-12)
    # No window straddles the gap or the change, and each run starts after the look-back.
    assert not np.any((batch[:, 0] < 2010.0) & (batch[:, 1] > 2000.0))
    assert not np.any((batch[:, 0] < 4000.0) & (batch[:, 1] > 3999.75))
    after_gap = batch[(batch[:, 0] > 2000.0) & (batch[:, 0] < 4000.0), 0]
    assert after_gap.min() >= 2010.0 + d1_filter_taps(SPACING_M).size // 2 * SPACING_M
    # With a fixed spacing, a step back restarts too.
    fixed = TrackQualityEstimator(spacing_m=SPACING_M)
    fixed.update(chainage[:100], z[:100])
    fixed.update(chainage[50:60], z[50:60])
    assert fixed.restarts == 1


def test_band_std_prediction_includes_the_filter_response():
    for track in ('low', 'high'):
        predicted = d1_band_std_m(track)
        ideal = math.sqrt(ore_band_variance(track, (3.0, 25.0)))
        # The -3 dB edges let in about as much as they cut: within 1 % of the ideal band.
        assert predicted == pytest.approx(ideal, rel=0.01)
        assert predicted != pytest.approx(ideal, rel=1e-4)
    ratio = d1_band_std_m('high') / d1_band_std_m('low')
    assert ratio == pytest.approx(math.sqrt(track_level('high') / track_level('low')))


@pytest.mark.parametrize('track', ['low', 'high'])
def test_window_std_of_synthesised_profiles_matches_the_psd(track):
    # Measured (20 km, seeds 0-2, both tracks alike, the level only scales):
    # RMS of the window std / prediction 0.9987, 1.0032, 1.0000; mean 0.9917, 0.9961, 0.9928
    # (the mean sits below by Jensen's CV^2 / 2 = 0.75 %); CV 0.119-0.121 vs 0.123 predicted.
    predicted = d1_band_std_m(track)
    cv_predicted = d1_window_std_cv(track)
    assert 0.10 < cv_predicted < 0.15
    for seed in range(3):
        chainage, z = build_profile(track=track, seed=seed, length_m=20000.0)
        std = as_array(d1_window_std(chainage, z))[:, 2]
        assert std.size > 700
        assert math.sqrt(np.mean(np.square(std))) == pytest.approx(predicted, rel=0.02)
        assert np.mean(std) == pytest.approx(predicted * (1.0 - cv_predicted ** 2 / 2),
                                             rel=0.02)
        assert np.std(std) / np.mean(std) == pytest.approx(cv_predicted, rel=0.25)


def test_bad_arguments_are_rejected():
    with pytest.raises(ValueError, match='band_m'):
        d1_filter_taps(SPACING_M, (25.0, 3.0))
    with pytest.raises(ValueError, match='twice the spacing'):
        d1_filter_taps(2.0, (3.0, 25.0))
    with pytest.raises(ValueError, match='spacing_m'):
        TrackQualityEstimator(spacing_m=-1.0)
    with pytest.raises(ValueError, match='step_m'):
        TrackQualityEstimator(step_m=0.0)
    with pytest.raises(ValueError, match='differ in size'):
        TrackQualityEstimator().update([0.0, 0.25], [0.0])
