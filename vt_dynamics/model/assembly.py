"""
Equations of motion of the vehicle-track system: the coupled set and the decoupled sets.

Sign and geometry conventions (the paper's):

- Vertical displacements z and the irregularity eta are positive DOWNWARDS, so the per-wheel
  dynamic force Delta Q_j = k_H (z_wj - z_rj - eta_j), eq. (1), is positive when the wheel load
  increases.
- The carbody coordinate x runs from the rear end (x = 0) forwards; the front bogie (bogie 1,
  axles 1 and 2) pivots at l_1 = L/2 + a_c, the rear one at l_2 = L/2 - a_c. In each bogie the
  leading axle sits at +a_b. Pitch angles are positive when the front goes down.

The coupled set is assembled element by element: each Kelvin-Voigt element of stiffness k
between two points whose relative displacement is a . q adds k a a^T to K (and likewise to C),
which is exactly the virtual work of the forces in eqs. (2)-(8) after the modal expansion (9).
"""

from dataclasses import dataclass

import numpy as np

from vt_dynamics.model.carbody import bending_modes


@dataclass(frozen=True)
class MechanicalSystem:
    """
    Second-order system M q'' + C q' + K q = E eta with force output.

    The dynamic wheel forces are ``Delta Q = F_q q + F_eta eta`` [N].

    Attributes
    ----------
    mass, damping, stiffness : numpy.ndarray
        M [kg or kg m^2], C, K, shape (n_dof, n_dof).
    input_matrix : numpy.ndarray
        E, shape (n_dof, 4): generalised force per metre of irregularity under each axle.
    force_matrix : numpy.ndarray
        F_q, shape (4, n_dof) [N per unit coordinate].
    force_feedthrough : numpy.ndarray
        F_eta, shape (4, 4) [N/m].
    dof_names : tuple of str
        Name of each coordinate.

    """

    mass: np.ndarray
    damping: np.ndarray
    stiffness: np.ndarray
    input_matrix: np.ndarray
    force_matrix: np.ndarray
    force_feedthrough: np.ndarray
    dof_names: tuple

    @property
    def n_dof(self):
        """Return the number of degrees of freedom."""
        return self.mass.shape[0]


def dof_names(n_bending_modes=2):
    """Coordinate names of the coupled system, in order."""
    bending = tuple(f'carbody_bending_{n}' for n in range(2, n_bending_modes + 2))
    return (('carbody_bounce', 'carbody_pitch') + bending
            + ('bogie_1_bounce', 'bogie_1_pitch', 'bogie_2_bounce', 'bogie_2_pitch')
            + tuple(f'wheelset_{j}' for j in range(1, 5))
            + tuple(f'track_{j}' for j in range(1, 5)))


def assemble_coupled(params):
    """
    Assemble the coupled system from the physical equations (2)-(8) with (9)-(12), (30).

    With the paper's two bending modes this is the 16-DOF system.

    Returns
    -------
    MechanicalSystem

    """
    modes = bending_modes(params)
    names = dof_names(len(modes))
    index = {name: i for i, name in enumerate(names)}
    n = len(names)
    mass = np.zeros((n, n))
    damping = np.zeros((n, n))
    stiffness = np.zeros((n, n))
    input_matrix = np.zeros((n, 4))
    force_matrix = np.zeros((4, n))

    def add_element(k, c, pairs):
        vector = np.zeros(n)
        for name, weight in pairs:
            vector[index[name]] += weight
        stiffness[:] += k * np.outer(vector, vector)
        damping[:] += c * np.outer(vector, vector)
        return vector

    mass[index['carbody_bounce'], index['carbody_bounce']] = params.carbody_mass_kg
    mass[index['carbody_pitch'], index['carbody_pitch']] = params.carbody_pitch_inertia_kgm2
    for mode in modes:
        i = index[f'carbody_bending_{mode.paper_index}']
        mass[i, i] = mode.modal_mass_kg
        stiffness[i, i] = mode.modal_stiffness_n_per_m
        damping[i, i] = mode.modal_damping_ns_per_m

    length = params.carbody_length_m
    a_c, a_b = params.carbody_semi_wheelbase_m, params.bogie_semi_wheelbase_m
    for bogie, lever in ((1, a_c), (2, -a_c)):
        pivot = length / 2.0 + lever
        z_b, theta_b = f'bogie_{bogie}_bounce', f'bogie_{bogie}_pitch'
        mass[index[z_b], index[z_b]] = params.bogie_mass_kg
        mass[index[theta_b], index[theta_b]] = params.bogie_pitch_inertia_kgm2
        # Secondary vertical, eq. (3): 2k_zc, 2c_zc per bogie on w(l_i) - z_bi.
        add_element(2.0 * params.k_zc, 2.0 * params.c_zc,
                    [('carbody_bounce', 1.0), ('carbody_pitch', lever)]
                    + [(f'carbody_bending_{m.paper_index}', float(m.shape(pivot)))
                       for m in modes] + [(z_b, -1.0)])
        # Secondary rotational, eq. (4): 2k_thc, 2c_thc per bogie on w'(l_i) - theta_bi.
        add_element(2.0 * params.k_thc, 2.0 * params.c_thc,
                    [('carbody_pitch', 1.0)]
                    + [(f'carbody_bending_{m.paper_index}', float(m.slope(pivot)))
                       for m in modes] + [(theta_b, -1.0)])
        for local, axle in ((1.0, 2 * bogie - 1), (-1.0, 2 * bogie)):
            z_w, z_r = f'wheelset_{axle}', f'track_{axle}'
            mass[index[z_w], index[z_w]] = params.wheelset_mass_kg
            mass[index[z_r], index[z_r]] = params.track_mass_kg
            # Primary, eqs. (5)-(7): 2k_zb, 2c_zb per axle on z_wj - z_bi -/+ a_b theta_bi.
            add_element(2.0 * params.k_zb, 2.0 * params.c_zb,
                        [(z_w, 1.0), (z_b, -1.0), (theta_b, -local * a_b)])
            # Track on its foundation, eq. (8): 2k_zr, 2c_zr per axle.
            add_element(2.0 * params.k_zr, 2.0 * params.c_zr, [(z_r, 1.0)])
            # Contact, eqs. (1), (7), (8): 2k_H per axle on z_wj - z_rj - eta_j.
            contact = add_element(2.0 * params.k_h, 0.0, [(z_w, 1.0), (z_r, -1.0)])
            input_matrix[:, axle - 1] = 2.0 * params.k_h * contact
            force_matrix[axle - 1] = params.k_h * contact
    return MechanicalSystem(mass, damping, stiffness, input_matrix, force_matrix,
                            -params.k_h * np.eye(4), names)


