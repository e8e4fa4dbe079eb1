"""Irregularity synthesis, cosine dip, profile CSV I/O and the speed schedule."""

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.signal import welch

from vt_dynamics.model.irregularity import cosine_dip
from vt_dynamics.model.irregularity import ProfileError
from vt_dynamics.model.irregularity import read_profile_csv
from vt_dynamics.model.irregularity import SpeedSchedule
from vt_dynamics.model.irregularity import synthesise_ore_profile
from vt_dynamics.model.irregularity import write_profile_csv
from vt_dynamics.model.ore import ore_band_variance
from vt_dynamics.model.ore import ore_psd


@pytest.fixture(scope='module')
def long_low_profile():
    return synthesise_ore_profile(20000.0, track='low', seed=11)


def test_sigma_of_20_km_low_profile_is_1_32_mm(long_low_profile):
    _, z = long_low_profile.sample_uniform(0.25, 20000.0)
    sigma = float(np.std(z))
    closed_form = math.sqrt(ore_band_variance('low', (3.0, 100.0)))
    assert sigma == pytest.approx(closed_form, rel=5e-3)
    assert sigma == pytest.approx(1.32e-3, rel=5e-3)


def test_exact_variance_identity(long_low_profile):
    profile = long_low_profile
    assert profile.variance_m2 == pytest.approx(
        math.fsum(profile.amplitudes_m ** 2 / 2.0), rel=1e-15)
    assert profile.variance_m2 == pytest.approx(ore_band_variance('low'), rel=1e-9)
    # Over one full period the sampled variance is the exact one (orthogonal components).
    _, z = profile.sample_uniform(0.5, profile.period_m)
    assert np.mean(z ** 2) == pytest.approx(profile.variance_m2, rel=1e-9)
    high = synthesise_ore_profile(3000.0, track='high', wavelength_band_m=(5.0, 50.0))
    assert high.variance_m2 == pytest.approx(ore_band_variance('high', (5.0, 50.0)), rel=1e-9)


def test_components_stay_inside_the_band(long_low_profile):
    wavelength = 2.0 * math.pi / long_low_profile.wavenumbers_rad_per_m
    assert wavelength.min() >= 3.0 and wavelength.max() <= 100.0
    step = 2.0 * math.pi / long_low_profile.period_m
    assert np.allclose(np.diff(long_low_profile.wavenumbers_rad_per_m), step, rtol=1e-9)


def test_amplitudes_follow_the_psd_inside_the_band(long_low_profile):
    profile = long_low_profile
    step = 2.0 * math.pi / profile.period_m
    expected = np.sqrt(2.0 * ore_psd(profile.wavenumbers_rad_per_m) * step / math.pi)
    assert np.allclose(profile.amplitudes_m[1:-1], expected[1:-1], rtol=1e-6)


def test_welch_psd_matches_ore_36(long_low_profile):
    spacing_m = 0.25
    _, z = long_low_profile.sample_uniform(spacing_m, 20000.0)
    # One-sided Welch PSD P(f) [m^2/(cycle/m)] with sigma^2 = integral P df, against the
    # paper's sigma^2 = (1/pi) integral_0^inf S dOmega: P(f) = 2 S(2 pi f).
    f, psd = welch(z, fs=1.0 / spacing_m, window='hann', nperseg=1024)
    for wavelength_m in (50.0, 20.0, 10.0, 5.0, 4.0):
        # Averaging over +-10 % of the wavenumber smooths the scatter that the random
        # phases leave in a single Welch estimate (measured below 5 % for several seeds).
        band = (f > 0.9 / wavelength_m) & (f < 1.1 / wavelength_m)
        expected = np.mean(2.0 * ore_psd(2.0 * math.pi * f[band], 'low'))
        assert np.mean(psd[band]) == pytest.approx(expected, rel=0.08), wavelength_m


def test_same_seed_same_profile_other_seed_other_profile():
    first = synthesise_ore_profile(2000.0, seed=4)
    again = synthesise_ore_profile(2000.0, seed=4)
    other = synthesise_ore_profile(2000.0, seed=5)
    x = np.linspace(0.0, 2000.0, 301)
    assert np.array_equal(first.evaluate(x), again.evaluate(x))
    assert np.array_equal(first.phases_rad, again.phases_rad)
    assert not np.allclose(first.evaluate(x), other.evaluate(x))


