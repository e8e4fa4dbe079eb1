"""Model core: decoupled vs coupled form, carbody modes, statics, state space, natural modes."""

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import linear_sum_assignment
import scipy.signal
from vt_dynamics.model.assembly import assemble_coupled, assemble_decoupled, dof_names
from vt_dynamics.model.carbody import bending_modes, free_free_root
from vt_dynamics.model.frequency import ModalForceResponse
from vt_dynamics.model.modes import (dof_groups, mirror_map, modal_analysis, natural_modes,
                                     symmetry_share)
from vt_dynamics.model.parameters import VehicleTrackParameters
from vt_dynamics.model.state_space import (continuous_frequency_response, continuous_state_space,
                                           discrete_frequency_response, discretise_bilinear,
                                           StateSpace)

TABLE_1 = VehicleTrackParameters()


def eigenvalues(system):
    return np.linalg.eigvals(continuous_state_space(system=system).a)


def matched_relative_error(values, reference):
    """Largest |a - b| / |b| over the best one-to-one pairing of two spectra."""
    cost = np.abs(values[:, None] - reference[None, :])
    rows, cols = linear_sum_assignment(cost)
    return float(np.max(cost[rows, cols] / np.abs(reference[cols])))


def second_order_forces(system, omega, axle_input):
    """Delta Q [N] for a complex axle input [m], by a direct solve of the second-order form."""
    dynamic = system.stiffness - omega ** 2 * system.mass + 1j * omega * system.damping
    q = np.linalg.solve(dynamic, system.input_matrix @ axle_input)
    return system.force_matrix @ q + system.force_feedthrough @ axle_input


def decoupled_forces(decoupled, omega, axle_input, k_h):
    total = sum(second_order_forces(part, omega, axle_input)
                for part in (decoupled.symmetric, decoupled.antisymmetric))
    return total - k_h * axle_input


# ---- decoupled (14)-(29), corrected, against the coupled 16-DOF set ----

def test_decoupled_eigenvalues_equal_coupled():
    coupled = eigenvalues(assemble_coupled(TABLE_1))
    decoupled = assemble_decoupled(TABLE_1)
    union = np.concatenate([eigenvalues(decoupled.symmetric),
                            eigenvalues(decoupled.antisymmetric)])
    assert union.size == coupled.size == 32
    assert matched_relative_error(union, coupled) < 1e-8


@pytest.mark.parametrize('params', [
    TABLE_1,
    TABLE_1.replace(wheelset_mass_kg=1400.0, bogie_semi_wheelbase_m=1.4,
                    carbody_semi_wheelbase_m=8.5).with_damping_ratios(primary=0.07,
                                                                      secondary=0.3),
])
def test_decoupled_force_frf_equals_coupled(params):
    coupled = assemble_coupled(params)
    decoupled = assemble_decoupled(params)
    rng = np.random.default_rng(7)
    worst = 0.0
    for omega in 2.0 * np.pi * np.logspace(-1, 3, 60):
        axle_input = rng.normal(size=4) + 1j * rng.normal(size=4)
        reference = second_order_forces(coupled, omega, axle_input)
        candidate = decoupled_forces(decoupled, omega, axle_input, params.k_h)
        worst = max(worst, np.linalg.norm(candidate - reference) / np.linalg.norm(reference))
    assert worst < 1e-8


def _with_literal_typo(decoupled, params, typo):
    """Re-insert one printed typo of (16), (24) or (25) into the corrected decoupled sets."""
    sym, anti = decoupled.symmetric, decoupled.antisymmetric
    modes = bending_modes(params)
    pivot = params.carbody_length_m / 2.0 + params.carbody_semi_wheelbase_m
    a_c = params.carbody_semi_wheelbase_m
    if typo in ('16', '24'):
        part = sym if typo == '16' else anti
        lever = 1.0 if typo == '16' else a_c
        eps = float(modes[0 if typo == '16' else 1].shape(pivot))
        row, extra = 2, np.array([1.0, -lever, -eps])
        k_extra, c_extra = 2.0 * params.k_zc, 2.0 * params.c_zc  # 4k_zc printed, 2k_zc right
    else:
        part = anti
        lam = float(modes[1].slope(pivot))
        row, extra = 3, np.array([1.0, -1.0, -lam])
        k_extra, c_extra = 2.0 * params.k_thc, 2.0 * params.c_thc  # 4k_thc printed
    stiffness, damping = part.stiffness.copy(), part.damping.copy()
    columns = [row, 0, 1]
    stiffness[row, columns] += k_extra * extra
    damping[row, columns] += c_extra * extra
    broken = type(part)(part.mass, damping, stiffness, part.input_matrix, part.force_matrix,
                        part.force_feedthrough, part.dof_names)
    if part is sym:
        return type(decoupled)(broken, anti)
    return type(decoupled)(sym, broken)