@dataclass(frozen=True)
class DecoupledSystem:
    """
    The symmetric and anti-symmetric 8-DOF sets of the paper's two-mode model.

    Coordinates as the map (13): ``symmetric`` uses q+ = (z_c, T_2, (z_b1+z_b2)/2,
    (theta_b1-theta_b2)/2, (w1+w2+w3+w4)/4, (w1-w2-w3+w4)/4, (r1+r2+r3+r4)/4,
    (r1-r2-r3+r4)/4); ``antisymmetric`` uses q- = (theta_c, T_3, (z_b1-z_b2)/2,
    (theta_b1+theta_b2)/2, (w1+w2-w3-w4)/4, (w1-w2+w3-w4)/4, and the same for the track).
    Each set is driven by two excitation modes (33)-(34) of the four axle inputs.
    """

    symmetric: MechanicalSystem
    antisymmetric: MechanicalSystem


#: Excitation modes (33)-(34): rows map (eta_1..eta_4) to (eta_1^+, eta_2^+, eta_1^-, eta_2^-).
EXCITATION_MODES = 0.25 * np.array([[1.0, 1.0, 1.0, 1.0],
                                    [1.0, -1.0, -1.0, 1.0],
                                    [1.0, 1.0, -1.0, -1.0],
                                    [1.0, -1.0, 1.0, -1.0]])

#: Reconstruction of the wheelset (or track) displacements 1..4 from (q5+, q6+, q5-, q6-).
_AXLE_FROM_MODES = np.array([[1.0, 1.0, 1.0, 1.0],
                             [1.0, -1.0, 1.0, -1.0],
                             [1.0, -1.0, -1.0, 1.0],
                             [1.0, 1.0, -1.0, -1.0]])


@dataclass(frozen=True)
class _DecoupledSet:
    """One of the two decoupled sets of :func:`assemble_decoupled`: symmetric or anti."""

    carbody_inertia: float   # carbody mass [kg] or pitch inertia [kg m^2]
    lever: float             # 1 for bounce (q1 = z_c), a_c for pitch (q1 = theta_c)
    eps: float               # the bending mode's shape at the front pivot
    lam: float               # its slope there [1/m]
    mode: object             # the bending mode (modal mass, stiffness, damping)
    # The rotational secondary element sees the rigid carbody pitch only in the anti-set.
    pitch_coupled: bool
    excitation_rows: list
    output_columns: list


