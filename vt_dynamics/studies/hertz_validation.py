"""
The Hertz contact against an independent stiff solver (LSODA) with events on the contact.

Three cases (``test_hertz_validation``, the validation page, the study report):

- ``ore``: the ORE low-level track at 250 km/h: no wheel lifts; the two laws must agree;
- ``joint``: a severe dipped joint (a V of 2 alpha = 25 mrad, 2 m long) at 250 km/h: the
  leading wheel leaves the rail after the joint and lands with an impact;
- ``flat``: the rail-fixed equivalent of a 50 mm wheel flat at 100 km/h: one pass of the
  rounded-flat (haversine) profile of length 50 mm and depth L^2 / (16 R), R = 0.46 m.

The engine runs as the node calls it (one ``push_sample`` per sample, 1 kHz output, the default
substeps). Its model inputs eta_j at every internal step are recorded, and the reference
integrates the same continuous model (:func:`.force_model.output_state_space`, the same Hertz
law) with the same input: piecewise linear in time between the internal steps, which is the
input the trapezoidal rule integrates. ``scipy.integrate.solve_ivp`` (LSODA, rtol 1e-9; 1e-7
on the ORE track) restarts wherever the input's slope changes (no step straddles a kink of
the input) and at every contact event
(a wheel leaving or landing on the rail, located by ``events``), so no step straddles the
kink of the law either. It starts from the engine's own first state.

Why LSODA (ODEPACK's stiff BDF / Adams switching, stepped in compiled code) and not Radau:
the same references to within 1e-7 of each other (``test_hertz_validation`` compares them on
the wheel flat), at a third to a fifth of the CPU time, because scipy's Radau takes each step
in Python (measured: ORE 120 m 41 s against 13 s; the dipped joint 8.1 s against 1.5 s).
``REFERENCE_METHODS`` names both; the study uses the first.
"""

import dataclasses
from dataclasses import dataclass
import functools
import math

import numpy as np
from scipy.integrate import solve_ivp

from vt_dynamics.contract import NANOSECONDS_PER_SECOND

from vt_dynamics.engine.force_model import N_FORCE_OUTPUTS, output_state_space
from vt_dynamics.engine.hertz_contact import HertzLaw, quasi_static_state
from vt_dynamics.studies.isolated_defect import push_samples, v_dip_z_m

#: Output rate of the validation runs [Hz] (the node's default).
OUTPUT_RATE_HZ = 1000.0
#: Wheel radius of the wheel-flat case [m] (a 920 mm wheel).
WHEEL_RADIUS_M = 0.46
#: The reference's integrators (``solve_ivp`` methods): the first is the study's; the other
#: cross-checks it.
REFERENCE_METHODS = ('LSODA', 'Radau')
#: Tolerances of the Contact-loss duration and the landing impact peak against the reference.
DURATION_TOLERANCE = 0.05
PEAK_TOLERANCE = 0.03
#: Tolerance of the force RMS on the ORE track (each law against the other, Hertz vs the
#: reference).
RMS_TOLERANCE = 0.01


def wheel_flat_z_m(chainage_m, centre_m, length_m, radius_m=WHEEL_RADIUS_M):
    """
    Return the rounded wheel flat as a rail profile: a haversine of depth L^2 / (16 R).

    z = -(d / 2) (1 - cos(2 pi (x - x0) / L)) over the flat's length L centred at
    ``centre_m`` (x0 = centre - L / 2), zero elsewhere: the usual model of a worn (rounded)
    flat, the depth d = L^2 / (16 R) being that of a fresh flat's chord. z [m], positive up.
    """
    x = np.asarray(chainage_m, dtype=float)
    depth = length_m * length_m / (16.0 * radius_m)
    phase = 2.0 * np.pi * (x - (centre_m - length_m / 2.0)) / length_m
    inside = np.abs(x - centre_m) <= length_m / 2.0
    return np.where(inside, -0.5 * depth * (1.0 - np.cos(phase)), 0.0)


