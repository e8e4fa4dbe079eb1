"""
Vertical carbody accelerations: outputs of the same coupled model as the wheel forces.

The carbody is the free-free beam of :mod:`.carbody`; its vertical displacement at a point a
distance ``s`` ahead of the carbody centre is, with the coordinates of :func:`.assembly.dof_names`,

    w(s) = z_c + s * theta_c + sum_n X_n(L/2 + s) T_n,

positive downwards (the paper's convention), with theta_c positive when the front goes down
(so the front pivot, bogie 1 above axles 1 and 2, moves by z_c + a_c theta_c, as in the
secondary-suspension element of :func:`.assembly.assemble_coupled`) and X_n the unnormalised
mode shapes (10) with x measured from the rear end. The acceleration is w''(s): in the frequency
domain ``-omega^2 w``, in the state space the velocity rows of ``x' = A x + B u``, so that
``y = C x + D u`` with ``C = S A[n:]`` and ``D = S B[n:]`` (S maps q to w). B reaches only the
wheelset and track rows, so D is zero for the carbody.

Frequency-domain RMS: the ORE integral of the wheel forces, eq. (43), with the acceleration FRF
in place of the force FRF, ``sigma_a^2 = (1/pi) integral G(w) |H_a(w)|^2 dw``.
"""

import numpy as np

from vt_dynamics.model.assembly import assemble_coupled
from vt_dynamics.model.carbody import bending_modes
from vt_dynamics.model.frequency import DEFAULT_FREQUENCY_POINTS, frequency_grid
from vt_dynamics.model.ore import DEFAULT_WAVELENGTH_BAND_M, ore_psd_temporal
from vt_dynamics.model.state_space import continuous_state_space, discretise_bilinear, StateSpace

#: The named points of the carbody: above the front pivot, the centre, above the rear pivot.
CARBODY_POINTS = ('front_pivot', 'centre', 'rear_pivot')


def carbody_point_offsets_m(params, points=CARBODY_POINTS):
    """
    Distances of carbody points ahead of the carbody centre [m].

    Parameters
    ----------
    params : VehicleTrackParameters
        The vehicle-track parameters.
    points : sequence of str or float
        Names of :data:`CARBODY_POINTS` (front pivot ``+a_c``, centre 0, rear pivot ``-a_c``)
        or distances ahead of the centre [m], within the carbody ``|s| <= L/2``.

    Returns
    -------
    numpy.ndarray
        s [m], shape (n_points,).

    """
    a_c = params.carbody_semi_wheelbase_m
    named = {'front_pivot': a_c, 'centre': 0.0, 'rear_pivot': -a_c}
    offsets = []
    for point in points:
        if isinstance(point, str):
            if point not in named:
                raise ValueError(f'carbody point {point!r} is not one of {CARBODY_POINTS} '
                                 'or a distance ahead of the centre [m]')
            offsets.append(named[point])
        else:
            value = float(point)
            if not abs(value) <= params.carbody_length_m / 2.0:
                raise ValueError(f'carbody point {point!r} m lies outside the carbody '
                                 f'(|s| <= L/2 = {params.carbody_length_m / 2.0!r} m)')
            offsets.append(value)
    if not offsets:
        raise ValueError('points must name at least one carbody point')
    return np.asarray(offsets, dtype=float)


def carbody_displacement_map(params, points=CARBODY_POINTS):
    """
    Matrix S with w(s_i) = S q: the carbody vertical displacement at each point.

    Returns
    -------
    numpy.ndarray
        Shape (n_points, n_dof) [m per unit coordinate], in the coordinates of
        :func:`.assembly.dof_names`.

    """
    offsets = carbody_point_offsets_m(params, points)
    modes = bending_modes(params)
    names = assemble_coupled(params).dof_names
    index = {name: i for i, name in enumerate(names)}
    selection = np.zeros((offsets.size, len(names)))
    selection[:, index['carbody_bounce']] = 1.0
    selection[:, index['carbody_pitch']] = offsets
    for mode in modes:
        column = index[f'carbody_bending_{mode.paper_index}']
        selection[:, column] = mode.shape(params.carbody_length_m / 2.0 + offsets)
    return selection