@pytest.mark.parametrize('spacing_m', [0.1, 0.07, 0.5, 1.3])
def test_uniform_fast_path_equals_exact_evaluation(spacing_m):
    profile = synthesise_ore_profile(500.0, track='high', seed=3)
    chainage, z = profile.sample_uniform(spacing_m, 1300.0, start_m=-12.3)
    assert chainage[0] == -12.3
    assert np.allclose(np.diff(chainage), spacing_m, rtol=1e-9)
    assert chainage.size == math.ceil(1300.0 / spacing_m)
    exact = profile.evaluate(chainage)
    assert np.max(np.abs(z - exact)) <= 1e-12 * np.max(np.abs(exact))
    # The direct cosine sum (used for short requests) agrees with Horner's rule.
    few = profile.evaluate(chainage[:40])
    assert np.max(np.abs(few - exact[:40])) <= 1e-12 * np.max(np.abs(exact))


def test_profile_is_periodic_and_shape_preserving():
    profile = synthesise_ore_profile(400.0, seed=1)
    x = np.linspace(0.0, 50.0, 12).reshape(3, 4)
    assert profile.evaluate(x).shape == (3, 4)
    assert np.allclose(profile.evaluate(x + 400.0), profile.evaluate(x), atol=1e-15)


@pytest.mark.parametrize('kwargs, field', [
    ({'length_m': -1.0}, 'length_m'),
    ({'length_m': 100.0, 'period_m': 50.0}, 'period_m'),
    ({'length_m': 100.0, 'wavelength_band_m': (10.0, 3.0)}, 'wavelength_band_m'),
    ({'length_m': 100.0, 'track': 'medium'}, 'medium'),
    ({'length_m': 2.0}, 'period'),
])
def test_synthesis_rejects_bad_arguments(kwargs, field):
    with pytest.raises(ValueError, match=field):
        synthesise_ore_profile(**kwargs)


def test_cosine_dip_shape_depth_length_and_c1_ends():
    centre, length, depth = 100.0, 8.0, 0.004
    x = np.linspace(90.0, 110.0, 20001)
    z = cosine_dip(x, centre, length, depth)
    assert z.min() == pytest.approx(-depth, rel=1e-12)
    assert x[np.argmin(z)] == pytest.approx(centre, abs=1e-9)
    assert np.all(z <= 0.0)
    assert np.all(z[np.abs(x - centre) > length / 2] == 0.0)
    assert np.count_nonzero(z) == pytest.approx(length / (x[1] - x[0]), abs=2)
    # Continuous value and slope at the ends: both vanish approaching them from inside.
    eps = 1e-6
    for end in (centre - length / 2, centre + length / 2):
        inside = end + (eps if end < centre else -eps)
        assert abs(cosine_dip(inside, centre, length, depth)) < 1e-12
        slope = (cosine_dip(inside + 1e-7, centre, length, depth)
                 - cosine_dip(inside - 1e-7, centre, length, depth)) / 2e-7
        assert abs(slope) < 1e-8
    # Mid-slope value: a quarter of the length from the start the dip is half deep.
    assert cosine_dip(centre - length / 4, centre, length, depth) == pytest.approx(-depth / 2)


@pytest.mark.parametrize('args, field', [
    ((0.0, 0.0, 4.0), 'length_m'),
    ((0.0, 2.0, -1e-3), 'depth_m'),
    ((math.nan, 2.0, 1e-3), 'centre_m'),
])
def test_cosine_dip_rejects_bad_arguments(args, field):
    with pytest.raises(ValueError, match=field):
        cosine_dip(np.zeros(3), *args)


def test_profile_csv_round_trip(tmp_path):
    path = tmp_path / 'profile.csv'
    profile = synthesise_ore_profile(200.0, seed=2)
    chainage, z = profile.sample_uniform(0.1, 200.0, start_m=1.0)
    write_profile_csv(path, chainage, z)
    read_chainage, read_z = read_profile_csv(path)
    assert np.array_equal(read_chainage, chainage) and np.array_equal(read_z, z)
    assert path.read_text().splitlines()[0] == 'chainage_m,z_m'
    assert [p.name for p in tmp_path.iterdir()] == ['profile.csv']


