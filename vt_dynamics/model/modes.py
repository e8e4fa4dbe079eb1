"""
Natural modes of the coupled vehicle-track system, labelled by energy and by symmetry.

The modes are the eigenvalues of the continuous state matrix (damped, non-proportional
damping), computed in the symmetric and anti-symmetric invariant subspaces of the mirror map
so that near-degenerate pairs of the two classes are not mixed. Each oscillatory mode is
labelled by the DOF group that holds the largest share of the kinetic energy of its
displacement eigenvector, and classified as symmetric or anti-symmetric by the front-rear
mirror map of the vehicle (the symmetry that splits the 16-DOF system into the two 8-DOF sets
of the paper).
"""

from dataclasses import dataclass
import math

import numpy as np

from vt_dynamics.model.assembly import assemble_coupled
from vt_dynamics.model.state_space import continuous_state_space

#: Ordinal names of the carbody bending modes (paper index n = 2, 3, ...).
_ORDINALS = ('first', 'second', 'third', 'fourth', 'fifth', 'sixth', 'seventh', 'eighth')

#: Display labels of the fixed DOF groups.
GROUP_LABELS = {
    'carbody_bounce': 'carbody bounce',
    'carbody_pitch': 'carbody pitch',
    'bogie_bounce': 'bogie bounce',
    'bogie_pitch': 'bogie pitch',
    'wheelset': 'wheelset-on-track',
    'track': 'track-on-contact',
}


@dataclass(frozen=True)
class NaturalMode:
    """
    One oscillatory natural mode of the damped system.

    Attributes
    ----------
    frequency_hz : float
        Undamped-equivalent natural frequency |lambda| / (2 pi) [Hz].
    damping_ratio : float
        -Re(lambda) / |lambda| [1].
    label : str
        Display label of the DOF group with the largest kinetic-energy share,
        e.g. ``'carbody first bending'``, ``'wheelset-on-track'``.
    symmetry : str
        ``'symmetric'`` or ``'anti-symmetric'`` under the front-rear mirror map.
    energy_shares : dict
        Kinetic-energy share [1] of each DOF group (keys of :func:`dof_groups`), summing to 1.
    symmetry_purity : float
        Share [1] of the mass-weighted eigenvector norm in the chosen symmetry class
        (1 for an exactly symmetric or anti-symmetric mode).
    eigenvalue : complex
        The state-matrix eigenvalue lambda [rad/s] (Im > 0).

    """

    frequency_hz: float
    damping_ratio: float
    label: str
    symmetry: str
    energy_shares: dict
    symmetry_purity: float
    eigenvalue: complex


@dataclass(frozen=True)
class ModalAnalysis:
    """Result of :func:`modal_analysis`: oscillatory modes and overdamped real poles."""

    modes: tuple
    real_poles_rad_s: tuple


def dof_groups(dof_names):
    """
    Group the coupled-system coordinates into the labelled DOF groups.

    Parameters
    ----------
    dof_names : sequence of str
        Coordinate names as :func:`vt_dynamics.model.assembly.dof_names` gives them.

    Returns
    -------
    dict
        Group key -> list of coordinate indices, in a stable order (carbody rigid modes,
        bending modes, bogies, wheelsets, track).

    """
    groups = {'carbody_bounce': [], 'carbody_pitch': []}
    for index, name in enumerate(dof_names):
        if name.startswith('carbody_bending_'):
            groups[name] = [index]
    groups.update({'bogie_bounce': [], 'bogie_pitch': [], 'wheelset': [], 'track': []})
    for index, name in enumerate(dof_names):
        if name in ('carbody_bounce', 'carbody_pitch'):
            groups[name].append(index)
        elif name.startswith('bogie_'):
            groups['bogie_' + name.rsplit('_', 1)[1]].append(index)
        elif name.startswith('wheelset_'):
            groups['wheelset'].append(index)
        elif name.startswith('track_'):
            groups['track'].append(index)
        elif not name.startswith('carbody_bending_'):
            raise ValueError(f'coordinate name {name!r} belongs to no DOF group')
    return groups


def group_label(group):
    """Display label of a DOF group key (``carbody_bending_2`` -> ``carbody first bending``)."""
    if group.startswith('carbody_bending_'):
        order = int(group.rsplit('_', 1)[1]) - 2
        ordinal = _ORDINALS[order] if order < len(_ORDINALS) else f'{order + 1}th'
        return f'carbody {ordinal} bending'
    return GROUP_LABELS[group]


def mirror_map(dof_names):
    """
    Signed permutation P of the coordinates under the front-rear mirror of the vehicle.

    Mirroring x -> L - x swaps front and rear: z_c -> z_c, theta_c -> -theta_c (front-down
    becomes rear-down), bending mode n -> (-1)^n times itself (n = 2 even, n = 3 odd about the
    centre), z_b1 <-> z_b2, theta_b1 <-> -theta_b2 (the leading end of bogie 1 becomes the
    trailing end of bogie 2), wheelsets and track masses 1 <-> 4, 2 <-> 3. With the conventions
    of :func:`vt_dynamics.model.assembly.assemble_coupled` (leading axle at +a_b, pitch positive
    front down), every element maps onto an element of equal stiffness, so P^T K P = K etc.

    Returns
    -------
    numpy.ndarray
        P, shape (n_dof, n_dof), with P @ P = I.

    """
    index = {name: i for i, name in enumerate(dof_names)}
    n = len(dof_names)
    mirror = np.zeros((n, n))

    def pair(source, target, sign):
        mirror[index[target], index[source]] = sign

    pair('carbody_bounce', 'carbody_bounce', 1.0)
    pair('carbody_pitch', 'carbody_pitch', -1.0)
    for name in dof_names:
        if name.startswith('carbody_bending_'):
            paper_index = int(name.rsplit('_', 1)[1])
            pair(name, name, 1.0 if paper_index % 2 == 0 else -1.0)
    for source, target in ((1, 2), (2, 1)):
        pair(f'bogie_{source}_bounce', f'bogie_{target}_bounce', 1.0)
        pair(f'bogie_{source}_pitch', f'bogie_{target}_pitch', -1.0)
    for axle in range(1, 5):
        pair(f'wheelset_{axle}', f'wheelset_{5 - axle}', 1.0)
        pair(f'track_{axle}', f'track_{5 - axle}', 1.0)
    return mirror