@dataclass(frozen=True)
class HertzCase:
    """One validation case: the profile, its sampling and the speed."""

    name: str
    label: str
    profile: object
    speed_kmh: float
    spacing_m: float
    length_m: float
    #: Chainage of the defect [m] (None: a random track; the window is then the whole run).
    defect_m: float = None
    #: Relative tolerance of the reference: 1e-9 through lift-offs (the events' instants); 1e-7 on
    #: the ORE track, where 1e-9 moves no force by more than 4e-4 N (40 m measured) at twice the
    #: cost.
    rtol: float = 1e-9


def hertz_case(name, shortened=False):
    """
    Return the validation case ``name``: ``'ore'``, ``'joint'`` or ``'flat'``.

    ``shortened`` cuts the ORE run (the tests' fast tier); the defect runs are short anyway.
    """
    if name == 'ore':
        from vt_dynamics.model.irregularity import synthesise_ore_profile
        length = 300.0 if shortened else 1000.0
        track = synthesise_ore_profile(length + 50.0, seed=7)
        return HertzCase('ore', 'ORE low-level track (B 176, A = 4.032e-7 m rad)',
                         track.evaluate, 250.0, 0.25, length, rtol=1e-7)
    if name == 'joint':
        alpha = 0.01
        return HertzCase('joint', f'dipped joint (V, 2 alpha = {2e3 * alpha:g} mrad, 2 m long)',
                         functools.partial(v_dip_z_m, centre_m=30.0, half_length_m=1.0,
                                           alpha_rad=alpha), 200.0, 0.01, 36.0, 30.0)
    if name == 'flat':
        length = 0.05
        depth = length * length / (16.0 * WHEEL_RADIUS_M)
        return HertzCase('flat', f'wheel flat (rounded, {1e3 * length:g} mm long, '
                         f'{1e3 * depth:.2f} mm deep, rail-fixed equivalent)',
                         functools.partial(wheel_flat_z_m, centre_m=30.0, length_m=length),
                         100.0, 0.001, 31.0, 30.0)
    raise ValueError(f"case {name!r} must be 'ore', 'joint' or 'flat'")


class _RecordingModel:
    """The engine's model, recording its inputs (the eta of every internal step) and start."""

    def __init__(self, model):
        self._model = model
        self.inputs = []
        self.start = None

    def __getattr__(self, name):
        return getattr(self._model, name)

    def start_at_equilibrium(self, eta_m, eta_rate_mps=None):
        """Record the start (eta, rate) and start the model."""
        self.start = (np.array(eta_m, dtype=float), np.array(eta_rate_mps, dtype=float))
        self._model.start_at_equilibrium(eta_m, eta_rate_mps)

    def run(self, eta_m):
        """Record the inputs and run the model."""
        self.inputs.append(np.array(eta_m, dtype=float))
        return self._model.run(eta_m)


@dataclass
class EngineRun:
    """The engine's outputs of a case and the inputs its model saw."""

    stamps_ns: np.ndarray
    forces_n: np.ndarray
    input_times_s: np.ndarray
    inputs_m: np.ndarray
    start: tuple
    substeps: int


def run_engine(params, case, contact, substeps=None):
    """Run the engine over ``case`` one sample at a time (the node's call), recording inputs."""
    from vt_dynamics.engine import DEFAULT_SUBSTEPS, StreamingEngine
    substeps = DEFAULT_SUBSTEPS if substeps is None else int(substeps)
    engine = StreamingEngine(params, rate_hz=OUTPUT_RATE_HZ, substeps=substeps,
                             contact=contact)
    recorder = engine.model = _RecordingModel(engine.model)
    chainage = case.spacing_m * np.arange(int(round(case.length_m / case.spacing_m)) + 1)
    z_up = case.profile(chainage)
    speed = case.speed_kmh / 3.6
    stamps = np.round(chainage / speed * NANOSECONDS_PER_SECOND).astype(np.int64)
    stamps_out, forces_out = push_samples(engine, stamps, chainage, z_up)
    inputs = np.concatenate(recorder.inputs)
    # The first output is the substeps-th input; inputs are one internal step apart.
    first_ns = int(stamps_out[0]) - (substeps - 1) * engine.step_ns
    times = (first_ns + engine.step_ns * np.arange(inputs.shape[0])) / NANOSECONDS_PER_SECOND
    return EngineRun(stamps_out, forces_out, times, inputs, recorder.start,
                     substeps)