@pytest.mark.parametrize('typo', ['16', '24', '25'])
def test_literal_printed_typos_break_agreement(typo):
    coupled = assemble_coupled(TABLE_1)
    broken = _with_literal_typo(assemble_decoupled(TABLE_1), TABLE_1, typo)
    union = np.concatenate([eigenvalues(broken.symmetric), eigenvalues(broken.antisymmetric)])
    assert matched_relative_error(union, eigenvalues(coupled)) > 1e-3
    rng = np.random.default_rng(3)
    worst = 0.0
    for omega in 2.0 * np.pi * np.logspace(-0.3, 1.3, 20):  # 0.5-20 Hz
        axle_input = rng.normal(size=4) + 1j * rng.normal(size=4)
        reference = second_order_forces(coupled, omega, axle_input)
        candidate = decoupled_forces(broken, omega, axle_input, TABLE_1.k_h)
        worst = max(worst, np.linalg.norm(candidate - reference) / np.linalg.norm(reference))
    assert worst > 1e-3


# ---- carbody free-free modes ----

def test_free_free_roots():
    assert free_free_root(1) == pytest.approx(4.7300407, abs=5e-8)
    assert free_free_root(2) == pytest.approx(7.8532046, abs=5e-8)
    for k in range(1, 6):
        x = free_free_root(k)
        assert math.cos(x) * math.cosh(x) == pytest.approx(1.0, abs=1e-9 * math.cosh(x))
    with pytest.raises(ValueError, match='mode_index'):
        free_free_root(0)


def test_bending_modes_eq11_and_modal_mass():
    params = TABLE_1.replace(carbody_bending_modes=3)
    length = params.carbody_length_m
    mass_per_length = params.carbody_mass_kg / length
    for k, mode in enumerate(bending_modes(params), start=1):
        # (11): beta^2 = omega sqrt(m / EI), so f = (beta L)^2 / (2 pi L^2) sqrt(EI / m).
        expected_hz = free_free_root(k) ** 2 / (2.0 * math.pi * length ** 2) * math.sqrt(
            params.carbody_bending_stiffness_nm2 / mass_per_length)
        assert mode.natural_frequency_hz == pytest.approx(expected_hz, rel=1e-9)
        integral, _ = quad(lambda x: float(mode.shape(x)) ** 2, 0.0, length, epsabs=0,
                           epsrel=1e-12, limit=200)
        assert mode.modal_mass_kg == pytest.approx(mass_per_length * integral, rel=1e-9)
        curvature, _ = quad(lambda x: float(mode.curvature(x)) ** 2, 0.0, length, epsabs=0,
                            epsrel=1e-12, limit=200)
        assert mode.modal_stiffness_n_per_m == pytest.approx(
            params.carbody_bending_stiffness_nm2 * curvature, rel=1e-9)
        assert mode.modal_damping_ns_per_m == pytest.approx(
            2.0 * 0.015 * math.sqrt(mode.modal_mass_kg * mode.modal_stiffness_n_per_m))
        # Orthogonality to the rigid modes (bounce and pitch about the centre).
        scale, _ = quad(lambda x: abs(float(mode.shape(x))), 0.0, length, limit=200)
        bounce, _ = quad(lambda x: float(mode.shape(x)), 0.0, length, limit=200)
        pitch, _ = quad(lambda x: (x - length / 2.0) * float(mode.shape(x)), 0.0, length,
                        limit=200)
        assert abs(bounce) < 1e-9 * scale
        assert abs(pitch) < 1e-9 * scale * length
        # First bending even about the centre, second odd, third even.
        x = np.linspace(0.0, length, 9)
        sign = 1.0 if mode.symmetric else -1.0
        assert mode.symmetric == (k % 2 == 1)
        np.testing.assert_allclose(mode.shape(length - x), sign * mode.shape(x),
                                   atol=1e-9 * np.max(np.abs(mode.shape(x))))
    first, second = bending_modes(TABLE_1)
    assert 7.5 < first.natural_frequency_hz < 10.0
    assert second.natural_frequency_hz > first.natural_frequency_hz


