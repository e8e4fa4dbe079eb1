"""
Frequency-domain study of Section 3: force FRFs, RMS dynamic forces (43), best primary damping.

The force FRFs are evaluated through the modal (eigen) decomposition of the state matrix:
``H(w) = C V diag(1 / (i w - lambda)) V^-1 B + D``, which costs one 32 x 32 eigen-solve per
parameter set and then a few vector products per frequency, instead of one 16 x 16 complex
solve per frequency. :func:`sigma_q_direct` keeps the straightforward per-frequency solve as
the reference the fast path is tested and benchmarked against.
"""

from dataclasses import dataclass

import numpy as np

from vt_dynamics.model.assembly import assemble_coupled, assemble_decoupled, EXCITATION_MODES
from vt_dynamics.model.decoupled import _DecoupledSetResponse, _PairWorkspace
from vt_dynamics.model.ore import DEFAULT_WAVELENGTH_BAND_M, ore_psd_temporal
from vt_dynamics.model.state_space import continuous_state_space

#: Integration points of the sigma integral (43); convergence is tested against 4x more.
DEFAULT_FREQUENCY_POINTS = 3000
#: Search interval of the best primary damping ratio.
DEFAULT_DAMPING_BOUNDS = (0.02, 0.6)


@dataclass(frozen=True)
class ModalForceResponse:
    """
    Eigen-decomposition of a continuous state-space model, ready to evaluate FRFs fast.

    ``H(s) = right @ diag(1 / (s - poles)) @ left + feedthrough``.
    """

    poles: np.ndarray
    left: np.ndarray
    right: np.ndarray
    feedthrough: np.ndarray

    @classmethod
    def from_parameters(cls, params):
        """Decompose the coupled model of ``params``."""
        return cls.from_state_space(continuous_state_space(params))

    @classmethod
    def from_state_space(cls, continuous):
        """Decompose a continuous state-space model."""
        poles, vectors = np.linalg.eig(continuous.a)
        left = np.linalg.solve(vectors, continuous.b.astype(complex))
        right = continuous.c @ vectors
        return cls(poles, left, right, continuous.d.astype(complex))

    def response(self, angular_frequency_rad_s):
        """
        Matrix FRF from the four axle inputs to the four forces.

        Returns
        -------
        numpy.ndarray
            complex [N/m], shape (n_freq, 4, 4).

        """
        s = 1j * np.asarray(angular_frequency_rad_s, dtype=float)
        resolvent = 1.0 / (s[:, None] - self.poles[None, :])
        return np.einsum('ok,fk,ki->foi', self.right, resolvent, self.left) + self.feedthrough

    def vehicle_response(self, angular_frequency_rad_s, delays_s=None, phases=None):
        """
        FRF of the forces per unit irregularity at the carbody centre, eqs. (40)-(42).

        Parameters
        ----------
        angular_frequency_rad_s : array_like
            omega [rad/s], shape (n_freq,).
        delays_s : array_like
            How much earlier each axle meets the irregularity than the carbody centre,
            ``offset / V`` [s], shape (4,), or (n_freq, 4) to give each frequency its own
            speed (several speeds evaluated in one call).
        phases : numpy.ndarray, optional
            ``axle_phases(omega, delays_s)``, precomputed (it does not depend on the model).

        Returns
        -------
        numpy.ndarray
            complex H_Qj [N/m], shape (n_freq, 4).

        """
        omega = np.asarray(angular_frequency_rad_s, dtype=float)
        if phases is None:
            phases = axle_phases(omega, delays_s)
        modal_input = phases @ self.left.T
        # 1 / (i w - lambda) in real arithmetic: a complex division per element is several
        # times slower and this is the innermost operation of every sweep.
        real = -self.poles.real[None, :]
        imag = omega[:, None] - self.poles.imag[None, :]
        scale = 1.0 / (real * real + imag * imag)
        resolvent = (real * scale) - 1j * (imag * scale)
        return (modal_input * resolvent) @ self.right.T + phases @ self.feedthrough.T


def axle_phases(angular_frequency_rad_s, delays_s):
    """
    Return exp(i w tau_j), the phase of each axle's input against the carbody centre (41)-(42).

    Returns
    -------
    numpy.ndarray
        complex, shape (n_freq, 4).

    """
    omega = np.asarray(angular_frequency_rad_s, dtype=float)
    delays = np.asarray(delays_s, dtype=float)
    angle = omega[:, None] * (delays[None, :] if delays.ndim == 1 else delays)
    return np.cos(angle) + 1j * np.sin(angle)


