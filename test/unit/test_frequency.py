"""Frequency-domain study (Section 3-4): sigma_Q, best damping, trends, and the ORE PSD."""

from functools import lru_cache
import math

import numpy as np
import pytest
from scipy.integrate import quad
from vt_dynamics.model.assembly import assemble_decoupled, EXCITATION_MODES
from vt_dynamics.model.frequency import (_DecoupledSetResponse, best_primary_damping,
                                         DampingSearch, frequency_grid, sigma_q, sigma_q_direct,
                                         sigma_q_sweep)
from vt_dynamics.model.ore import (ore_band_variance, ore_psd, ore_psd_temporal, track_level,
                                   TRACK_LEVELS)
from vt_dynamics.model.parameters import VehicleTrackParameters
from vt_dynamics.studies.paper_study import CrossingScan, curve_crossings, PAPER_DAMPING_GRID

TABLE_1 = VehicleTrackParameters()
V250 = 250.0 / 3.6
V300 = 300.0 / 3.6
PAPER_FORCES_250_N = (1553.0, 1740.0, 1664.0, 1860.0)


def kmh(speed_kmh):
    return speed_kmh / 3.6


@lru_cache(maxsize=None)
def best(speed_kmh=250.0, secondary=None, wheelset_mass_kg=None, bogie_wheelbase_m=None,
         carbody_wheelbase_m=None):
    """Best zeta_b for axle 4 (cached: several tests share the minimisations)."""
    params = TABLE_1
    if secondary is not None:
        params = params.with_damping_ratios(secondary=secondary)
    if wheelset_mass_kg is not None:
        params = params.replace(wheelset_mass_kg=wheelset_mass_kg)
    if bogie_wheelbase_m is not None:
        params = params.replace(bogie_semi_wheelbase_m=bogie_wheelbase_m / 2.0)
    if carbody_wheelbase_m is not None:
        params = params.replace(carbody_semi_wheelbase_m=carbody_wheelbase_m / 2.0)
    return best_primary_damping(params, kmh(speed_kmh), axle=4)


#: Every other value of the paper's grid: 0.03, 0.05, ..., 0.39.
TREND_GRID = PAPER_DAMPING_GRID[::2]


def axle4_curve(params, speed_mps=V250):
    return sigma_q_sweep(params, [speed_mps], TREND_GRID)[0, :, 3]


# ---- 1. Table 1 forces ----

def test_table_1_forces_at_250_kmh():
    sigmas = sigma_q(TABLE_1, V250, track=4.032e-7)
    # Measured 1565.4 / 1714.6 / 1639.2 / 1864.7 N.
    for value, paper in zip(sigmas, PAPER_FORCES_250_N):
        assert value == pytest.approx(paper, rel=0.03)
    assert int(np.argmax(sigmas)) == 3
    np.testing.assert_allclose(sigma_q(TABLE_1, V250, track='low'), sigmas, rtol=1e-14)


def test_axle_4_largest_from_180_kmh_and_rms_rises_with_speed():
    from vt_dynamics.model.frequency import ModalForceResponse
    modal = ModalForceResponse.from_parameters(TABLE_1)
    for speed_kmh in range(180, 301, 10):
        sigmas = sigma_q(TABLE_1, kmh(speed_kmh), modal=modal)
        assert int(np.argmax(sigmas)) == 3, speed_kmh
    # Rises with speed at the speeds of Fig. 2, for every axle ...
    fig2 = [sigma_q(TABLE_1, kmh(v), modal=modal) for v in (100.0, 150.0, 200.0, 250.0, 300.0)]
    assert all(np.all(b > a) for a, b in zip(fig2, fig2[1:]))
    # ... and in 10 km/h steps from 120 km/h up. Below, the rear bogie (axles 3, 4) has a dip
    # (measured sigma_Q4 443 N at 80 km/h, 351 N at 110 km/h) from the wheelbase filtering,
    # while axles 1 and 2 rise throughout.
    steps = [sigma_q(TABLE_1, kmh(v), modal=modal) for v in range(100, 301, 10)]
    for speed_kmh, low, high in zip(range(100, 301, 10), steps, steps[1:]):
        assert np.all(high[:2] > low[:2]), speed_kmh
        if speed_kmh >= 120:
            assert np.all(high > low), speed_kmh
    assert steps[1][3] < steps[0][3]  # the dip is real: 351 N at 110 km/h < 372 N at 100 km/h
    # At 100 km/h the leading axle is the largest (the paper says axle 4 at every speed).
    assert int(np.argmax(sigma_q(TABLE_1, kmh(100.0), modal=modal))) == 0