# ---- statics and single-DOF closed forms ----

def test_uniform_static_irregularity_gives_no_force():
    # The whole vehicle follows a constant eta under all four axles: no spring changes length.
    system = assemble_coupled(TABLE_1)
    modal = ModalForceResponse.from_parameters(TABLE_1)
    ones = np.ones(4)
    for omega in (1e-6, 1e-4):
        forces = second_order_forces(system, omega, ones)
        assert np.max(np.abs(forces)) < 1e-6 * TABLE_1.k_h
        modal_forces = modal.response([omega])[0] @ ones
        assert np.max(np.abs(modal_forces)) < 1e-6 * TABLE_1.k_h
    static = np.linalg.solve(system.stiffness, system.input_matrix @ ones)
    assert np.abs(system.force_matrix @ static - TABLE_1.k_h * ones).max() < 1e-6 * TABLE_1.k_h
    # A step under axle 1 alone does load the wheels statically (so the check above can fail),
    # but the vehicle as a free body stays in equilibrium: the force changes sum to zero and
    # so do their moments about the carbody centre.
    single = np.linalg.solve(system.stiffness, system.input_matrix @ np.array([1.0, 0, 0, 0]))
    forces = system.force_matrix @ single + system.force_feedthrough @ np.array([1.0, 0, 0, 0])
    assert abs(forces[0]) > 1e4
    assert abs(np.sum(forces)) < 1e-9 * np.max(np.abs(forces))
    offsets = np.asarray(TABLE_1.axle_offsets_m)
    assert abs(offsets @ forces) < 1e-9 * np.max(np.abs(forces * offsets))


def test_wheelset_and_track_modes_against_two_mass_closed_form():
    params = TABLE_1
    # Wheelset on the primary and the contact spring, track mass on contact and foundation.
    m = np.diag([params.wheelset_mass_kg, params.track_mass_kg])
    k_h, k_p, k_r = 2.0 * params.k_h, 2.0 * params.k_zb, 2.0 * params.k_zr
    k = np.array([[k_p + k_h, -k_h], [-k_h, k_h + k_r]])
    closed_hz = np.sqrt(np.sort(np.linalg.eigvals(np.linalg.solve(m, k)).real)) / (2 * math.pi)
    modes = natural_modes(params)
    wheelset = [mode.frequency_hz for mode in modes if mode.label == 'wheelset-on-track']
    track = [mode.frequency_hz for mode in modes if mode.label == 'track-on-contact']
    assert len(wheelset) == len(track) == 4
    assert 46.0 < min(wheelset) and max(wheelset) < 48.0
    for value in wheelset:
        assert value == pytest.approx(closed_hz[0], rel=0.01)
    for value in track:
        assert value == pytest.approx(closed_hz[1], rel=0.01)
    assert 690.0 < min(track) and max(track) < 710.0


# ---- state space ----

def test_continuous_frequency_response_equals_second_order_solve():
    system = assemble_coupled(TABLE_1)
    continuous = continuous_state_space(TABLE_1)
    frequency_hz = np.logspace(-1, 3, 50)
    state_space_frf = continuous_frequency_response(continuous, frequency_hz)
    modal_frf = ModalForceResponse.from_state_space(continuous).response(
        2.0 * np.pi * frequency_hz)
    for f_hz, h, h_modal in zip(frequency_hz, state_space_frf, modal_frf):
        omega = 2.0 * math.pi * f_hz
        dynamic = system.stiffness - omega ** 2 * system.mass + 1j * omega * system.damping
        direct = system.force_matrix @ np.linalg.solve(dynamic, system.input_matrix) \
            + system.force_feedthrough
        assert np.max(np.abs(h - direct)) < 1e-9 * np.max(np.abs(direct))
        assert np.max(np.abs(h_modal - direct)) < 1e-9 * np.max(np.abs(direct))