def carbody_acceleration_state_space(params, points=CARBODY_POINTS):
    """
    Continuous state space of the coupled system with the carbody accelerations as outputs.

    The same A and B as :func:`.state_space.continuous_state_space` (inputs eta_1..4 [m,
    positive down]); the outputs are the vertical accelerations [m/s^2, positive down] at the
    points: ``C = S A[n:]``, ``D = S B[n:]`` (zero).

    Returns
    -------
    StateSpace
        A (2n, 2n), B (2n, 4), C (n_points, 2n), D (n_points, 4).

    """
    forces = continuous_state_space(params)
    selection = carbody_displacement_map(params, points)
    n = selection.shape[1]
    return StateSpace(forces.a, forces.b, selection @ forces.a[n:], selection @ forces.b[n:])


def carbody_acceleration_frf(params, speed_mps, frequency_hz, points=CARBODY_POINTS):
    """
    Acceleration per unit irregularity at the carbody centre, one complex solve per frequency.

    ``(K - w^2 M + i w C) q = E p(w)`` with the axle phases ``p_j = exp(i w s_j / V)`` (axle j
    a distance s_j ahead of the centre meets the irregularity earlier), then ``a = -w^2 S q``.

    Parameters
    ----------
    params, speed_mps : VehicleTrackParameters, float
        The vehicle-track parameters and the vehicle speed V [m/s], > 0.
    frequency_hz : array_like
        Frequencies f [Hz], shape (n_freq,).
    points : sequence of str or float
        See :func:`carbody_point_offsets_m`.

    Returns
    -------
    numpy.ndarray
        H_a [(m/s^2)/m], complex, shape (n_freq, n_points).

    """
    if not speed_mps > 0.0:
        raise ValueError(f'speed {speed_mps!r} m/s must be positive')
    system = assemble_coupled(params)
    selection = carbody_displacement_map(params, points)
    delays = np.asarray(params.axle_offsets_m) / speed_mps
    omega = 2.0 * np.pi * np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    frf = np.empty((omega.size, selection.shape[0]), dtype=complex)
    for i, w in enumerate(omega):
        phases = np.exp(1j * w * delays)
        dynamic_stiffness = system.stiffness - w * w * system.mass + 1j * w * system.damping
        q = np.linalg.solve(dynamic_stiffness, system.input_matrix @ phases)
        frf[i] = -w * w * (selection @ q)
    return frf


def carbody_acceleration_psd(params, speed_mps, frequency_hz, track='low',
                             wavelength_band_m=DEFAULT_WAVELENGTH_BAND_M, points=CARBODY_POINTS):
    """
    Predicted one-sided PSD of the carbody accelerations, ``P(f) = 2 G(w) |H_a(w)|^2``.

    The convention of :func:`.frequency.force_psd` (its integral over f is the variance of the
    ORE integral); zero outside ``V / lambda_max <= f <= V / lambda_min``.

    Returns
    -------
    numpy.ndarray
        [(m/s^2)^2/Hz], shape (n_freq, n_points).

    """
    lam_min, lam_max = wavelength_band_m
    if not 0.0 < lam_min < lam_max:
        raise ValueError(f'wavelength band {wavelength_band_m!r} must satisfy 0 < min < max [m]')
    frequency = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    if not np.all(np.isfinite(frequency)) or np.any(frequency < 0.0):
        raise ValueError('frequency_hz must be finite and >= 0 [Hz]')
    n_points = carbody_point_offsets_m(params, points).size
    result = np.zeros((frequency.size, n_points))
    inside = (frequency >= speed_mps / lam_max) & (frequency <= speed_mps / lam_min)
    if np.any(inside):
        frf = carbody_acceleration_frf(params, speed_mps, frequency[inside], points)
        psd = ore_psd_temporal(2.0 * np.pi * frequency[inside], speed_mps, track)
        result[inside] = 2.0 * psd[:, None] * np.abs(frf) ** 2
    return result


def predicted_acceleration_spectrum(params, speed_mps, track='low',
                                    wavelength_band_m=DEFAULT_WAVELENGTH_BAND_M,
                                    points=CARBODY_POINTS, n_points=DEFAULT_FREQUENCY_POINTS):
    """
    Predict the acceleration PSD on the log grid of the sigma integral (43).

    Returns
    -------
    frequency_hz : numpy.ndarray
        Shape (n_points,), spanning ``V / lambda_max .. V / lambda_min``.
    psd : numpy.ndarray
        [(m/s^2)^2/Hz], shape (n_points, n_carbody_points): integrate it over frequency_hz
        (trapezoidal rule) for the variance, or weight it first (:mod:`..analysis.comfort`).

    """
    omega, _ = frequency_grid(speed_mps, wavelength_band_m, n_points)
    frequency = omega / (2.0 * np.pi)
    return frequency, carbody_acceleration_psd(params, speed_mps, frequency, track,
                                               wavelength_band_m, points)


