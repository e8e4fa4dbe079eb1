"""
Isolated defects (a dipped joint, a cosine dip) and the P2 force: engine, reference, formula.

The P2 force is the wheel/rail force peak after a 100 Hz low-pass: the wheelset bouncing on the
track after a dipped joint. Three ways to get it, compared in ``test_isolated_defect`` and the
study report:

- :func:`engine_dip_forces`: the engine as the node calls it (``push_sample``, one at a time),
  the profile sampled at ``spacing_m`` and interpolated by the engine's spline;
- :func:`reference_forces`: a stiff integration (``scipy.integrate.solve_ivp``, Radau, rtol
  1e-8 in the tests and the study: 1e-6 moves P2 by less than 1e-5) of the same continuous
  state space with the exact profile under each wheel, integrated piece by piece between the
  instants where an input has a kink;
- :func:`jenkins_p2_n`: the Jenkins et al. (1974) formula with the model's own per-wheel
  unsprung mass and track (see :func:`jenkins_track_per_wheel`).

Both signals go through the same low-pass, :func:`p2_lowpass` (a zero-phase 4th-order
Butterworth, ``scipy.signal.sosfiltfilt``), sampled at the same instants.
"""

import functools
import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.signal import butter, sosfiltfilt

from vt_dynamics.contract import NANOSECONDS_PER_SECOND

from vt_dynamics.model.irregularity import cosine_dip
from vt_dynamics.model.state_space import continuous_state_space

#: Cut-off of the P2 low-pass [Hz] (the usual definition of P2: below 100 Hz).
P2_CUTOFF_HZ = 100.0
#: Order of the Butterworth low-pass (run forwards and backwards: zero phase, order doubled).
P2_FILTER_ORDER = 4
#: The dipped joint of the study and the tests: half the joint angle [rad] and half length [m].
JOINT_ALPHA_RAD = 0.005
JOINT_HALF_LENGTH_M = 1.0
#: Chainage of the defect's centre [m]: the whole vehicle (21.6 m) is on level track before.
DEFECT_CENTRE_M = 30.0
#: Length of profile the runs publish [m].
RUN_LENGTH_M = 40.0
#: Sample spacing of the defect runs [m]: fine enough that the engine's spline of the samples
#: is the exact V to 0.03 % in P2 (0.25 m rounds the kink off: P2 8 % high at any rate).
FINE_SPACING_M = 0.01


def v_dip_z_m(chainage_m, centre_m, half_length_m, alpha_rad):
    """
    Return a dipped joint: a V of total angle 2 alpha, z = -alpha (half_length - |x - c|).

    Each rail end slopes down by ``alpha`` [rad] towards the joint at ``centre_m``; the V is
    ``2 half_length_m`` long and ``alpha half_length_m`` deep. Returns z [m], positive up.
    """
    x = np.asarray(chainage_m, dtype=float)
    return -alpha_rad * np.clip(half_length_m - np.abs(x - centre_m), 0.0, None)


def v_dip_breakpoints(centre_m, half_length_m, alpha_rad):
    """Return the V's kinks (chainage [m], z [m], positive up): start, joint, end."""
    x = np.array([centre_m - half_length_m, centre_m, centre_m + half_length_m])
    return x, v_dip_z_m(x, centre_m, half_length_m, alpha_rad)


def p2_lowpass(forces_n, rate_hz, cutoff_hz=P2_CUTOFF_HZ):
    """Zero-phase Butterworth low-pass of forces sampled at ``rate_hz``, along axis 0."""
    sos = butter(P2_FILTER_ORDER, cutoff_hz, btype='low', fs=rate_hz, output='sos')
    return sosfiltfilt(sos, np.asarray(forces_n, dtype=float), axis=0)