# ---- 2. best primary damping ----

@pytest.mark.parametrize('case, paper', [
    ({'speed_kmh': 250.0}, 0.09),             # measured 0.0752
    ({'speed_kmh': 300.0}, 0.07),             # measured 0.0613
    ({'secondary': 0.1}, 0.10),               # measured 0.0799
    ({'secondary': 0.3}, 0.09),               # measured 0.0649
    ({'wheelset_mass_kg': 1400.0}, 0.11),     # measured 0.0901
    ({'wheelset_mass_kg': 1600.0}, 0.10),     # measured 0.0790
    ({'wheelset_mass_kg': 1800.0}, 0.09),     # measured 0.0708
])
def test_best_damping_within_003_of_the_paper(case, paper):
    found = best(**case).primary_damping_ratio
    assert abs(found - paper) <= 0.03
    # The known offset: a correctly assembled model lands below the paper, never above.
    assert found < paper


def test_best_damping_trends():
    assert best(speed_kmh=300.0).primary_damping_ratio < best(
        speed_kmh=250.0).primary_damping_ratio
    masses = [best(wheelset_mass_kg=m).primary_damping_ratio for m in (1400.0, 1600.0, 1800.0)]
    assert masses[0] > masses[1] > masses[2]
    secondary = [best(secondary=z).primary_damping_ratio for z in (0.1, 0.2, 0.3)]
    assert secondary[0] > secondary[1] > secondary[2]
    carbody = [best(carbody_wheelbase_m=w).primary_damping_ratio for w in (17.0, 19.0, 21.0)]
    assert max(carbody) - min(carbody) < 0.01  # measured 0.0766 / 0.0752 / 0.0790


# ---- 3. parameter trends at every zeta_b of a grid ----

def test_secondary_damping_axle_mass_and_carbody_wheelbase_trends():
    by_secondary = [axle4_curve(TABLE_1.with_damping_ratios(secondary=z)) for z in (0.1, 0.2, 0.3)]
    assert np.all(by_secondary[1] < by_secondary[0]) and np.all(by_secondary[2] < by_secondary[1])
    by_mass = [axle4_curve(TABLE_1.replace(wheelset_mass_kg=m)) for m in (1400.0, 1600.0, 1800.0)]
    assert np.all(by_mass[1] > by_mass[0]) and np.all(by_mass[2] > by_mass[1])
    by_wheelbase = [axle4_curve(TABLE_1.replace(carbody_semi_wheelbase_m=w / 2.0))
                    for w in (17.0, 19.0, 21.0)]
    assert np.all(by_wheelbase[1] < by_wheelbase[0])
    assert np.all(by_wheelbase[2] < by_wheelbase[1])
    # Fig. 6: the minima fall 17 -> 21 m (paper: by 61 N; measured 1824 - 1748 = 76 N).
    drop = best(carbody_wheelbase_m=17.0).sigma_n - best(carbody_wheelbase_m=21.0).sigma_n
    assert 0.0 < drop < 120.0


def test_bogie_wheelbase_minima_and_crossings():
    # Paper: Delta Q_4 min = 1760 N (2a_b = 2.3 m) and 1802 N (2.56 m); measured 1756 / 1794 N.
    assert best(bogie_wheelbase_m=2.3).sigma_n == pytest.approx(1760.0, rel=0.03)
    assert best(bogie_wheelbase_m=2.56).sigma_n == pytest.approx(1802.0, rel=0.03)
    # A shorter bogie raises the best damping (paper 0.09 -> 0.11; measured 0.075 -> 0.083).
    assert best(bogie_wheelbase_m=2.3).primary_damping_ratio > best(
        bogie_wheelbase_m=2.56).primary_damping_ratio
    # The shorter bogie is better below a crossing (paper 0.38), the longer one worse below
    # another (paper 0.26); measured 0.338 and 0.230.
    short = TABLE_1.replace(bogie_semi_wheelbase_m=1.15)
    long_ = TABLE_1.replace(bogie_semi_wheelbase_m=1.4)
    scan = CrossingScan((0.15, 0.55), 5)
    (short_cross,) = curve_crossings(short, TABLE_1, V250, scan=scan)
    (long_cross,) = curve_crossings(long_, TABLE_1, V250, scan=scan)
    assert abs(short_cross - 0.38) < 0.06 and abs(long_cross - 0.26) < 0.06
    below = 0.5 * short_cross
    assert sigma_q(short.with_damping_ratios(primary=below), V250)[3] < sigma_q(
        TABLE_1.with_damping_ratios(primary=below), V250)[3]
    below = 0.5 * long_cross
    assert sigma_q(long_.with_damping_ratios(primary=below), V250)[3] > sigma_q(
        TABLE_1.with_damping_ratios(primary=below), V250)[3]


