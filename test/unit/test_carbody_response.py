"""Carbody accelerations: the outputs' geometry, the two FRF paths, frequency vs time domain."""

import numpy as np
import pytest

from vt_dynamics.analysis.comfort import (mean_comfort_vertical, sperling_index_from_psd,
                                          sperling_index_from_time_series,
                                          weighted_rms_from_psd, weighted_rms_from_time_series)
from vt_dynamics.model.assembly import assemble_coupled
from vt_dynamics.model.carbody import bending_modes
from vt_dynamics.model.carbody_response import (carbody_acceleration_frf,
                                                carbody_acceleration_psd,
                                                carbody_acceleration_rms,
                                                carbody_acceleration_state_space,
                                                carbody_displacement_map,
                                                carbody_point_offsets_m,
                                                predicted_acceleration_spectrum,
                                                simulate_carbody_acceleration)
from vt_dynamics.model.frequency import frequency_grid, ModalForceResponse
from vt_dynamics.model.irregularity import synthesise_ore_profile
from vt_dynamics.model.parameters import VehicleTrackParameters

PARAMS = VehicleTrackParameters()
SPEED_MPS = 250.0 / 3.6
RATE_HZ = 1000.0
#: The carbody made rigid: the first bending mode moves from 8 Hz to 800 Hz.
RIGID = PARAMS.replace(carbody_bending_stiffness_nm2=PARAMS.carbody_bending_stiffness_nm2 * 1e4)


@pytest.fixture(scope='module')
def twenty_km_run():
    """Run 20 km of ORE low at 250 km/h (288 s at 1 kHz), about 2 s of CPU."""
    profile = synthesise_ore_profile(20050.0, seed=1)
    _, acceleration = simulate_carbody_acceleration(PARAMS, profile, SPEED_MPS,
                                                    20000.0 / SPEED_MPS - 1.0, RATE_HZ)
    return acceleration[int(5 * RATE_HZ):]  # the carbody start transient has died out


def test_points_are_the_pivots_and_the_centre():
    assert np.allclose(carbody_point_offsets_m(PARAMS), [9.5, 0.0, -9.5])
    assert np.allclose(carbody_point_offsets_m(PARAMS, [3.0]), [3.0])
    with pytest.raises(ValueError, match='outside the carbody'):
        carbody_point_offsets_m(PARAMS, [14.0])
    with pytest.raises(ValueError, match='not one of'):
        carbody_point_offsets_m(PARAMS, ['roof'])


def test_displacement_map_rows():
    """w(s) = z_c + s theta_c + X_2 T_2 + X_3 T_3; the anti-symmetric mode vanishes mid-body."""
    selection = carbody_displacement_map(PARAMS)
    names = assemble_coupled(PARAMS).dof_names
    symmetric, antisymmetric = bending_modes(PARAMS)
    front = PARAMS.carbody_length_m / 2.0 + PARAMS.carbody_semi_wheelbase_m
    row = dict(zip(names, selection[0]))
    assert row['carbody_bounce'] == 1.0 and row['carbody_pitch'] == 9.5
    assert row['carbody_bending_2'] == pytest.approx(float(symmetric.shape(front)))
    assert row['carbody_bending_3'] == pytest.approx(float(antisymmetric.shape(front)))
    centre = dict(zip(names, selection[1]))
    assert centre['carbody_pitch'] == 0.0 and abs(centre['carbody_bending_3']) < 1e-12
    assert np.all(selection[:, names.index('bogie_1_bounce'):] == 0.0)


@pytest.mark.parametrize('slope', [0.0, 1e-3])
def test_static_rigid_input_moves_the_carbody_rigidly(slope):
    """Under eta_j = e + slope * s_j every spring can stay unstretched: w(s) = e + slope * s."""
    system = assemble_coupled(PARAMS)
    eta = 2e-3 + slope * np.asarray(PARAMS.axle_offsets_m)
    q = np.linalg.solve(system.stiffness, system.input_matrix @ eta)
    expected = 2e-3 + slope * carbody_point_offsets_m(PARAMS)
    assert np.allclose(carbody_displacement_map(PARAMS) @ q, expected, rtol=1e-9, atol=1e-12)