def reference_forces(params, times_s, profile, speed_mps, front_start_m, kinks_m=(),
                     rtol=1e-9):
    """
    Integrate the continuous model stiffly over the defect; forces at ``times_s``.

    Parameters
    ----------
    params : VehicleTrackParameters
        The model's parameters.
    times_s : array_like
        Output instants [s], increasing; the vehicle is at rest on level track at
        ``times_s[0]`` (no wheel on the defect yet).
    profile : callable
        z(x) [m, positive up] of chainage arrays, exact (e.g. :func:`v_dip_z_m` bound).
    speed_mps : float
        Constant speed [m/s].
    front_start_m : float
        Leading axle's chainage at t = 0 [m]; at time t it is ``front_start_m + speed t``.
    kinks_m : sequence of float
        Chainages where the profile's slope jumps: the integration restarts whenever a wheel
        crosses one, so no step straddles a kink of the input.
    rtol : float
        Relative tolerance of Radau (absolute tolerances scale with it).

    Returns
    -------
    numpy.ndarray
        Delta Q per wheel [N], shape (len(times_s), n_out).

    """
    system = continuous_state_space(params)
    a, b, c, d = system.a, system.b, system.c, system.d
    distances = np.asarray(params.axle_distances_behind_front_m)
    times = np.asarray(times_s, dtype=float)

    def eta(t):
        # The model's eta is positive downwards.
        return -profile(front_start_m + speed_mps * np.asarray(t)[..., None] - distances)

    breaks = {float(times[0]), float(times[-1])}
    for kink in kinks_m:
        for distance in distances:
            t_kink = (kink + distance - front_start_m) / speed_mps
            if times[0] < t_kink < times[-1]:
                breaks.add(float(t_kink))
    edges = sorted(breaks)
    state = np.zeros(a.shape[0])
    forces = np.empty((times.size, c.shape[0]))
    # Displacements ~ 1e-3 m, velocities ~ 1e-1 m/s: absolute tolerances well below both.
    atol = rtol * 1e-3
    for start, end in zip(edges[:-1], edges[1:]):
        index = np.flatnonzero((times >= start) & (times < end))
        # The segment's end is evaluated too: it is where the next segment starts.
        t_eval = np.append(times[index], end)
        solution = solve_ivp(lambda t, x: a @ x + b @ eta(t), (start, end), state,
                             method='Radau', jac=a, rtol=rtol, atol=atol, t_eval=t_eval)
        if not solution.success:
            raise RuntimeError(f'Radau failed on [{start}, {end}] s: {solution.message}')
        forces[index] = solution.y[:, :-1].T @ c.T + eta(times[index]) @ d.T
        state = solution.y[:, -1]
    if times[-1] == edges[-1]:
        forces[-1] = c @ state + d @ eta(times[-1])
    return forces


def engine_dip_forces(params, profile, speed_mps, spacing_m=FINE_SPACING_M,
                      length_m=RUN_LENGTH_M, rate_hz=1000.0, substeps=None):
    """
    Run the engine, one sample at a time, over a profile sampled every ``spacing_m`` from 0.

    One ``push_sample`` per sample, as the node does; the leading axle is at chainage 0 at
    stamp 0 and moves at ``speed_mps``.

    Returns
    -------
    tuple of numpy.ndarray
        (output stamps [ns] int64 shape (n,), forces [N] shape (n, n_out)).

    """
    # Imported here: the engine module is the package's hub, this module one of its users.
    from vt_dynamics.engine import DEFAULT_SUBSTEPS, StreamingEngine
    engine = StreamingEngine(params, rate_hz=rate_hz,
                             substeps=DEFAULT_SUBSTEPS if substeps is None else substeps)
    chainage = spacing_m * np.arange(int(round(length_m / spacing_m)) + 1)
    z_up = profile(chainage)
    stamps = np.round(chainage / speed_mps * NANOSECONDS_PER_SECOND).astype(np.int64)
    return push_samples(engine, stamps, chainage, z_up)


def push_samples(engine, stamps_ns, chainage_m, z_up_m):
    """Feed samples one at a time (the node's live path); return (stamps [ns], forces [N])."""
    out_stamps, out_forces = [], []
    for stamp, x, z in zip(stamps_ns.tolist(), chainage_m.tolist(), z_up_m.tolist()):
        output = engine.push_sample(stamp, x, z)
        if output.stamps_ns.size:
            out_stamps.append(output.stamps_ns)
            out_forces.append(output.forces_n)
    return np.concatenate(out_stamps), np.concatenate(out_forces)


def defect_case(kind):
    """
    Return the defect of the study and the tests: (profile z(x) [m], kinks [m], label).

    ``'joint'``: a dipped joint, a V of total angle 2 alpha = 10 mrad, 2 m long (5 mm deep),
    at chainage 30 m. ``'cosine'``: the irregularity source's cosine dip, 2 m long and 5 mm
    deep, at the same place (smooth: no kink).
    """
    if kind == 'joint':
        return (functools.partial(v_dip_z_m, centre_m=DEFECT_CENTRE_M,
                                  half_length_m=JOINT_HALF_LENGTH_M, alpha_rad=JOINT_ALPHA_RAD),
                tuple(v_dip_breakpoints(DEFECT_CENTRE_M, JOINT_HALF_LENGTH_M,
                                        JOINT_ALPHA_RAD)[0]),
                f'dipped joint (V, 2 alpha = {2e3 * JOINT_ALPHA_RAD:g} mrad, '
                f'{2 * JOINT_HALF_LENGTH_M:g} m long)')
    if kind == 'cosine':
        return (functools.partial(cosine_dip, centre_m=DEFECT_CENTRE_M,
                                  length_m=2 * JOINT_HALF_LENGTH_M,
                                  depth_m=JOINT_ALPHA_RAD * JOINT_HALF_LENGTH_M), (),
                f'cosine dip ({2 * JOINT_HALF_LENGTH_M:g} m long, '
                f'{1e3 * JOINT_ALPHA_RAD * JOINT_HALF_LENGTH_M:g} mm deep)')
    raise ValueError(f"defect kind {kind!r} must be 'joint' or 'cosine'")