def frequency_grid(speed_mps, wavelength_band_m=DEFAULT_WAVELENGTH_BAND_M,
                   n_points=DEFAULT_FREQUENCY_POINTS):
    """
    Log-spaced angular frequencies covering the wavelength band at a speed, and their weights.

    The weights integrate with the trapezoidal rule in log(omega) (``dw = w dlog w``), which
    resolves the sharp low-frequency bogie and bending peaks with a few thousand points.

    Returns
    -------
    omega : numpy.ndarray
        [rad/s], shape (n_points,).
    weights : numpy.ndarray
        [rad/s], shape (n_points,): ``integral f dw ~ sum(weights * f)``.

    """
    if not speed_mps > 0.0:
        raise ValueError(f'speed {speed_mps!r} m/s must be positive')
    lam_min, lam_max = wavelength_band_m
    if not 0.0 < lam_min < lam_max:
        raise ValueError(f'wavelength band {wavelength_band_m!r} must satisfy 0 < min < max [m]')
    if int(n_points) < 16:
        raise ValueError(f'n_points = {n_points!r} must be at least 16')
    log_omega = np.linspace(np.log(2.0 * np.pi * speed_mps / lam_max),
                            np.log(2.0 * np.pi * speed_mps / lam_min), int(n_points))
    omega = np.exp(log_omega)
    step = log_omega[1] - log_omega[0]
    weights = omega * step
    weights[[0, -1]] *= 0.5
    return omega, weights


def sigma_q(params, speed_mps, track='low', wavelength_band_m=DEFAULT_WAVELENGTH_BAND_M,
            n_points=DEFAULT_FREQUENCY_POINTS, modal=None):
    """
    RMS dynamic wheel force per axle, eq. (43), over a wavelength band.

    ``sigma_Qj^2 = (1/pi) * integral G(w) |H_Qj(w)|^2 dw``.

    Parameters
    ----------
    params : VehicleTrackParameters
        The vehicle-track parameters.
    speed_mps : float
        Vehicle speed V [m/s].
    track : str or float
        ORE level preset ('low', 'high') or A [m rad].
    wavelength_band_m : (float, float)
        Irregularity wavelengths included [m].
    n_points : int
        Integration points.
    modal : ModalForceResponse, optional
        A precomputed decomposition of ``params`` (reused across speeds).

    Returns
    -------
    numpy.ndarray
        sigma_Q1..4 [N], shape (4,).

    """
    if modal is None:
        modal = ModalForceResponse.from_parameters(params)
    omega, weights = frequency_grid(speed_mps, wavelength_band_m, n_points)
    delays = np.asarray(params.axle_offsets_m) / speed_mps
    frf = modal.vehicle_response(omega, delays)
    psd = ore_psd_temporal(omega, speed_mps, track)
    return np.sqrt((weights * psd) @ np.abs(frf) ** 2 / np.pi)


def force_psd(params, speed_mps, frequency_hz, track='low',
              wavelength_band_m=DEFAULT_WAVELENGTH_BAND_M, modal=None):
    """
    Predicted one-sided PSD of the dynamic wheel force Delta Q per axle, at a speed.

    The density whose integral over frequency is the variance of eq. (43):
    ``P_j(f) = 2 G(w) |H_Qj(w)|^2`` with ``w = 2 pi f``, so that
    ``integral_0^inf P_j(f) df = (1/pi) integral_0^inf G(w) |H_Qj(w)|^2 dw = sigma_Qj^2``.
    It is the convention of :mod:`vt_dynamics.analysis.spectra` (one-sided, density, a
    variance in N^2 per Hz), so a measured Welch PSD can be laid over it bin by bin.

    The irregularity source synthesises only the wavelength band, so the PSD is zero outside
    ``V / lambda_max <= f <= V / lambda_min`` (edges included).

    Parameters
    ----------
    params : VehicleTrackParameters
        The vehicle-track parameters.
    speed_mps : float
        Vehicle speed V [m/s], > 0.
    frequency_hz : array_like
        Frequencies f [Hz], shape (n,), >= 0 (e.g. the Welch bins k * df).
    track : str or float
        ORE level preset ('low', 'high') or A [m rad].
    wavelength_band_m : (float, float)
        Irregularity wavelengths included [m].
    modal : ModalForceResponse, optional
        A precomputed decomposition of ``params``.

    Returns
    -------
    numpy.ndarray
        PSD of Delta Q1..4 [N^2/Hz], shape (n, 4).

    """
    if not speed_mps > 0.0:
        raise ValueError(f'speed {speed_mps!r} m/s must be positive')
    lam_min, lam_max = wavelength_band_m
    if not 0.0 < lam_min < lam_max:
        raise ValueError(f'wavelength band {wavelength_band_m!r} must satisfy 0 < min < max [m]')
    frequency = np.asarray(frequency_hz, dtype=float).ravel()
    if not np.all(np.isfinite(frequency)) or np.any(frequency < 0.0):
        raise ValueError('frequency_hz must be finite and >= 0 [Hz]')
    result = np.zeros((frequency.size, 4))
    inside = (frequency >= speed_mps / lam_max) & (frequency <= speed_mps / lam_min)
    if not np.any(inside):
        return result
    if modal is None:
        modal = ModalForceResponse.from_parameters(params)
    omega = 2.0 * np.pi * frequency[inside]
    delays = np.asarray(params.axle_offsets_m) / speed_mps
    frf = modal.vehicle_response(omega, delays)
    psd = ore_psd_temporal(omega, speed_mps, track)
    result[inside] = 2.0 * psd[:, None] * (frf.real ** 2 + frf.imag ** 2)
    return result


