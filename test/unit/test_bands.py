"""One-third-octave bands of a PSD: the IEC 61260-1 base-10 bands and the fractional-bin sums."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from vt_dynamics.analysis.bands import (band_label, band_power, band_rms, MAX_LABEL_CHARS,
                                        nominal_centre_hz, pack_band_levels, parse_band_label,
                                        third_octave_bands, unpack_band_levels)
from vt_dynamics.analysis.spectra import welch_psd

NOMINAL_05_TO_400 = [0.5, 0.63, 0.8, 1, 1.25, 1.6, 2, 2.5, 3.15, 4, 5, 6.3, 8, 10, 12.5, 16, 20,
                     25, 31.5, 40, 50, 63, 80, 100, 125, 160, 200, 250, 315, 400]
#: The monitor's Welch bins: 1000 Hz, 2000-sample segments: 1001 bins, df = 0.5 Hz.
RATE_HZ = 1000.0
SEGMENT = 2000


def welch_bins():
    return np.arange(SEGMENT // 2 + 1) * RATE_HZ / SEGMENT


def test_bands_0p5_to_400_hz_are_the_standard_ones():
    centres, edges, nominal = third_octave_bands(0.5, 400.0)
    assert nominal.tolist() == NOMINAL_05_TO_400
    assert centres.size == 30 and edges.size == 31
    np.testing.assert_allclose(centres, 1000.0 * 10.0 ** (np.arange(-33, -3) / 10.0),
                               rtol=1e-14)
    np.testing.assert_allclose(edges[:-1], centres * 10.0 ** -0.05, rtol=1e-14)
    np.testing.assert_allclose(edges[1:], centres * 10.0 ** 0.05, rtol=1e-14)
    # Centres are the geometric means of their edges; nominal within 2 % of the exact ones.
    np.testing.assert_allclose(np.sqrt(edges[:-1] * edges[1:]), centres, rtol=1e-14)
    np.testing.assert_allclose(nominal, centres, rtol=0.02)
    assert centres[0] == pytest.approx(0.501187, rel=1e-6)
    assert centres[-1] == pytest.approx(398.107, rel=1e-6)


def test_nominal_centres_over_several_decades():
    assert nominal_centre_hz(0) == 1000.0
    assert nominal_centre_hz(1) == 1250.0
    assert nominal_centre_hz(-15) == 31.5
    assert nominal_centre_hz(-40) == 0.1
    assert nominal_centre_hz(-38) == 0.16


def test_band_range_picks_the_nearest_bands_and_refuses_bad_ranges():
    _, _, nominal = third_octave_bands(1.0, 1.0)
    assert nominal.tolist() == [1.0]
    _, _, nominal = third_octave_bands(0.52, 390.0)
    assert nominal[0] == 0.5 and nominal[-1] == 400.0
    for low, high in ((0.0, 10.0), (10.0, 1.0), (-1.0, 1.0), (1.0, math.inf)):
        with pytest.raises(ValueError, match='low_hz'):
            third_octave_bands(low, high)


def piecewise_integral(frequency_hz, psd, low_hz, high_hz):
    """Integrate the bins' piecewise-constant PSD over [low, high], bin by bin (reference)."""
    df = frequency_hz[1] - frequency_hz[0]
    total = 0.0
    for f_k, p_k in zip(frequency_hz, psd):
        overlap = min(high_hz, f_k + df / 2) - max(low_hz, f_k - df / 2, 0.0)
        total += p_k * max(overlap, 0.0)
    return total


def test_band_powers_add_up_to_the_integral_of_the_bins():
    rng = np.random.default_rng(3)
    frequency = welch_bins()
    psd = rng.uniform(0.0, 2.0, frequency.size)
    _, edges, _ = third_octave_bands(0.5, 400.0)
    power = band_power(frequency, psd, edges)
    assert np.all(power >= 0.0)
    # Bands covering [f_a, f_b] hold the integral of the piecewise-constant PSD over it.
    for first, last in ((0, 29), (0, 0), (5, 17), (20, 29)):
        reference = piecewise_integral(frequency, psd, edges[first], edges[last + 1])
        assert math.fsum(power[first:last + 1]) == pytest.approx(reference, rel=1e-5)
    # Over whole bins the integral is the plain bin sum.
    whole = band_power(frequency, psd, [0.25, 100.25])
    assert whole[0] == pytest.approx(math.fsum(psd[1:201]) * 0.5, rel=1e-12)
    # The 0 Hz bin covers [0, df/2] only.
    assert band_power(frequency, psd, [0.0, 0.25])[0] == pytest.approx(psd[0] * 0.25)
    np.testing.assert_allclose(band_rms(frequency, psd, edges), np.sqrt(power))


@pytest.mark.parametrize('segment, bands',
                         [(SEGMENT, (19, 22, 26, 29)), (40 * SEGMENT, (4, 8, 13))])
def test_a_sine_at_a_band_centre_lands_in_that_band(segment, bands):
    # A line spreads over the Hann window's main lobe (+-2 bins), so the bands must be several
    # bins wide: 20 Hz and up at the monitor's df = 0.5 Hz, down to 1.25 Hz at df = 0.0125 Hz.
    time_s = np.arange(400_000) / RATE_HZ
    centres, edges, nominal = third_octave_bands(0.5, 400.0)
    for band in bands:
        amplitude = 3.0
        signal = amplitude * np.sin(2.0 * np.pi * centres[band] * time_s + 0.3)
        frequency, psd = welch_psd(signal, RATE_HZ, segment)
        power = band_power(frequency, psd, edges)
        variance = amplitude ** 2 / 2.0
        assert power[band] > 0.9 * variance, nominal[band]
        assert np.nansum(power) == pytest.approx(variance, rel=0.02)


