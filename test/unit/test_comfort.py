"""
Ride-comfort arithmetic against the standards' tabulated values.

Reference values: the ISO 8041-1:2017 Annex B design-goal weighting factors per one-third-octave
band, band number n at the exact centre 10^(n/10) Hz (Table B.1 Wb, Table B.8 Wk; 4 significant
figures), and the Table 1 factors at the 100 rad/s reference frequency, as transcribed in the
reference data of the phonometry project (jmrplens/phonometry,
tests/reference_data/vibration.py). Sperling's harmonic formula is checked against the
independent frequency-weighting form of the same index, ``Wz = 4.42 (B(f) a_rms)^0.3`` with
``B(f) = 0.588 sqrt((1.911 f^2 + (0.25 f^2)^2) / ((1 - 0.2777 f^2)^2 + (1.563 f - 0.0368 f^3)^2))``
(Gangadharan, Experimental and Analytical Ride Comfort Evaluation of a Railway Coach, eqs. 7-8).
"""

import math

import numpy as np
import pytest
from scipy.signal import freqs_zpk

from vt_dynamics.analysis.comfort import (comfort_class, sperling_comfort,
                                          sperling_correction_vertical, sperling_index_from_psd,
                                          sperling_index_from_time_series, sperling_index_harmonic,
                                          weighted_rms_from_psd, weighted_rms_from_time_series,
                                          weighting_response, weighting_zpk)

#: ISO 8041-1:2017 Table B.1, Wb: (band number n, factor).
WB_TABLE = ((-10, 0.02494), (-9, 0.03941), (-8, 0.06198), (-7, 0.09645), (-6, 0.1464),
            (-5, 0.2113), (-4, 0.28), (-3, 0.3347), (-2, 0.3666), (-1, 0.3808), (0, 0.3853),
            (1, 0.3864), (2, 0.3916), (3, 0.4168), (4, 0.496), (5, 0.6653), (6, 0.885),
            (7, 1.026), (8, 1.054), (9, 1.026), (10, 0.9745), (11, 0.9042), (12, 0.8144),
            (13, 0.7088), (14, 0.5973), (15, 0.4906), (16, 0.395), (17, 0.3118),
            (18, 0.2389), (19, 0.1734), (20, 0.1154), (21, 0.06929), (22, 0.03818),
            (23, 0.01999), (24, 0.0102), (25, 0.005154), (26, 0.002591))
#: ISO 8041-1:2017 Table B.8, Wk: (band number n, factor).
WK_TABLE = ((-10, 0.03121), (-9, 0.04931), (-8, 0.07756), (-7, 0.1207), (-6, 0.1832),
            (-5, 0.2644), (-4, 0.3504), (-3, 0.4188), (-2, 0.4588), (-1, 0.4767), (0, 0.4825),
            (1, 0.4846), (2, 0.4935), (3, 0.5308), (4, 0.6335), (5, 0.8071), (6, 0.9648),
            (7, 1.039), (8, 1.054), (9, 1.037), (10, 0.9884), (11, 0.8989), (12, 0.7743),
            (13, 0.6373), (14, 0.5103), (15, 0.4031), (16, 0.316), (17, 0.2451),
            (18, 0.1857), (19, 0.1339), (20, 0.08873), (21, 0.05311), (22, 0.02922),
            (23, 0.01528), (24, 0.007795), (25, 0.003935), (26, 0.001978))
REFERENCE_HZ = 100.0 / (2.0 * math.pi)


@pytest.mark.parametrize('weighting, table', [('Wb', WB_TABLE), ('Wk', WK_TABLE)])
def test_weighting_matches_iso_8041_annex_b(weighting, table):
    """All 37 bands, 0.1 Hz to 400 Hz, within the 4-figure rounding (measured <= 0.05 %)."""
    bands = np.array([n for n, _ in table], dtype=float)
    factors = np.array([value for _, value in table])
    computed = np.abs(weighting_response(10.0 ** (bands / 10.0), weighting))
    assert np.max(np.abs(computed / factors - 1.0)) < 1e-3


@pytest.mark.parametrize('weighting, factor', [('Wb', 0.8126), ('Wd', 0.1261)])
def test_weighting_at_the_reference_frequency(weighting, factor):
    """ISO 8041-1 Table 1 factors at 100 rad/s."""
    assert abs(weighting_response(REFERENCE_HZ, weighting)) == pytest.approx(factor, rel=2e-4)


def test_unknown_weighting_is_refused():
    with pytest.raises(ValueError, match='not one of'):
        weighting_response(1.0, 'Wz')


@pytest.mark.parametrize('weighting', ['Wb', 'Wk', 'Wd'])
def test_zpk_form_is_the_formula(weighting):
    frequency = np.logspace(-1.0, 2.5, 60)
    _, response = freqs_zpk(*weighting_zpk(weighting), 2.0 * np.pi * frequency)
    assert np.allclose(response, weighting_response(frequency, weighting), rtol=1e-10)


@pytest.mark.parametrize('frequency_hz', [0.8, 2.5, 6.31, 16.0])
def test_time_filter_weights_a_sinusoid(frequency_hz):
    """The bilinear-transformed filter at 1 kHz against |Wb| (measured <= 0.05 % here)."""
    time = np.arange(0.0, 40.0, 1e-3)
    signal = 0.3 * np.sin(2.0 * np.pi * frequency_hz * time)
    measured = weighted_rms_from_time_series(signal, 1000.0, settle_s=10.0)
    expected = 0.3 / math.sqrt(2.0) * abs(weighting_response(frequency_hz, 'Wb'))
    assert measured == pytest.approx(expected, rel=2e-3)