# ---- 4. numerics: fast path, integration grid, minimiser ----

@pytest.mark.parametrize('params, speed_kmh', [
    (TABLE_1, 250.0),
    (TABLE_1.with_damping_ratios(primary=0.05), 120.0),
    (TABLE_1.replace(wheelset_mass_kg=1400.0, carbody_semi_wheelbase_m=10.5), 300.0),
])
def test_modal_sigma_equals_direct_solve(params, speed_kmh):
    fast = sigma_q(params, kmh(speed_kmh), n_points=800)
    direct = sigma_q_direct(params, kmh(speed_kmh), n_points=800)
    np.testing.assert_allclose(fast, direct, rtol=1e-8, atol=0)
    sweep = sigma_q_sweep(params, [kmh(speed_kmh)], [params.primary_damping_ratio],
                          n_points=800)[0, 0]
    # The sweep runs on the decoupled sets: an independent path, held to the same 1e-8.
    np.testing.assert_allclose(sweep, direct, rtol=1e-8, atol=0)


@pytest.mark.parametrize('primary, expect_pairs', [(0.03, True), (0.4, True), (1.0, False)])
def test_decoupled_pair_form_equals_the_modal_sum(primary, expect_pairs):
    # The sweep sums each conjugate pole pair as one real second-order term; a set with a real
    # (over-damped, zeta_b = 1) pole must fall back to the plain modal sum.
    params = TABLE_1.with_damping_ratios(primary=primary)
    sets = assemble_decoupled(params)
    omega = np.concatenate([frequency_grid(kmh(v), n_points=500)[0] for v in (100.0, 300.0)])
    phases = np.exp(1j * omega[:, None] * np.asarray(params.axle_offsets_m)[None, :] / kmh(200))
    for system, rows in ((sets.symmetric, [0, 1]), (sets.antisymmetric, [2, 3])):
        pairs = _DecoupledSetResponse(system, rows)
        modal = _DecoupledSetResponse(system, rows, pair_form=False)
        assert pairs.pair_form is expect_pairs and modal.pair_form is False
        excitation = phases @ EXCITATION_MODES[rows].T
        reference = modal.response(omega, excitation)
        np.testing.assert_allclose(pairs.response(omega, excitation), reference,
                                   rtol=0, atol=1e-12 * np.max(np.abs(reference)))


@pytest.mark.parametrize('speed_kmh', [100.0, 200.0, 250.0, 300.0])
@pytest.mark.parametrize('ratio', [0.03, 0.22])
def test_integration_grid_convergence(speed_kmh, ratio):
    params = TABLE_1.with_damping_ratios(primary=ratio)
    coarse = sigma_q(params, kmh(speed_kmh), n_points=3000)
    fine = sigma_q(params, kmh(speed_kmh), n_points=12000)
    np.testing.assert_allclose(coarse, fine, rtol=1e-3)


def test_frequency_grid_integrates_exactly_enough():
    omega, weights = frequency_grid(V250, n_points=3000)
    assert omega[0] == pytest.approx(2 * math.pi * V250 / 100.0)
    assert omega[-1] == pytest.approx(2 * math.pi * V250 / 3.0)
    # The irregularity variance itself from the grid equals the closed form.
    variance = np.sum(weights * ore_psd_temporal(omega, V250)) / math.pi
    assert variance == pytest.approx(ore_band_variance('low'), rel=1e-5)
    for bad in ({'speed_mps': 0.0}, {'speed_mps': V250, 'n_points': 3},
                {'speed_mps': V250, 'wavelength_band_m': (100.0, 3.0)}):
        with pytest.raises(ValueError):
            frequency_grid(**bad)