def _set_matrix(one, a_b, elements):
    """Return the 8x8 stiffness (or damping) matrix of one set from its element values."""
    k_zc, k_thc, k_zb, k_zr, k_h, k_m = elements
    lever, eps, lam = one.lever, one.eps, one.lam
    rot = 1.0 if one.pitch_coupled else 0.0
    k = np.zeros((8, 8))
    # (14)/(22): carbody rigid coordinate.
    k[0, [0, 1, 2]] += 4.0 * k_zc * lever * np.array([lever, eps, -1.0])
    k[0, [0, 1, 3]] += 4.0 * k_thc * rot * np.array([rot, lam, -1.0])
    # (15)/(23): bending coordinate.
    k[1, 1] += k_m
    k[1, [0, 1, 2]] += 4.0 * k_zc * eps * np.array([lever, eps, -1.0])
    k[1, [0, 1, 3]] += 4.0 * k_thc * lam * np.array([rot, lam, -1.0])
    # (16)/(24): bogie bounce.
    k[2, [2, 4]] += 4.0 * k_zb * np.array([1.0, -1.0])
    k[2, [2, 0, 1]] += 2.0 * k_zc * np.array([1.0, -lever, -eps])
    # (17)/(25): bogie pitch.
    k[3, [3, 5]] += 4.0 * k_zb * a_b * np.array([a_b, -1.0])
    k[3, [3, 0, 1]] += 2.0 * k_thc * np.array([1.0, -rot, -lam])
    # (18)-(19)/(26)-(27): wheelsets.
    k[4, [4, 2]] += 2.0 * k_zb * np.array([1.0, -1.0])
    k[5, [5, 3]] += 2.0 * k_zb * np.array([1.0, -a_b])
    k[4, [4, 6]] += 2.0 * k_h * np.array([1.0, -1.0])
    k[5, [5, 7]] += 2.0 * k_h * np.array([1.0, -1.0])
    # (20)-(21)/(28)-(29): track.
    k[6, 6] += 2.0 * k_zr
    k[7, 7] += 2.0 * k_zr
    k[6, [6, 4]] += 2.0 * k_h * np.array([1.0, -1.0])
    k[7, [7, 5]] += 2.0 * k_h * np.array([1.0, -1.0])
    return k


def _decoupled_set(params, one):
    """Return the :class:`MechanicalSystem` of one decoupled set."""
    mode, a_b = one.mode, params.bogie_semi_wheelbase_m
    mass = np.diag([one.carbody_inertia, mode.modal_mass_kg, params.bogie_mass_kg,
                    params.bogie_pitch_inertia_kgm2, params.wheelset_mass_kg,
                    params.wheelset_mass_kg, params.track_mass_kg, params.track_mass_kg])
    stiffness = _set_matrix(one, a_b, (params.k_zc, params.k_thc, params.k_zb, params.k_zr,
                                       params.k_h, mode.modal_stiffness_n_per_m))
    damping = _set_matrix(one, a_b, (params.c_zc, params.c_thc, params.c_zb, params.c_zr, 0.0,
                                     mode.modal_damping_ns_per_m))
    modal_input = np.zeros((8, 2))
    modal_input[4, 0] = modal_input[5, 1] = 2.0 * params.k_h
    modal_input[6, 0] = modal_input[7, 1] = -2.0 * params.k_h
    input_matrix = modal_input @ EXCITATION_MODES[one.excitation_rows]
    force_matrix = np.zeros((4, 8))
    axle_map = _AXLE_FROM_MODES[:, one.output_columns]
    force_matrix[:, 4:6] = params.k_h * axle_map
    force_matrix[:, 6:8] = -params.k_h * axle_map
    return MechanicalSystem(mass, damping, stiffness, input_matrix, force_matrix,
                            np.zeros((4, 4)), ())


def assemble_decoupled(params):
    """
    Write the corrected decoupled equations (14)-(29) for the two-bending-mode model.

    Derived by hand from (2)-(8), independently of :func:`assemble_coupled`, so the tests that
    compare the two check the derivation. Corrections against the printed equations: the
    secondary vertical term of the bogie bounce equations (16), (24) carries 2k_zc (per bogie),
    the rotational term of (25) carries 2k_thc; (23) carries a_c on the pitch coordinate as (22)
    does; and the symmetric mode X_2 couples through its slope X_2'(l_1) (anti-symmetric),
    the anti-symmetric mode X_3 through X_3'(l_1) (symmetric), opposite to the labels of (32).

    The per-set force outputs are the contributions to Delta Q_1..4, so that the full forces
    are ``F_sym q+ + F_anti q- - k_H eta``.
    """
    if params.carbody_bending_modes != 2:
        raise ValueError(
            "the decoupled form is written for carbody_bending_modes = 2 (the paper's model), "
            f'got {params.carbody_bending_modes!r}')
    symmetric_mode, antisymmetric_mode = bending_modes(params)
    front_pivot = params.carbody_length_m / 2.0 + params.carbody_semi_wheelbase_m
    symmetric = _decoupled_set(params, _DecoupledSet(
        params.carbody_mass_kg, 1.0, float(symmetric_mode.shape(front_pivot)),
        float(symmetric_mode.slope(front_pivot)), symmetric_mode, False, [0, 1], [0, 1]))
    antisymmetric = _decoupled_set(params, _DecoupledSet(
        params.carbody_pitch_inertia_kgm2, params.carbody_semi_wheelbase_m,
        float(antisymmetric_mode.shape(front_pivot)),
        float(antisymmetric_mode.slope(front_pivot)), antisymmetric_mode, True, [2, 3],
        [2, 3]))
    return DecoupledSystem(symmetric, antisymmetric)