def test_weighted_rms_of_a_flat_band():
    """a_w^2 of a flat PSD is its level times the integral of |W|^2: a dense-grid check."""
    frequency = np.linspace(1.0, 20.0, 20001)
    fine = np.linspace(1.0, 20.0, 200001)
    expected = math.sqrt(1e-3 * np.trapezoid(np.abs(weighting_response(fine)) ** 2, fine))
    assert weighted_rms_from_psd(frequency, np.full(frequency.size, 1e-3)) == pytest.approx(
        expected, rel=1e-6)
    two = weighted_rms_from_psd(frequency, np.full((frequency.size, 2), 1e-3))
    assert two.shape == (2,) and np.allclose(two, expected)


def test_sperling_correction_branches():
    assert sperling_correction_vertical(2.0) == pytest.approx(1.3)
    assert sperling_correction_vertical(10.0) == pytest.approx(4.0)
    assert sperling_correction_vertical(25.0) == 1.0
    # Nearly continuous at 5.9 Hz (11.31 against 11.49) and continuous at 20 Hz.
    assert sperling_correction_vertical(20.0) == pytest.approx(1.0)


@pytest.mark.parametrize('frequency_hz', [1.0, 2.0, 4.0, 5.9, 8.0, 10.0, 12.0])
def test_sperling_harmonic_agrees_with_the_weighting_filter_form(frequency_hz):
    """Two published forms of Wz within 3 % over 1-12 Hz (measured <= 2.6 %, at 5.9 Hz)."""
    f = frequency_hz
    b = 0.588 * math.sqrt((1.911 * f ** 2 + (0.25 * f ** 2) ** 2)
                          / ((1.0 - 0.2777 * f ** 2) ** 2 + (1.563 * f - 0.0368 * f ** 3) ** 2))
    peak = 0.4
    filter_form = 4.42 * (b * peak / math.sqrt(2.0)) ** 0.3
    assert sperling_index_harmonic(peak, f) == pytest.approx(filter_form, rel=0.03)


def test_sperling_harmonic_value():
    """0.896 (a^3 F / f)^0.1 with a = 50 cm/s^2 at 4 Hz: F = 5.2."""
    assert sperling_index_harmonic(0.5, 4.0) == pytest.approx(
        0.896 * (50.0 ** 3 * 5.2 / 4.0) ** 0.1)


def test_sperling_of_a_sinusoid_from_its_time_series():
    """One harmonic at a band centre comes back whole through Welch and the bands."""
    time = np.arange(0.0, 120.0, 1e-3)
    signal = 0.5 * np.sin(2.0 * np.pi * 4.25 * time)
    assert sperling_index_from_time_series(signal, 1000.0) == pytest.approx(
        sperling_index_harmonic(0.5, 4.25), rel=2e-3)


def test_sperling_combines_bands_by_the_tenth_power():
    frequency = np.linspace(0.5, 30.0, 5901)
    psd = np.zeros(frequency.size)
    psd[(frequency > 2.05) & (frequency < 2.45)] = 1e-2
    psd[(frequency > 8.05) & (frequency < 8.45)] = 1e-2
    variance = 1e-2 * 0.4
    parts = sperling_index_harmonic(math.sqrt(2.0 * variance), np.array([2.25, 8.25]))
    assert sperling_index_from_psd(frequency, psd) == pytest.approx(
        float(np.sum(parts ** 10) ** 0.1), rel=1e-2)


def test_comfort_scales():
    assert comfort_class(0.6) == 'very comfortable'
    assert comfort_class(1.0) == 'comfortable'
    assert comfort_class(3.9) == 'medium'
    assert comfort_class(4.5) == 'uncomfortable'
    assert comfort_class(5.0) == 'very uncomfortable'
    assert sperling_comfort(0.5) == 'below perception'
    assert sperling_comfort(1.87) == 'just noticeable'
    assert sperling_comfort(2.2) == 'clearly noticeable'
    assert sperling_comfort(4.2).startswith('extremely unpleasant')


@pytest.mark.slow  # a console-script child and two comfort tables (~9 s)
def test_comfort_command_prints_the_predicted_table():
    import subprocess
    import sys
    from pathlib import Path

    from vt_dynamics.model.parameters import VehicleTrackParameters
    from vt_dynamics.studies.predicted_comfort import comfort_table
    completed = subprocess.run(
        [str(Path(sys.executable).parent / 'vt-dynamics'), 'comfort', '--compare-rigid'],
        capture_output=True, text=True, timeout=120)
    assert completed.returncode == 0, completed.stderr
    rows = [line.split() for line in completed.stdout.splitlines()
            if line.startswith(('flexible', 'rigid'))]
    assert len(rows) == 6
    expected = comfort_table(VehicleTrackParameters(), 250.0 / 3.6, 'low')
    for row, (point, rms, weighted, wz, _) in zip(rows[:3], expected):
        assert row[1] == point
        # As printed: 4 decimals for the accelerations, 2 for Wz.
        assert [float(value) for value in row[2:4]] == pytest.approx([rms, weighted], abs=6e-5)
        assert float(row[4]) == pytest.approx(wz, abs=6e-3)
    # The flexible carbody doubles the weighted acceleration at the centre (8 Hz bending).
    assert float(rows[1][3]) > 1.8 * float(rows[4][3])
    bad = subprocess.run([str(Path(sys.executable).parent / 'vt-dynamics'), 'comfort',
                          '--speed-kmh', '-5'], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 1 and bad.stderr.strip().startswith('error: --speed-kmh')