def carbody_acceleration_rms(params, speed_mps, track='low',
                             wavelength_band_m=DEFAULT_WAVELENGTH_BAND_M, points=CARBODY_POINTS,
                             n_points=DEFAULT_FREQUENCY_POINTS):
    """
    RMS vertical carbody acceleration per point by the ORE integral of eq. (43).

    ``sigma_a^2 = (1/pi) integral G(w) |H_a(w)|^2 dw`` on the log-spaced grid of
    :func:`.frequency.sigma_q`.

    Parameters
    ----------
    params, speed_mps, track, wavelength_band_m
        As for :func:`.frequency.sigma_q`.
    points : sequence of str or float
        See :func:`carbody_point_offsets_m`.
    n_points : int
        Integration points.

    Returns
    -------
    numpy.ndarray
        sigma_a [m/s^2], shape (n_carbody_points,).

    """
    omega, weights = frequency_grid(speed_mps, wavelength_band_m, n_points)
    frf = carbody_acceleration_frf(params, speed_mps, omega / (2.0 * np.pi), points)
    psd = ore_psd_temporal(omega, speed_mps, track)
    return np.sqrt((weights * psd) @ np.abs(frf) ** 2 / np.pi)


def simulate_carbody_acceleration(params, profile, speed_mps, duration_s, rate_hz=1000.0,
                                  points=CARBODY_POINTS, start_chainage_m=None):
    """
    Run the Tustin-discretised acceleration state space over an irregularity profile.

    The leading axle starts at ``start_chainage_m`` (default: the vehicle's length into the
    profile) and runs at constant speed; axle j's input is the profile evaluated exactly at its
    own chainage (``eta = -z``, positive down), so no interpolation enters. The discretisation
    is the engine's, :func:`.state_space.discretise_bilinear` at ``rate_hz``, and the state
    starts at the quasi-static equilibrium of the first input and its rate (as the engine does).

    Parameters
    ----------
    params : VehicleTrackParameters
        The vehicle-track parameters.
    profile : OreProfile
        A synthesised profile (:func:`.irregularity.synthesise_ore_profile`), z positive up.
    speed_mps : float
        Vehicle speed V [m/s], > 0.
    duration_s : float
        Simulated time [s]; the run must stay within the profile.
    rate_hz : float
        Step rate [Hz].
    points : sequence of str or float
        See :func:`carbody_point_offsets_m`.
    start_chainage_m : float, optional
        Chainage of the leading axle at t = 0 [m].

    Returns
    -------
    time_s : numpy.ndarray
        Shape (n_steps,).
    acceleration_mps2 : numpy.ndarray
        Vertical accelerations [m/s^2, positive down], shape (n_steps, n_points).

    """
    from scipy.signal import dlsim  # deferred: scipy.signal is slow to import
    if not speed_mps > 0.0 or not duration_s > 0.0 or not rate_hz > 0.0:
        raise ValueError('speed_mps, duration_s and rate_hz must be positive')
    dt = 1.0 / float(rate_hz)
    distances = np.asarray(params.axle_distances_behind_front_m)
    start = distances[-1] + 1.0 if start_chainage_m is None else float(start_chainage_m)
    n_steps = int(round(duration_s * rate_hz))
    spacing = speed_mps * dt
    eta = np.empty((n_steps, 4))
    for j, distance in enumerate(distances):
        _, z = profile.sample_uniform(spacing, n_steps * spacing - 0.5 * spacing,
                                      start - distance)
        eta[:, j] = -z[:n_steps]
    continuous = carbody_acceleration_state_space(params, points)
    discrete = discretise_bilinear(continuous, dt)
    # Quasi-static start: q from the static equilibrium of eta[0], q' from that of its rate.
    n = continuous.n_states // 2
    static_map = -np.linalg.solve(continuous.a[n:, :n], continuous.b[n:])
    rate = (eta[1] - eta[0]) / dt
    physical = np.concatenate([static_map @ eta[0], static_map @ rate])
    x0 = physical - 0.5 * dt * continuous.a @ physical - 0.5 * dt * (continuous.b @ eta[0])
    _, acceleration, _ = dlsim((discrete.a, discrete.b, discrete.c, discrete.d, dt), eta,
                               x0=x0)
    return np.arange(n_steps) * dt, acceleration