def _frf_errors(discrete, continuous, frequency_hz):
    reference = continuous_frequency_response(continuous, frequency_hz)
    candidate = discrete_frequency_response(discrete, frequency_hz)
    error = np.abs(candidate - reference)
    return (error / np.abs(reference),
            error / np.max(np.abs(reference), axis=2, keepdims=True), reference, candidate)


def test_tustin_matches_continuous_force_frf_and_zoh_does_not():
    continuous = continuous_state_space(TABLE_1)
    frequency_hz = np.logspace(math.log10(0.5), math.log10(20.0), 200)
    tustin = discretise_bilinear(continuous, 1e-3)
    element, row_scaled, _, _ = _frf_errors(tustin, continuous, frequency_hz)
    # Measured: every element within 0.33 % of the largest element of its output row, every
    # diagonal element within 0.33 % of itself; an off-diagonal element dips to 1e-5 of the
    # diagonal near 10.3 Hz (anti-resonance), where its own relative error reaches 1.6 %.
    assert np.max(row_scaled) < 0.01
    assert max(np.max(element[:, j, j]) for j in range(4)) < 0.01
    # The whole difference is Tustin's frequency warping: at the pre-warped frequency the
    # discrete FRF equals the continuous one to round-off.
    warped_hz = np.arctan(math.pi * frequency_hz * 1e-3) / (math.pi * 1e-3)
    exact = discrete_frequency_response(tustin, warped_hz)
    reference = continuous_frequency_response(continuous, frequency_hz)
    assert np.max(np.abs(exact - reference) / np.abs(reference)) < 1e-8
    # The vehicle FRF (the four axle inputs delayed as one profile, eqs. 40-42) at 250 km/h.
    speed = 250.0 / 3.6
    phases = np.exp(1j * 2.0 * np.pi * frequency_hz[:, None]
                    * np.asarray(TABLE_1.axle_offsets_m)[None, :] / speed)
    discrete_vehicle = np.einsum('foi,fi->fo',
                                 discrete_frequency_response(tustin, frequency_hz), phases)
    continuous_vehicle = np.einsum('foi,fi->fo', reference, phases)
    assert np.max(np.abs(discrete_vehicle / continuous_vehicle - 1.0)) < 0.01

    a, b, c, d, _ = scipy.signal.cont2discrete(
        (continuous.a, continuous.b, continuous.c, continuous.d), 1e-3, method='zoh')
    zoh = StateSpace(a, b, c, d, 1e-3)
    zoh_element, _, _, _ = _frf_errors(zoh, continuous, frequency_hz)
    band = (frequency_hz >= 5.0) & (frequency_hz <= 20.0)
    for j in range(4):
        assert np.min(zoh_element[band, j, j]) > 1.0  # > 100 % on every diagonal element


def test_discretise_bilinear_rejects_bad_step():
    continuous = continuous_state_space(TABLE_1)
    for bad in (0.0, -1e-3, math.nan):
        with pytest.raises(ValueError, match='dt_s'):
            discretise_bilinear(continuous, bad)


# ---- natural modes ----

EXPECTED_MODES = [  # (label, symmetry, frequency band [Hz])
    ('carbody bounce', 'symmetric', (0.8, 1.5)),
    ('carbody pitch', 'anti-symmetric', (1.0, 2.0)),
    ('bogie bounce', 'anti-symmetric', (5.0, 10.0)),
    ('bogie bounce', 'symmetric', (5.0, 10.0)),
    ('carbody first bending', 'symmetric', (7.5, 10.0)),
    ('bogie pitch', 'anti-symmetric', (5.0, 12.0)),
    ('bogie pitch', 'symmetric', (5.0, 12.0)),
    ('carbody second bending', 'anti-symmetric', (15.0, 30.0)),
]


