"""
The declared prior of the irregularity: the ORE PSD with a long-wavelength roll-off, in space.

The estimator needs the irregularity as a Gauss-Markov process along the track, so that the
profile ahead of the leading axle can be predicted from the profile behind it. The ORE PSD
(36) is rational in the wavenumber: it is the output PSD of

    H_ore(p) = sqrt(A) Omega_c / ((p + Omega_r) (p + Omega_c))

driven by unit white noise in space (two-sided intensity 1 per metre), with the package's
convention sigma^2 = (1/pi) * integral of S over (0, inf), which is (1/2 pi) * integral of
|H|^2 over the real line.
The declared prior multiplies it by a second-order Butterworth high-pass at the longest
wavelength ``longest_wavelength_m`` (100 m by default, the top of the paper's band):
accelerometers cannot see wavelengths of hundreds of metres, and without the roll-off the
prior would claim (and the estimator report) a standard deviation of about 3 mm for them
while the profiles it is validated on, like the paper's, stop at 100 m.

A 4-state spatial system, small enough for a polynomial (transfer-function) construction
(unlike the 16-DOF vehicle, see :mod:`vt_dynamics.model.state_space`). The profile is z up
(REP 103): the prior is symmetric, so the sign does not change it.
"""

from dataclasses import dataclass
import math

import numpy as np
from scipy import signal
import scipy.linalg

from vt_dynamics.model.ore import ORE_OMEGA_C_RAD_PER_M, ORE_OMEGA_R_RAD_PER_M, track_level

#: Default longest wavelength of the prior's high-pass [m] (the paper's band edge).
DEFAULT_LONGEST_WAVELENGTH_M = 100.0


@dataclass(frozen=True)
class SpatialPrior:
    """
    s' = F s + G w along the chainage, z = H s, dz/dx = H F s (w unit white noise in space).

    Attributes
    ----------
    f, g, h : numpy.ndarray
        Shapes (ns, ns), (ns, 1), (1, ns) [per metre].
    track_level_m_rad : float
        A of the ORE PSD [m rad].
    longest_wavelength_m : float
        Wavelength of the high-pass corner [m].

    """

    f: np.ndarray
    g: np.ndarray
    h: np.ndarray
    track_level_m_rad: float
    longest_wavelength_m: float

    @property
    def n_states(self):
        """Return the number of prior states."""
        return self.f.shape[0]

    @property
    def value_slope_map(self):
        """Return the (2, ns) map from a prior state to (z [m], dz/dx [-])."""
        return np.vstack([self.h, self.h @ self.f])

    def stationary_covariance(self):
        """Return the stationary covariance of the state, F P + P F^T + G G^T = 0."""
        return scipy.linalg.solve_continuous_lyapunov(self.f, -self.g @ self.g.T)

    def transition(self, distance_m):
        """
        Exact discrete transition over a distance (Van Loan): (Phi, Q) with Q the noise cov.

        Returns
        -------
        tuple of numpy.ndarray
            Phi = expm(F d), Q = integral over (0, d) of expm(F t) G G^T expm(F^T t) dt.

        """
        n = self.n_states
        block = np.zeros((2 * n, 2 * n))
        block[:n, :n] = -self.f
        block[:n, n:] = self.g @ self.g.T
        block[n:, n:] = self.f.T
        exp = scipy.linalg.expm(block * float(distance_m))
        phi = exp[n:, n:].T
        q = phi @ exp[:n, n:]
        return phi, 0.5 * (q + q.T)

    def psd(self, wavenumber_rad_per_m):
        """Return the prior's PSD S(Omega) = |H(i Omega)|^2 [m^2/(rad/m)] (ORE convention)."""
        omega = np.asarray(wavenumber_rad_per_m, dtype=float)
        out = np.empty(omega.shape)
        identity = np.eye(self.n_states)
        for i, w in np.ndenumerate(omega):
            response = self.h @ np.linalg.solve(1j * w * identity - self.f, self.g)
            out[i] = abs(response[0, 0]) ** 2
        return out


def ore_prior(track='low', longest_wavelength_m=DEFAULT_LONGEST_WAVELENGTH_M):
    """
    Build the declared prior: ORE PSD times a 2nd-order Butterworth high-pass, in space.

    Parameters
    ----------
    track : str or float
        ORE level ('low', 'high' or A [m rad]).
    longest_wavelength_m : float
        Corner of the high-pass [m], > 0.

    Returns
    -------
    SpatialPrior

    """
    a_level = track_level(track)
    if not (math.isfinite(longest_wavelength_m) and longest_wavelength_m > 0.0):
        raise ValueError(f'longest_wavelength_m = {longest_wavelength_m!r} must be a positive '
                         'finite wavelength [m]')
    corner = 2.0 * math.pi / float(longest_wavelength_m)
    r, c = ORE_OMEGA_R_RAD_PER_M, ORE_OMEGA_C_RAD_PER_M
    numerator = [math.sqrt(a_level) * c, 0.0, 0.0]
    denominator = np.polymul(np.polymul([1.0, r], [1.0, c]),
                             [1.0, math.sqrt(2.0) * corner, corner * corner])
    f, g, h, d = signal.tf2ss(numerator, denominator)
    if np.any(d):
        raise AssertionError('the prior must be strictly proper')
    # The canonical form's states span twelve decades of variance; scaled to unit stationary
    # variance each, the filter's covariance keeps its precision.
    raw = SpatialPrior(np.asarray(f), np.asarray(g), np.asarray(h), a_level,
                       float(longest_wavelength_m))
    scale = np.sqrt(np.diag(raw.stationary_covariance()))
    return SpatialPrior(raw.f * scale[None, :] / scale[:, None], raw.g / scale[:, None],
                        raw.h * scale[None, :], a_level, float(longest_wavelength_m))