def defect_window(stamps_ns, speed_mps):
    """Select outputs from 1 m before the defect reaches the leading axle to 80 ms after."""
    t_s = np.asarray(stamps_ns) / NANOSECONDS_PER_SECOND
    start = (DEFECT_CENTRE_M - JOINT_HALF_LENGTH_M - 1.0) / speed_mps
    end = (DEFECT_CENTRE_M + JOINT_HALF_LENGTH_M) / speed_mps + 0.08
    return (t_s > start) & (t_s < end)


def p2_of(forces_n, rate_hz, wheel=0):
    """P2 [N]: the peak of the low-passed dynamic force of ``wheel`` (0: the leading one)."""
    return float(np.max(p2_lowpass(forces_n, rate_hz)[:, wheel]))


#: Relative tolerance of the Radau reference of :func:`compare_p2`.
COMPARE_RTOL = 1e-8


def compare_p2(params, kind='joint', speed_mps=250.0 / 3.6, substeps=None, rate_hz=1000.0,
               spacing_m=FINE_SPACING_M, reference=None):
    """
    Compute the leading wheel's P2 by the engine (as the node calls it) and by Radau.

    Both at the engine's output instants in :func:`defect_window`, through the same
    :func:`p2_lowpass`. ``reference`` (forces at those instants, from an earlier call at the
    same rate) saves the integration; otherwise it is integrated with rtol
    :data:`COMPARE_RTOL`.

    Returns
    -------
    dict
        ``model_p2_n``, ``reference_p2_n`` (dynamic parts, without P0), ``error`` (model /
        reference - 1), ``stamps_ns``, ``model_n``, ``reference_n`` (the windowed forces).

    """
    profile, kinks, _ = defect_case(kind)
    stamps, forces = engine_dip_forces(params, profile, speed_mps, spacing_m,
                                       rate_hz=rate_hz, substeps=substeps)
    keep = defect_window(stamps, speed_mps)
    stamps, forces = stamps[keep], forces[keep]
    if reference is None:
        reference = reference_forces(params, stamps / NANOSECONDS_PER_SECOND, profile,
                                     speed_mps, 0.0, kinks, rtol=COMPARE_RTOL)
    model_p2, reference_p2 = p2_of(forces, rate_hz), p2_of(reference, rate_hz)
    return {'model_p2_n': model_p2, 'reference_p2_n': reference_p2,
            'error': model_p2 / reference_p2 - 1.0, 'stamps_ns': stamps, 'model_n': forces,
            'reference_n': reference}


def jenkins_track_per_wheel(params):
    """
    Per-wheel unsprung mass and equivalent track of the model for the Jenkins formula.

    The model has one track mass per axle on a foundation of 2 k_zr, 2 c_zr, carrying both
    wheels of the axle; per wheel that is half of each: Mu = m_w / 2, Mt = m_r / 2,
    Kt = k_zr, Ct = c_zr. The contact spring (k_H, in series and 18 times stiffer than Kt) is
    left out, as the formula has none.

    Returns
    -------
    dict
        ``unsprung_mass_kg``, ``track_mass_kg``, ``track_stiffness_n_per_m``,
        ``track_damping_ns_per_m`` (per wheel).

    """
    return {
        'unsprung_mass_kg': params.wheelset_mass_kg / 2.0,
        'track_mass_kg': params.track_mass_kg / 2.0,
        'track_stiffness_n_per_m': params.k_zr,
        'track_damping_ns_per_m': params.c_zr,
    }


def jenkins_p2_n(params, alpha_rad, speed_mps, static_load_n=None):
    """
    Return the Jenkins et al. (1974) P2 per wheel with the model's own masses and track [N].

    P2 = P0 + 2 alpha V sqrt(Mu / (Mu + Mt)) [1 - pi Ct / (4 sqrt(Kt (Mu + Mt)))] sqrt(Kt Mu),
    with Mu, Mt, Kt, Ct from :func:`jenkins_track_per_wheel`; ``alpha_rad`` is half the total
    joint angle 2 alpha, P0 defaults to the model's static wheel load. Returns (P2, P2 - P0).
    """
    track = jenkins_track_per_wheel(params)
    mu, mt = track['unsprung_mass_kg'], track['track_mass_kg']
    kt, ct = track['track_stiffness_n_per_m'], track['track_damping_ns_per_m']
    p0 = params.static_wheel_load_n if static_load_n is None else float(static_load_n)
    dynamic = (2.0 * alpha_rad * speed_mps * math.sqrt(mu / (mu + mt))
               * (1.0 - math.pi * ct / (4.0 * math.sqrt(kt * (mu + mt)))) * math.sqrt(kt * mu))
    return p0 + dynamic, dynamic