@pytest.mark.parametrize('speed_kmh', [250.0, 300.0])
def test_best_damping_is_a_true_minimum(speed_kmh):
    found = best(speed_kmh=speed_kmh)
    ratio = found.primary_damping_ratio
    for neighbour in (ratio - 0.005, ratio + 0.005):
        value = sigma_q(TABLE_1.with_damping_ratios(primary=neighbour), kmh(speed_kmh))[3]
        assert value >= found.sigma_n
    assert found.axle == 4 and found.sigma_all_n[3] == found.sigma_n
    assert found.sigma_n == pytest.approx(
        sigma_q(TABLE_1.with_damping_ratios(primary=ratio), kmh(speed_kmh))[3], rel=1e-12)


def test_best_damping_of_the_worst_axle_and_bad_arguments():
    worst = best_primary_damping(TABLE_1, V250, axle=None, n_points=1000,
                                 search=DampingSearch(tolerance=1e-3))
    assert worst.sigma_n == max(worst.sigma_all_n)
    with pytest.raises(ValueError, match='axle'):
        best_primary_damping(TABLE_1, V250, axle=5)
    with pytest.raises(ValueError, match='bounds'):
        best_primary_damping(TABLE_1, V250, search=DampingSearch(bounds=(0.3, 0.1)))


# ---- 5. ORE PSD (36)-(38) ----

def test_ore_psd_eq36_written_out():
    a_level, omega_c, omega_r = 4.032e-7, 0.8246, 0.0206
    for wavenumber in (0.01, 0.0628, 0.5, 2.0944, 10.0):
        by_hand = a_level * omega_c ** 2 / ((wavenumber ** 2 + omega_r ** 2)
                                            * (wavenumber ** 2 + omega_c ** 2))
        assert ore_psd(wavenumber, 'low') == pytest.approx(by_hand, rel=1e-13)
        scaled = by_hand * 1.080e-6 / 4.032e-7
        assert ore_psd(wavenumber, 'high') == pytest.approx(scaled, rel=1e-13)
    assert ore_psd(np.array([[0.1, 0.2]])).shape == (1, 2)


def test_ore_psd_temporal_eq38_closed_form():
    a_level, omega_c, omega_r = 1.080e-6, 0.8246, 0.0206
    for speed in (10.0, V250, V300):
        for omega in (0.5, 6.0, 60.0, 140.0):
            eq38 = a_level * omega_c ** 2 * speed ** 3 / (
                (omega ** 2 + (speed * omega_c) ** 2) * (omega ** 2 + (speed * omega_r) ** 2))
            assert ore_psd_temporal(omega, speed, 'high') == pytest.approx(eq38, rel=1e-13)
    with pytest.raises(ValueError, match='speed'):
        ore_psd_temporal(1.0, 0.0)


def test_ore_band_variance_closed_form_and_1_32_mm():
    for track in ('low', 'high', 2e-7):
        numeric, _ = quad(lambda w: ore_psd(w, track), 2 * math.pi / 100.0, 2 * math.pi / 3.0,
                          epsabs=0, epsrel=1e-13, limit=200)
        assert ore_band_variance(track) == pytest.approx(numeric / math.pi, rel=1e-10)
    assert 1e3 * math.sqrt(ore_band_variance('low')) == pytest.approx(1.32, abs=0.005)
    assert ore_band_variance('high') == pytest.approx(
        ore_band_variance('low') * 1.080e-6 / 4.032e-7, rel=1e-13)


@pytest.mark.parametrize('bad', ['medium', 'LOW', '', 0.0, -1e-7, math.nan, math.inf])
def test_bad_track_levels_raise(bad):
    with pytest.raises(ValueError) as info:
        track_level(bad)
    assert repr(bad) in str(info.value)
    with pytest.raises(ValueError):
        ore_psd(1.0, bad)


def test_bad_wavelength_bands_raise():
    for band in ((3.0, 3.0), (100.0, 3.0), (0.0, 100.0), (-3.0, 100.0)):
        with pytest.raises(ValueError, match='wavelength band'):
            ore_band_variance('low', band)
    assert set(TRACK_LEVELS) == {'low', 'high'}