def sigma_q_direct(params, speed_mps, track='low', wavelength_band_m=DEFAULT_WAVELENGTH_BAND_M,
                   n_points=DEFAULT_FREQUENCY_POINTS):
    """
    Compute :func:`sigma_q` the obvious way: one complex 16-DOF solve per frequency (reference).

    ``(K - w^2 M + i w C) q = E p(w)`` with the axle phases p, then ``H = F_q q + F_eta p``.
    """
    system = assemble_coupled(params)
    omega, weights = frequency_grid(speed_mps, wavelength_band_m, n_points)
    delays = np.asarray(params.axle_offsets_m) / speed_mps
    frf = np.empty((omega.size, 4), dtype=complex)
    for i, w in enumerate(omega):
        phases = np.exp(1j * w * delays)
        dynamic_stiffness = system.stiffness - w * w * system.mass + 1j * w * system.damping
        q = np.linalg.solve(dynamic_stiffness, system.input_matrix @ phases)
        frf[i] = system.force_matrix @ q + system.force_feedthrough @ phases
    psd = ore_psd_temporal(omega, speed_mps, track)
    return np.sqrt((weights * psd) @ np.abs(frf) ** 2 / np.pi)


def sigma_q_sweep(params, speeds_mps, primary_damping_ratios, track='low',
                  wavelength_band_m=DEFAULT_WAVELENGTH_BAND_M, n_points=DEFAULT_FREQUENCY_POINTS):
    """
    sigma_Q1..4 over a grid of speeds and primary damping ratios (Fig. 2 style).

    One FRF evaluation per damping value serves every speed. With the paper's two bending modes
    it runs on the decoupled symmetric and anti-symmetric sets (16 states, 2 excitation modes
    each) instead of the 32-state system, each conjugate pole pair summed as one real
    second-order term in preallocated real arrays: the same FRFs (tested to 1e-8 against the
    per-frequency solve) at about twice the speed of the plain modal sum.

    Returns
    -------
    numpy.ndarray
        [N], shape (n_speeds, n_ratios, 4).

    """
    speeds = np.atleast_1d(np.asarray(speeds_mps, dtype=float))
    ratios = np.atleast_1d(np.asarray(primary_damping_ratios, dtype=float))
    result = np.empty((speeds.size, ratios.size, 4))
    grids = [frequency_grid(speed, wavelength_band_m, n_points) for speed in speeds]
    omega = np.concatenate([grid[0] for grid in grids])
    weighted_psd = np.concatenate([grid[1] * ore_psd_temporal(grid[0], speed, track)
                                   for grid, speed in zip(grids, speeds)]) / np.pi
    offsets = np.asarray(params.axle_offsets_m)
    phases = axle_phases(omega, np.repeat(offsets[None, :] / speeds[:, None], n_points, axis=0))
    decoupled = params.carbody_bending_modes == 2
    if decoupled:
        # Frequency along the rows (see _DecoupledSetResponse), built once for every damping.
        omega_squared = omega * omega
        psd_rows = weighted_psd.reshape(speeds.size, n_points)
        # The excitation modes (33)-(34) of each set, the same for every damping value.
        set_inputs = []
        for rows in ([0, 1], [2, 3]):
            modes = (phases @ EXCITATION_MODES[rows].T).T
            set_inputs.append((np.ascontiguousarray(modes.real),
                               np.ascontiguousarray(modes.imag)))
        feedthrough_real = np.ascontiguousarray((phases.real * -params.k_h).T)
        feedthrough_imag = np.ascontiguousarray((phases.imag * -params.k_h).T)
        real = np.empty((4, omega.size))
        imag = np.empty((4, omega.size))
        workspaces = {}
    for j, ratio in enumerate(ratios):
        varied = params.with_damping_ratios(primary=float(ratio))
        if decoupled:
            np.copyto(real, feedthrough_real)
            np.copyto(imag, feedthrough_imag)
            sets = assemble_decoupled(varied)
            for system, rows, (e_real, e_imag) in zip((sets.symmetric, sets.antisymmetric),
                                                      ([0, 1], [2, 3]), set_inputs):
                response = _DecoupledSetResponse(system, rows)
                if response.pair_form:
                    work = workspaces.get(response.pairs)
                    if work is None:
                        work = workspaces[response.pairs] = _PairWorkspace(response.pairs,
                                                                           omega.size)
                    response.add_response(omega, omega_squared, e_real, e_imag, real, imag,
                                          work)
                else:
                    frf_set = response.response(omega, (e_real + 1j * e_imag).T)
                    real += frf_set.real.T
                    imag += frf_set.imag.T
            power = (real * real + imag * imag).reshape(4, speeds.size, n_points)
            result[:, j] = np.sqrt(np.einsum('fsk,sk->sf', power, psd_rows))
        else:
            frf = ModalForceResponse.from_parameters(varied).vehicle_response(omega,
                                                                              phases=phases)
            power = (weighted_psd[:, None] * (frf.real ** 2 + frf.imag ** 2)).reshape(
                speeds.size, n_points, 4)
            result[:, j] = np.sqrt(power.sum(axis=1))
    return result