def test_direct_frf_equals_the_state_space_outputs():
    """The per-frequency solve and the (C, D) of the acceleration state space agree."""
    continuous = carbody_acceleration_state_space(PARAMS)
    assert continuous.c.shape == (3, 32) and np.all(continuous.d == 0.0)
    omega, _ = frequency_grid(SPEED_MPS, n_points=400)
    modal = ModalForceResponse.from_state_space(continuous)
    expected = modal.vehicle_response(omega, np.asarray(PARAMS.axle_offsets_m) / SPEED_MPS)
    direct = carbody_acceleration_frf(PARAMS, SPEED_MPS, omega / (2.0 * np.pi))
    assert np.max(np.abs(direct - expected)) < 1e-8 * np.max(np.abs(expected))


def test_rms_integral_converged_and_psd_consistent():
    rms = carbody_acceleration_rms(PARAMS, SPEED_MPS)
    fine = carbody_acceleration_rms(PARAMS, SPEED_MPS, n_points=12000)
    assert np.allclose(rms, fine, rtol=1e-3)
    frequency, psd = predicted_acceleration_spectrum(PARAMS, SPEED_MPS)
    assert np.allclose(np.sqrt(np.trapezoid(psd, frequency, axis=0)), rms, rtol=2e-3)
    outside = carbody_acceleration_psd(PARAMS, SPEED_MPS, [0.1, 30.0])
    assert np.all(outside == 0.0)


@pytest.mark.slow  # a 20 km run: make test runs it, make test-fast skips it
def test_twenty_km_time_domain_reproduces_frequency_domain_rms(twenty_km_run):
    """Measured: +0.2 % (front pivot), +0.4 % (centre), +0.4 % (rear pivot), seed 1."""
    rms = np.sqrt(np.mean(twenty_km_run ** 2, axis=0))
    expected = carbody_acceleration_rms(PARAMS, SPEED_MPS)
    assert np.all(np.abs(rms / expected - 1.0) < 0.02), (rms, expected)


@pytest.mark.slow  # a 20 km run: make test runs it, make test-fast skips it
def test_time_domain_comfort_matches_the_prediction(twenty_km_run):
    """a_wz (filtered in time), Wz (Welch) and N_MV,z (5 s windows) against the PSD values."""
    frequency, psd = predicted_acceleration_spectrum(PARAMS, SPEED_MPS)
    predicted_awz = weighted_rms_from_psd(frequency, psd)
    measured_awz = weighted_rms_from_time_series(twenty_km_run, RATE_HZ, settle_s=5.0)
    assert np.all(np.abs(measured_awz / predicted_awz - 1.0) < 0.02), (measured_awz,
                                                                       predicted_awz)
    centre = twenty_km_run[:, 1]
    predicted_wz = sperling_index_from_psd(frequency, psd[:, 1])
    assert sperling_index_from_time_series(centre, RATE_HZ) == pytest.approx(predicted_wz,
                                                                             abs=0.03)
    # The 95th percentile of 5 s RMS values lies above the overall RMS, by their scatter.
    n_mv = mean_comfort_vertical(centre, RATE_HZ, settle_s=5.0)
    assert 6.0 * predicted_awz[1] < n_mv < 1.3 * 6.0 * predicted_awz[1]


def test_rigid_limit_is_reached():
    assert np.allclose(carbody_acceleration_rms(RIGID, SPEED_MPS),
                       carbody_acceleration_rms(
                           PARAMS.replace(carbody_bending_stiffness_nm2=3.2e11), SPEED_MPS),
                       rtol=2e-3)


def test_bending_doubles_the_weighted_acceleration_at_the_centre():
    """
    Check the measured effect of the 8 Hz bending mode on comfort.

    At 250 km/h, ORE low, 3-100 m: a_wz at the centre 0.101 m/s^2 flexible against
    0.048 m/s^2 rigid (x2.1), Wz 1.87 against 1.72; at the pivots within 6 % and 0.01.
    """
    frequency, flexible = predicted_acceleration_spectrum(PARAMS, SPEED_MPS)
    _, rigid = predicted_acceleration_spectrum(RIGID, SPEED_MPS)
    awz_flexible = weighted_rms_from_psd(frequency, flexible)
    awz_rigid = weighted_rms_from_psd(frequency, rigid)
    assert awz_flexible[1] > 1.8 * awz_rigid[1]
    assert np.all(np.abs(awz_flexible[[0, 2]] / awz_rigid[[0, 2]] - 1.0) < 0.1)
    wz_flexible = sperling_index_from_psd(frequency, flexible)
    wz_rigid = sperling_index_from_psd(frequency, rigid)
    assert wz_flexible[1] > wz_rigid[1] + 0.1
