"""
State-space forms of the vehicle-track system, continuous and discrete.

Inputs are the irregularities eta_1..eta_4 under the axles [m, positive down, the paper's
convention]; outputs are the per-wheel dynamic forces Delta Q_1..Delta Q_4 [N]. The state is
x = (q, q') of the coupled system.

Only state-space arithmetic is used: transfer-function or zero-pole forms of this stiff system
(modes from 1 Hz to 700 Hz) lose all precision.
"""

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from vt_dynamics.model.assembly import assemble_coupled


@dataclass(frozen=True)
class StateSpace:
    """
    x' = A x + B u, y = C x + D u (continuous) or x[k+1] = A x[k] + B u[k] (discrete).

    ``dt_s`` is None for a continuous system.
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    dt_s: float = None

    @property
    def n_states(self):
        """Return the number of states."""
        return self.a.shape[0]


def continuous_state_space(params=None, system=None):
    """
    Continuous (A, B, C, D) of the coupled system.

    Parameters
    ----------
    params : VehicleTrackParameters, optional
        Used to assemble the system when ``system`` is not given.
    system : MechanicalSystem, optional
        A second-order system (e.g. from :func:`assemble_coupled`).

    Returns
    -------
    StateSpace
        A shape (2n, 2n), B (2n, 4), C (4, 2n), D (4, 4).

    """
    if system is None:
        system = assemble_coupled(params)
    n = system.n_dof
    mass_inverse_k = np.linalg.solve(system.mass, system.stiffness)
    mass_inverse_c = np.linalg.solve(system.mass, system.damping)
    a = np.zeros((2 * n, 2 * n))
    a[:n, n:] = np.eye(n)
    a[n:, :n] = -mass_inverse_k
    a[n:, n:] = -mass_inverse_c
    b = np.zeros((2 * n, system.input_matrix.shape[1]))
    b[n:] = np.linalg.solve(system.mass, system.input_matrix)
    c = np.zeros((system.force_matrix.shape[0], 2 * n))
    c[:, :n] = system.force_matrix
    return StateSpace(a, b, c, system.force_feedthrough.copy())


def discretise_bilinear(continuous, dt_s):
    """
    Bilinear (Tustin) discretisation in the form that keeps the input at step k only.

    With the trapezoidal rule, x[k+1] = Ad x[k] + Bd (u[k] + u[k+1]) / 2 ... is rewritten with
    the shifted state so that y[k] = Cd x[k] + Dd u[k] (the standard ``cont2discrete``
    'bilinear' realisation):

        Ad = (I - A dt/2)^-1 (I + A dt/2),   Bd = (I - A dt/2)^-1 B dt,
        Cd = C (I - A dt/2)^-1,              Dd = D + C (I - A dt/2)^-1 B dt/2.

    Tustin is chosen because the direct feed-through -k_H eta makes zero- and first-order hold
    alias badly at 1 kHz, while the bilinear map matches the continuous force response within
    a fraction of a percent up to 20 Hz (tested).
    """
    if not dt_s > 0.0:
        raise ValueError(f'dt_s = {dt_s!r} must be positive [s]')
    a, b, c, d = continuous.a, continuous.b, continuous.c, continuous.d
    identity = np.eye(a.shape[0])
    lu = scipy.linalg.lu_factor(identity - 0.5 * dt_s * a)
    ad = scipy.linalg.lu_solve(lu, identity + 0.5 * dt_s * a)
    bd = scipy.linalg.lu_solve(lu, b * dt_s)
    cd = scipy.linalg.lu_solve(lu, c.T, trans=1).T
    dd = d + 0.5 * c @ bd
    return StateSpace(ad, bd, cd, dd, float(dt_s))


def discrete_frequency_response(discrete, frequency_hz):
    """
    Frequency response of a discrete system at physical frequencies.

    Returns
    -------
    numpy.ndarray
        H(e^{i w dt}), complex, shape (n_freq, n_out, n_in).

    """
    z = np.exp(1j * 2.0 * np.pi * np.asarray(frequency_hz, dtype=float) * discrete.dt_s)
    identity = np.eye(discrete.n_states)
    return np.array([discrete.c @ np.linalg.solve(zk * identity - discrete.a, discrete.b)
                     + discrete.d for zk in z])


def continuous_frequency_response(continuous, frequency_hz):
    """
    Frequency response C (i w I - A)^-1 B + D, by a direct solve per frequency.

    Returns
    -------
    numpy.ndarray
        complex, shape (n_freq, n_out, n_in).

    """
    s = 1j * 2.0 * np.pi * np.asarray(frequency_hz, dtype=float)
    identity = np.eye(continuous.n_states)
    return np.array([continuous.c @ np.linalg.solve(sk * identity - continuous.a, continuous.b)
                     + continuous.d for sk in s])