@dataclass(frozen=True)
class BestDamping:
    """Result of :func:`best_primary_damping`."""

    primary_damping_ratio: float
    sigma_n: float
    axle: int
    sigma_all_n: tuple


@dataclass(frozen=True)
class DampingSearch:
    """The search of :func:`best_primary_damping`."""

    #: Search interval of zeta_b.
    bounds: tuple = DEFAULT_DAMPING_BOUNDS
    #: Absolute tolerance of the minimiser in zeta_b.
    tolerance: float = 1e-4


def best_primary_damping(params, speed_mps, axle=4, track='low',
                         wavelength_band_m=DEFAULT_WAVELENGTH_BAND_M,
                         n_points=DEFAULT_FREQUENCY_POINTS, search=DampingSearch()):
    """
    Find the primary damping ratio zeta_b minimising sigma_Q of an axle (or the worst axle).

    The curves are flat near the optimum, so a bounded scalar minimiser (Brent) is used rather
    than a grid.

    Parameters
    ----------
    params : VehicleTrackParameters
        The vehicle-track parameters; only the primary damping coefficient is varied.
    speed_mps : float
        Vehicle speed [m/s].
    axle : int or None
        1..4, or None to minimise the largest of the four.
    track, wavelength_band_m, n_points
        As for :func:`sigma_q`.
    search : DampingSearch
        Search interval and tolerance in zeta_b.

    Returns
    -------
    BestDamping

    """
    if axle is not None and axle not in (1, 2, 3, 4):
        raise ValueError(f'axle = {axle!r} must be 1, 2, 3, 4 or None (the worst axle)')
    bounds, tolerance = search.bounds, search.tolerance
    low, high = bounds
    if not 0.0 < low < high:
        raise ValueError(f'bounds = {bounds!r} must satisfy 0 < low < high')

    def objective(ratio):
        sigmas = sigma_q(params.with_damping_ratios(primary=ratio), speed_mps, track,
                         wavelength_band_m, n_points)
        return float(np.max(sigmas) if axle is None else sigmas[axle - 1])

    # Deferred: scipy.optimize takes seconds to import, paid by every node start.

    from scipy.optimize import minimize_scalar
    found = minimize_scalar(objective, bounds=bounds, method='bounded',
                            options={'xatol': tolerance})
    ratio = float(found.x)
    sigmas = sigma_q(params.with_damping_ratios(primary=ratio), speed_mps, track,
                     wavelength_band_m, n_points)
    chosen = int(np.argmax(sigmas)) + 1 if axle is None else axle
    return BestDamping(ratio, float(sigmas[chosen - 1]), chosen, tuple(float(s) for s in sigmas))