def test_profile_csv_without_header(tmp_path):
    path = tmp_path / 'plain.csv'
    path.write_text('0.0, 0.001\n1.0,-0.002\n\n2.5,0\n')
    chainage, z = read_profile_csv(path)
    assert chainage.tolist() == [0.0, 1.0, 2.5]
    assert z.tolist() == [0.001, -0.002, 0.0]


@pytest.mark.parametrize('text, expected', [
    ('chainage_m,z_m\n0,0\n1,abc\n', ':3: non-numeric'),
    ('0,0\n1,nan\n', ':2: non-finite'),
    ('0,0\ninf,0\n', ':2: non-finite'),
    ('chainage_m,z_m\n0,0\n', 'at least 2 rows'),
    ('0,0\n1,0\n1,0\n', ':3: chainage 1.0 m does not increase'),
    ('0,0\n2,0\n1,0\n', ':3: chainage'),
    ('0,0\n1,0,5\n', ':2: expected 2 comma-separated columns'),
    ('0\n1\n', ':1: expected 2'),
])
def test_bad_profile_csv_is_reported_with_file_and_line(tmp_path, text, expected):
    path = tmp_path / 'bad.csv'
    path.write_text(text)
    with pytest.raises(ProfileError, match=expected) as info:
        read_profile_csv(path)
    assert str(path) in str(info.value)


def test_write_profile_csv_rejects_bad_data_and_leaves_no_file(tmp_path):
    path = tmp_path / 'out.csv'
    with pytest.raises(ProfileError, match='strictly increasing'):
        write_profile_csv(path, [0.0, 0.0], [1.0, 2.0])
    with pytest.raises(ProfileError, match='finite'):
        write_profile_csv(path, [0.0, 1.0], [1.0, math.inf])
    assert list(tmp_path.iterdir()) == []


def test_constant_speed_schedule():
    schedule = SpeedSchedule(40.0, start_chainage_m=100.0)
    x = np.array([0.0, 100.0, 500.0])
    assert np.allclose(schedule.time_at(x), (x - 100.0) / 40.0, rtol=0, atol=1e-12)
    assert np.allclose(schedule.speed_at(x), 40.0)
    assert np.allclose(schedule.chainage_at([-2.5, 0.0, 10.0]), [0.0, 100.0, 500.0])


def test_piecewise_linear_schedule_time_against_numeric_integration():
    points = [(0.0, 20.0), (500.0, 50.0), (800.0, 50.0), (1200.0, 30.0)]
    schedule = SpeedSchedule(points)
    for x in (-100.0, 0.0, 250.0, 500.0, 650.0, 800.0, 1000.0, 1200.0, 1500.0):
        reference, _ = quad(lambda s: 1.0 / schedule.speed_at(s), 0.0, x,
                            points=[500.0, 800.0, 1200.0], limit=200, epsabs=1e-13,
                            epsrel=1e-13)
        assert float(schedule.time_at(x)) == pytest.approx(reference, rel=1e-10, abs=1e-12)
    x = np.linspace(-50.0, 1600.0, 1001)
    t = schedule.time_at(x)
    assert np.all(np.diff(t) > 0.0)
    assert np.allclose(schedule.chainage_at(t), x, rtol=0, atol=1e-9)
    assert schedule.speed_at(250.0) == pytest.approx(35.0)
    assert schedule.speed_at(2000.0) == pytest.approx(30.0)


def test_nearly_equal_speeds_do_not_lose_accuracy():
    schedule = SpeedSchedule([(0.0, 30.0), (1000.0, 30.0 * (1 + 1e-12))])
    assert float(schedule.time_at(1000.0)) == pytest.approx(1000.0 / 30.0, rel=1e-11)


@pytest.mark.parametrize('speed, field', [
    (0.0, 'speed_mps'),
    (-3.0, 'speed_mps'),
    ([(0.0, 10.0), (0.0, 20.0)], 'strictly increasing'),
    ([(0.0, 10.0), (5.0, math.inf)], 'speed_mps'),
    ([], 'empty'),
    ([(1.0, 2.0, 3.0)], 'pairs'),
])
def test_speed_schedule_rejects_bad_points(speed, field):
    with pytest.raises(ValueError, match=field):
        SpeedSchedule(speed)