def test_natural_modes_labels_symmetry_and_frequencies():
    analysis = modal_analysis(TABLE_1)
    modes = list(analysis.modes)
    assert len(modes) == 16 and analysis.real_poles_rad_s == ()
    frequencies = [mode.frequency_hz for mode in modes]
    assert frequencies == sorted(frequencies)
    for mode, (label, symmetry, (low, high)) in zip(modes[:8], EXPECTED_MODES):
        assert (mode.label, mode.symmetry) == (label, symmetry)
        assert low < mode.frequency_hz < high
    tail = [(mode.label, mode.symmetry) for mode in modes[8:]]
    assert sorted(tail) == sorted([('wheelset-on-track', 'symmetric'),
                                   ('wheelset-on-track', 'anti-symmetric')] * 2
                                  + [('track-on-contact', 'symmetric'),
                                     ('track-on-contact', 'anti-symmetric')] * 2)
    for mode in modes:
        assert sum(mode.energy_shares.values()) == pytest.approx(1.0, abs=1e-12)
        assert max(mode.energy_shares.values()) > 0.9  # a clear dominant group
        assert mode.symmetry_purity > 1.0 - 1e-9
        assert 0.0 < mode.damping_ratio < 0.5
        assert mode.eigenvalue.imag > 0.0


def test_mode_symmetry_classes_equal_the_decoupled_sets():
    modes = natural_modes(TABLE_1)
    decoupled = assemble_decoupled(TABLE_1)
    for symmetry, part in (('symmetric', decoupled.symmetric),
                           ('anti-symmetric', decoupled.antisymmetric)):
        poles = np.array([m.eigenvalue for m in modes if m.symmetry == symmetry])
        reference = eigenvalues(part)
        reference = reference[reference.imag > 0.0]
        assert poles.size == reference.size == 8
        assert matched_relative_error(poles, reference) < 1e-8


def test_every_plain_eigenvector_is_clearly_one_class():
    # Without the subspace split, numpy's eig of A: each mode is still > 99 % one class.
    system = assemble_coupled(TABLE_1)
    mirror = mirror_map(system.dof_names)
    masses = np.diag(system.mass)
    for matrix in (system.mass, system.stiffness, system.damping):
        np.testing.assert_allclose(mirror.T @ matrix @ mirror, matrix, rtol=0,
                                   atol=1e-9 * np.max(np.abs(matrix)))
    np.testing.assert_allclose(mirror @ mirror, np.eye(system.n_dof))
    poles, vectors = np.linalg.eig(continuous_state_space(system=system).a)
    for pole, vector in zip(poles, vectors.T):
        if pole.imag <= 0.0:
            continue
        share = symmetry_share(vector[:system.n_dof], mirror, masses, 1.0)
        assert max(share, 1.0 - share) > 0.99
    # A wrong sign in the map (theta_b1 -> +theta_b2) breaks the invariance: the test can fail.
    wrong = mirror.copy()
    names = list(dof_names())
    i, j = names.index('bogie_1_pitch'), names.index('bogie_2_pitch')
    wrong[i, j] = wrong[j, i] = 1.0
    assert not np.allclose(wrong.T @ system.stiffness @ wrong, system.stiffness)


def test_dof_groups_cover_every_coordinate_once():
    names = dof_names(3)
    groups = dof_groups(names)
    covered = sorted(i for indices in groups.values() for i in indices)
    assert covered == list(range(len(names)))
    assert list(groups)[:5] == ['carbody_bounce', 'carbody_pitch', 'carbody_bending_2',
                                'carbody_bending_3', 'carbody_bending_4']
    with pytest.raises(ValueError, match='spring'):
        dof_groups(names + ('spring',))


def test_three_bending_modes_label_the_third():
    modes = natural_modes(TABLE_1.replace(carbody_bending_modes=3))
    labels = [mode.label for mode in modes]
    assert 'carbody third bending' in labels
    assert len(modes) == 17