def test_white_noise_gives_band_power_proportional_to_band_width():
    frequency = welch_bins()
    level = 0.7
    psd = np.full(frequency.size, level)
    _, edges, _ = third_octave_bands(0.5, 400.0)
    np.testing.assert_allclose(band_power(frequency, psd, edges), level * np.diff(edges),
                               rtol=1e-12)
    # And with a Welch estimate of real white noise, statistically (bands above 10 Hz hold
    # enough bins for a few % scatter).
    rng = np.random.default_rng(11)
    sigma = 2.0
    frequency, psd = welch_psd(sigma * rng.standard_normal(400_000), RATE_HZ, SEGMENT)
    power = band_power(frequency, psd, edges)
    expected = sigma ** 2 / (RATE_HZ / 2.0) * np.diff(edges)
    upper = slice(13, 30)
    np.testing.assert_allclose(power[upper] / expected[upper], 1.0, atol=0.1)


def test_bands_past_the_spectrum_end_are_nan():
    frequency = np.arange(101) * 0.5
    psd = np.ones((frequency.size, 4))
    _, edges, _ = third_octave_bands(0.5, 400.0)
    rms = band_rms(frequency, psd, edges)
    assert rms.shape == (30, 4)
    end = frequency[-1] + 0.25
    resolved = edges[1:] <= end
    assert np.all(np.isfinite(rms[resolved])) and np.all(np.isnan(rms[~resolved]))
    # The band straddling the end is not resolved either.
    assert edges[resolved.sum()] < end < edges[resolved.sum() + 1]
    # A spectrum that starts above 0 Hz does not resolve bands below its first bin's interval.
    later = band_power(frequency[2:], psd[2:, 0], [0.5, 1.0, 1.5])
    assert math.isnan(later[0]) and later[1] == pytest.approx(0.5)


def test_per_axle_columns_equal_the_single_signal():
    rng = np.random.default_rng(5)
    frequency = welch_bins()
    psd = rng.uniform(0.0, 1.0, (frequency.size, 4))
    _, edges, _ = third_octave_bands(0.5, 400.0)
    columns = band_rms(frequency, psd, edges)
    for j in range(4):
        np.testing.assert_array_equal(columns[:, j], band_rms(frequency, psd[:, j], edges))


@pytest.mark.parametrize('frequency, psd, edges', [
    (np.array([0.0]), np.array([1.0]), [0.1, 0.2]),
    (np.array([0.0, 1.0, 3.0]), np.ones(3), [0.1, 0.2]),
    (np.array([-1.0, 0.0, 1.0]), np.ones(3), [0.1, 0.2]),
    (np.arange(4.0), np.ones(3), [0.1, 0.2]),
    (np.arange(4.0), np.ones(4), [0.2, 0.1]),
    (np.arange(4.0), np.ones(4), [0.2]),
])
def test_band_power_refuses_bad_input(frequency, psd, edges):
    with pytest.raises(ValueError):
        band_power(frequency, psd, edges)


def test_band_label_round_trip_and_length():
    _, _, nominal = third_octave_bands(0.5, 400.0)
    label = band_label(nominal)
    assert label == 'third_octave_rms_n@hz:' + ','.join(
        f'{value:g}' for value in NOMINAL_05_TO_400)
    assert label.startswith('third_octave_rms_n@hz:0.5,0.63,0.8,1,1.25,')
    assert label.endswith(',315,400')
    assert len(label) < 255
    np.testing.assert_array_equal(parse_band_label(label), nominal)
    # The exact bands follow from the first and last centres.
    centres, _, again = third_octave_bands(*parse_band_label(label)[[0, -1]])
    np.testing.assert_array_equal(again, nominal)
    # 40 bands still fit; many more do not.
    _, _, forty = third_octave_bands(0.1, 800.0)
    assert forty.size == 40 and len(band_label(forty)) <= MAX_LABEL_CHARS
    _, _, too_many = third_octave_bands(0.001, 20000.0)
    with pytest.raises(ValueError, match='characters'):
        band_label(too_many)


@pytest.mark.parametrize('label', ['', 'psd_n2_per_hz', 'third_octave_rms_n@hz:',
                                   'third_octave_rms_n@hz:1,x', 'third_octave_rms_n@hz:1,-2',
                                   'third_octave_rms_n@hz:1,nan'])
def test_parse_band_label_refuses_other_labels(label):
    with pytest.raises(ValueError, match='label'):
        parse_band_label(label)


def test_band_levels_pack_and_unpack_as_a_message_would():
    _, _, nominal = third_octave_bands(0.5, 400.0)
    rms = np.linspace(1.0, 30.0, 30)
    rms[-1] = math.nan
    dims, data = pack_band_levels(nominal, rms)
    assert dims == [(band_label(nominal), 30, 30)] and len(data) == 30
    message_dims = [SimpleNamespace(label=label, size=size, stride=stride)
                    for label, size, stride in dims]
    centres, values = unpack_band_levels(message_dims, [0.0] + data, data_offset=1)
    np.testing.assert_array_equal(centres, nominal)
    np.testing.assert_array_equal(values, rms)
    with pytest.raises(ValueError):
        pack_band_levels(nominal, rms[:-1])
    with pytest.raises(ValueError):
        unpack_band_levels([(dims[0][0], 29, 29)], data)
    with pytest.raises(ValueError):
        unpack_band_levels(dims, data[:-1])