def _contact_rhs(params):
    """Return (A, B, C_f, D_f, law): the continuous model's matrices and the law."""
    system = output_state_space(params)
    return (system.a, system.b, system.c[:N_FORCE_OUTPUTS], system.d[:N_FORCE_OUTPUTS],
            HertzLaw.from_params(params))


def stiff_reference(params, run, rtol=1e-9, method=REFERENCE_METHODS[0]):
    """
    Integrate the continuous Hertz model with the engine's inputs; forces at the outputs.

    Returns
    -------
    tuple
        (Q - Q0 at the engine's output stamps [N] shape (n, 4), the contact-loss intervals
        [s] per wheel: a list of four lists of (start, end)).

    """
    a, b, c_f, d_f, law = _contact_rhs(params)
    k_h, delta_0 = law.stiffness_n_per_m, law.static_compression_m
    times, inputs = run.input_times_s, run.inputs_m
    state = quasi_static_state(output_state_space(params), *run.start)
    out_index = np.arange(run.substeps - 1, times.size, run.substeps)
    forces = np.empty((out_index.size, N_FORCE_OUTPUTS))
    in_contact = law.static_compression_m + (c_f @ state + d_f @ inputs[0]) / k_h > 0.0
    intervals = [[] for _ in range(N_FORCE_OUTPUTS)]
    loss_start = [None if contact else times[0] for contact in in_contact]
    atol = rtol * 1e-3
    for first, last in _linear_pieces(times, inputs):
        slope = (inputs[first + 1] - inputs[first]) / (times[first + 1] - times[first])
        eta = _linear_input(inputs[first], slope, times[first])
        wanted = out_index[(out_index > first) & (out_index <= last)]
        step = times[1] - times[0]
        start, t1 = times[first], times[last]
        while True:
            events = [_contact_event(c_f, d_f, eta, j, k_h, delta_0, in_contact[j])
                      for j in range(N_FORCE_OUTPUTS)]
            t_eval = np.union1d(times[wanted][times[wanted] > start], [t1])
            solution = solve_ivp(_rhs(a, b, c_f, d_f, eta, law), (start, t1), state,
                                 method=method, jac=_jacobian(a, b, c_f, d_f, eta, law),
                                 rtol=rtol, atol=atol, events=events, t_eval=t_eval)
            if solution.status < 0:
                raise RuntimeError(f'{method} failed at t = {start} s: {solution.message}')
            for t, x in zip(solution.t, np.reshape(solution.y, (state.size, -1)).T):
                index = int(round((t - times[0]) / step))
                if index % run.substeps == run.substeps - 1 and index > first:
                    s = (c_f @ x + d_f @ eta(t)) / k_h
                    forces[index // run.substeps] = law.dynamic_force_n(s)
            if solution.status == 0:
                state = solution.y[:, -1]
                break
            hit = next(j for j, hits in enumerate(solution.t_events) if hits.size)
            state, start = solution.y_events[hit][0], float(solution.t_events[hit][0])
            for j, hits in enumerate(solution.t_events):  # a wheel left or landed: restart
                if hits.size:
                    in_contact[j] = not in_contact[j]
                    if in_contact[j]:
                        intervals[j].append((loss_start[j], float(hits[0])))
                    else:
                        loss_start[j] = float(hits[0])
    if (0 in out_index):
        s = (c_f @ quasi_static_state(output_state_space(params), *run.start)
             + d_f @ inputs[0]) / k_h
        forces[0] = law.dynamic_force_n(s)
    for j, begun in enumerate(loss_start):
        if not in_contact[j]:
            intervals[j].append((begun, float(times[-1])))
    return forces, intervals


def _linear_pieces(times, inputs):
    """
    Split the internal steps into runs over which the input is one straight line.

    Returns (first, last) index pairs: the input is linear in time from ``times[first]`` to
    ``times[last]``. A new piece starts wherever the slope of any wheel's input changes by
    more than round-off, so no step of the reference straddles a kink of the input.
    """
    slopes = np.diff(inputs, axis=0) / np.diff(times)[:, None]
    scale = np.max(np.abs(slopes)) if slopes.size else 0.0
    change = np.any(np.abs(np.diff(slopes, axis=0)) > 1e-9 * scale + 1e-15, axis=1)
    edges = np.concatenate([[0], np.flatnonzero(change) + 1, [times.size - 1]])
    return list(zip(edges[:-1].tolist(), edges[1:].tolist()))


def _linear_input(eta_start, slope, t_start):
    return lambda t: eta_start + slope * (t - t_start)


def _rhs(a, b, c_f, d_f, eta, law):
    k_h, q0, delta_0 = law.stiffness_n_per_m, law.static_load_n, law.static_compression_m

    def rhs(t, x):
        u = eta(t)
        s = (c_f @ x + d_f @ u) / k_h
        remainder = law.total_force_n(delta_0 + s) - q0 - k_h * s
        return a @ x + b @ (u - remainder / k_h)
    return rhs


def _jacobian(a, b, c_f, d_f, eta, law):
    k_h, delta_0 = law.stiffness_n_per_m, law.static_compression_m
    gain = 1.5 * law.coefficient_n_per_m15

    def jacobian(t, x):
        s = (c_f @ x + d_f @ eta(t)) / k_h
        slope = gain * np.sqrt(np.maximum(delta_0 + s, 0.0)) - k_h  # dr/ds
        return a - (b * (slope / k_h)) @ (c_f / k_h)
    return jacobian


def _contact_event(c_f, d_f, eta, wheel, k_h, delta_0, in_contact):
    def event(t, x):
        return delta_0 + (c_f[wheel] @ x + d_f[wheel] @ eta(t)) / k_h
    event.terminal = True
    # In contact the compression can only fall through zero, in flight only rise.
    event.direction = -1.0 if in_contact else 1.0
    return event


@dataclass(frozen=True)
class LawFigures:
    """What one law (or the reference) gives for the leading wheel of a case."""

    rms_n: float
    loss_duration_s: float
    landing_peak_n: float


def figures(stamps_ns, forces_n, static_load_n, rate_hz=OUTPUT_RATE_HZ, wheel=0):
    """
    Figures of the leading wheel at the output instants.

    ``loss_duration_s``: the output samples with no contact force (total Q0 + dQ <= 0) times
    the output period; ``landing_peak_n``: the largest total force Q0 + dQ after the first
    such sample (NaN without one); ``rms_n``: the RMS of dQ.
    """
    dq = np.asarray(forces_n)[:, wheel]
    total = static_load_n + dq
    lost = np.flatnonzero(total <= 0.0)
    peak = float(np.max(total[lost[0]:])) if lost.size else math.nan
    return LawFigures(float(np.sqrt(np.mean(dq * dq))), lost.size / rate_hz, peak)


def compare_case(params, name, shortened=False, rtol=None, substeps=None, length_m=None,
                 method=REFERENCE_METHODS[0]):
    """
    Run a case through both laws and the reference (``length_m``: cut the run to that).

    ``method``: the reference's integrator, one of :data:`REFERENCE_METHODS`.

    Returns
    -------
    dict
        ``case`` (:class:`HertzCase`), ``linear``, ``hertz``, ``reference``
        (:class:`LawFigures`), ``reference_intervals_s`` (the located contact-loss intervals
        of the leading wheel), and the runs' ``stamps_ns`` and forces.

    """
    case = hertz_case(name, shortened)
    if length_m is not None:
        case = dataclasses.replace(case, length_m=float(length_m))
    hertz = run_engine(params, case, 'hertz', substeps)
    linear = run_engine(params, case, 'linear', substeps)
    if not np.array_equal(hertz.stamps_ns, linear.stamps_ns):
        raise RuntimeError('the two laws gave different output instants')
    reference, intervals = stiff_reference(params, hertz, case.rtol if rtol is None else rtol,
                                           method)
    q0 = float(params.static_wheel_load_n)
    return {'case': case, 'linear': figures(linear.stamps_ns, linear.forces_n, q0),
            'hertz': figures(hertz.stamps_ns, hertz.forces_n, q0),
            'reference': figures(hertz.stamps_ns, reference, q0),
            'reference_intervals_s': intervals[0], 'stamps_ns': hertz.stamps_ns,
            'hertz_n': hertz.forces_n, 'linear_n': linear.forces_n, 'reference_n': reference}