def symmetry_share(displacement, mirror, masses, sign=1.0):
    """
    Share of a displacement vector's mass-weighted norm in one mirror-symmetry class.

    Parameters
    ----------
    displacement : numpy.ndarray
        Complex or real coordinate vector, shape (n_dof,).
    mirror : numpy.ndarray
        The mirror map of :func:`mirror_map`, shape (n_dof, n_dof).
    masses : numpy.ndarray
        Diagonal of the mass matrix, shape (n_dof,).
    sign : float
        +1 for the symmetric class, -1 for the anti-symmetric one.

    Returns
    -------
    float
        In [0, 1]; 1 when ``mirror @ v == sign * v``.

    """
    # P commutes with M (mirrored masses are equal), so (v + sign P v)/2 is the class part.
    sqrt_mass = np.sqrt(masses)
    part = 0.5 * sqrt_mass * (displacement + sign * (mirror @ displacement))
    return float(np.sum(np.abs(part) ** 2) / np.sum(np.abs(sqrt_mass * displacement) ** 2))


def _eigenspace_basis(mirror, sign):
    """Orthonormal basis of {x : mirror x = sign x}, shape (n, n_class)."""
    projector = 0.5 * (np.eye(mirror.shape[0]) + sign * mirror)
    values, vectors = np.linalg.eigh(projector)
    return vectors[:, values > 0.5]


def modal_analysis(params=None, system=None):
    """
    Eigen-analysis of the coupled system with labels and symmetry classes.

    Parameters
    ----------
    params : VehicleTrackParameters, optional
        Used to assemble the system when ``system`` is not given.
    system : MechanicalSystem, optional
        A coupled second-order system (with ``dof_names`` of the coupled assembly).

    Returns
    -------
    ModalAnalysis
        Oscillatory modes sorted by frequency, and the real (overdamped) poles [rad/s].

    """
    if system is None:
        system = assemble_coupled(params)
    continuous = continuous_state_space(system=system)
    n = system.n_dof
    groups = dof_groups(system.dof_names)
    mirror = mirror_map(system.dof_names)
    masses = np.diag(system.mass)
    if not np.allclose(system.mass, np.diag(masses)):
        raise ValueError('modal_analysis needs a diagonal mass matrix (the coupled assembly)')

    state_mirror = np.kron(np.eye(2), mirror)
    if not np.allclose(state_mirror @ continuous.a, continuous.a @ state_mirror,
                       rtol=0.0, atol=1e-9 * np.max(np.abs(continuous.a))):
        raise ValueError('the system is not front-rear symmetric; the mirror map does not apply')
    # The two track-on-contact pairs near 700 Hz are degenerate to 1e-6 between the symmetry
    # classes, so a plain eig of A may return mixtures of them. Solving A restricted to the
    # +1 and -1 eigenspaces of the mirror gives modes that are exactly of one class; their
    # union is the spectrum of A (tested).
    modes = []
    real_poles = []
    for sign, symmetry in ((1.0, 'symmetric'), (-1.0, 'anti-symmetric')):
        basis = _eigenspace_basis(state_mirror, sign)
        poles, reduced_vectors = np.linalg.eig(basis.T @ continuous.a @ basis)
        vectors = basis @ reduced_vectors
        scale = np.max(np.abs(poles))
        for pole, vector in zip(poles, vectors.T):
            if abs(pole.imag) <= 1e-9 * scale:
                real_poles.append(float(pole.real))
                continue
            if pole.imag < 0.0:
                continue
            displacement = vector[:n]
            kinetic = masses * np.abs(displacement) ** 2
            total = float(np.sum(kinetic))
            shares = {group: float(np.sum(kinetic[idx]) / total)
                      for group, idx in groups.items()}
            dominant = max(shares, key=shares.get)
            magnitude = abs(pole)
            modes.append(NaturalMode(
                frequency_hz=magnitude / (2.0 * math.pi),
                damping_ratio=-pole.real / magnitude,
                label=group_label(dominant),
                symmetry=symmetry,
                energy_shares=shares,
                symmetry_purity=symmetry_share(displacement, mirror, masses, sign),
                eigenvalue=complex(pole)))
    modes.sort(key=lambda mode: mode.frequency_hz)
    return ModalAnalysis(tuple(modes), tuple(sorted(real_poles)))


def natural_modes(params=None, system=None):
    """
    Oscillatory natural modes of the coupled system, sorted by frequency.

    See :func:`modal_analysis` (which also reports overdamped real poles).

    Returns
    -------
    list of NaturalMode

    """
    return list(modal_analysis(params, system).modes)
