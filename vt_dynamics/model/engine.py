"""
The streaming engine: irregularity samples in, per-axle dynamic wheel forces out.

The live node, the offline bag processor and the tests all drive this one class, so their
numbers cannot drift apart::

    samples (stamp, chainage, z) -> ProfileWindow -> eta_j(t_k) -> DiscreteForceModel -> dQ_1..4

- Time follows the input stamps: output step k of a synchronised segment is at
  ``t_k = t_origin + k * dt`` (integer nanoseconds), where ``t_origin`` is the stamp of the
  segment's first sample. The same input gives the same output however fast it arrives.
- The leading axle's chainage at time t is the piecewise-linear interpolation of the
  (stamp, chainage) pairs, so a change of speed never makes any axle's input jump. Axle j sits
  a fixed distance behind it.
- The profile between samples is a streaming C2 cubic spline: a kinked (linear) interpolant
  excites the stiff wheelset-track modes and inflates the force RMS, and even a C1 cubic leaves
  it 1.6 % high at 300 km/h. The spline needs ``SPLINE_LAG_SAMPLES + 1`` samples of look-ahead:
  that is the engine's inherent latency.
- Nothing is output until the profile covers the whole vehicle; the model then starts from the
  static equilibrium of the first input, so no start-up step is injected.
- Bad samples are rejected and counted by kind; a gap starts a clean re-synchronisation.
"""

import bisect
from dataclasses import dataclass, field
import math

import numpy as np

from vt_dynamics.contract import NANOSECONDS_PER_SECOND
from .state_space import continuous_state_space, discretise_bilinear

#: Kinds of rejected samples, as counted and reported.
REJECTION_KINDS = (
    'non_finite',
    'implausible_irregularity',
    'stamp_backwards',
    'chainage_backwards',
    'chainage_repeated',
    'speed_out_of_range',
)
#: Accepted samples that start a new synchronised segment.
RESYNC_KINDS = ('gap',)
#: Counted in samples, not events: input that never reached the engine (a transport loss
#: reported by :meth:`StreamingEngine.mark_input_lost`); the next sample re-synchronises.
INPUT_LOST = 'input_lost'


class EngineError(ValueError):
    """Invalid engine configuration (rate, limits)."""


@dataclass(frozen=True)
class InputLimits:
    """
    Plausibility limits for incoming irregularity samples.

    Attributes
    ----------
    max_irregularity_m : float
        Largest accepted |z| [m].
    max_speed_mps : float
        Largest accepted implied speed between consecutive samples [m/s].
    max_gap_m : float
        A chainage step above this starts a re-synchronisation [m].
    max_gap_s : float
        A time step above this starts a re-synchronisation [s].

    """

    max_irregularity_m: float = 0.1
    max_speed_mps: float = 120.0
    max_gap_m: float = 5.0
    max_gap_s: float = 2.0

    def __post_init__(self):
        """Check every limit is positive and finite."""
        for name in ('max_irregularity_m', 'max_speed_mps', 'max_gap_m', 'max_gap_s'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                    math.isfinite(value) and value > 0.0):
                raise EngineError(f'{name} = {value!r} must be a positive finite number')


def rate_to_period_ns(rate_hz):
    """
    Step period [ns] of an internal rate; the rate must give a whole number of nanoseconds.

    Output stamps are exact integers t0 + k * dt, so a rate like 3 kHz (333333.33 ns) is refused
    rather than silently drifting.
    """
    if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float)) or not (
            math.isfinite(rate_hz) and 1.0 <= rate_hz <= 100_000.0):
        raise EngineError(f'rate_hz = {rate_hz!r} must be a number in [1, 100000] Hz')
    period = NANOSECONDS_PER_SECOND / float(rate_hz)
    if abs(period - round(period)) > 1e-3:
        raise EngineError(
            f'rate_hz = {rate_hz!r} gives a step of {period!r} ns; choose a rate whose period '
            'is a whole number of nanoseconds (e.g. 500, 1000, 2000, 4000 Hz)')
    return int(round(period))


#: Blocks up to this many steps use a cached lifted form of their own length (live path).
SHORT_BLOCK_MAX_STEPS = 16


class DiscreteForceModel:
    """
    The Tustin-discretised model with its state, stepped over blocks of inputs.

    Long blocks use a block-lifted recursion (the state carried only at block boundaries, the
    outputs inside a block from the Markov parameters as one matrix product), short ones the
    direct state update; both are exact to round-off.

    Inputs are eta_1..4 [m, positive down, the paper's convention], shape (n, 4); outputs the
    per-wheel dynamic forces Delta Q_1..4 [N], shape (n, 4).
    """

    def __init__(self, params, dt_s, block_length=64):
        """Discretise ``params`` at step ``dt_s`` [s]; the state starts at rest."""
        if int(block_length) < 2:
            raise EngineError(f'block_length = {block_length!r} must be at least 2')
        self.block_length = int(block_length)
        self.dt_s = float(dt_s)
        self._x = None
        self._x_prev = None
        self._u_prev = None
        self._build(params)
        self.reset()

    def _build(self, params):
        self.params = params
        self._short_blocks = {}
        self.continuous = continuous_state_space(params)
        self.discrete = discretise_bilinear(self.continuous, self.dt_s)
        d = self.discrete
        # [y; x_next] = [[C, D], [A, B]] [x; u]: one matrix-vector product per direct step.
        self._stacked = np.block([[d.c, d.d], [d.a, d.b]])
        self._lifted = None

    @property
    def n_states(self):
        """Return the number of states."""
        return self.discrete.n_states

    def reset(self):
        """Put the state at rest (all coordinates and velocities zero)."""
        self._x = np.zeros(self.n_states)
        self._x_prev = None
        self._u_prev = None
        self._last_block = None

    def start_at_equilibrium(self, eta_m, eta_rate_mps=None):
        """
        Start from the quasi-static state that follows the input eta [m] (shape (4,)).

        Displacements are the static equilibrium under eta; velocities the static response to
        the input rate eta' [m/s] (shape (4,), default 0). A train entering the simulation at
        speed has its wheelsets moving with the rail: starting them at rest would hit the
        stiff contact with the full velocity mismatch, a start transient of several kN.
        """
        eta = np.asarray(eta_m, dtype=float)
        rate = np.zeros(4) if eta_rate_mps is None else np.asarray(eta_rate_mps, dtype=float)
        a, b = self.continuous.a, self.continuous.b
        n = self.n_states // 2
        # Static equilibrium of x' = A x + B u with x = (q, 0): A[n:, :n] q + B[n:] u = 0.
        static_map = -np.linalg.solve(a[n:, :n], b[n:])
        physical = np.concatenate([static_map @ eta, static_map @ rate])
        m = np.eye(self.n_states) - 0.5 * self.dt_s * a
        self._x = m @ physical - 0.5 * self.dt_s * (b @ eta)
        self._x_prev = None
        self._u_prev = eta.copy()
        self._last_block = None

    @property
    def state(self):
        """Copy of the discrete state x_d[k] (the state before the next step)."""
        return self._x.copy()

    def physical_state(self):
        """
        Continuous state (q, q') at the last step taken, or None before any step.

        The Tustin realisation's state is shifted by the input: x = M^-1 (x_d + dt/2 B u) with
        M = I - A dt/2. Rebuilding from this keeps the trajectory, hence the forces, continuous.
        """
        x_prev = self._previous_state()
        if x_prev is None:
            return None
        a, b = self.continuous.a, self.continuous.b
        m = np.eye(self.n_states) - 0.5 * self.dt_s * a
        return np.linalg.solve(m, x_prev + 0.5 * self.dt_s * (b @ self._u_prev))

    def _previous_state(self):
        """x_d[k-1] of the last step taken; a short lifted block is re-stepped to get it."""
        if self._last_block is not None:
            x, u = self._last_block
            d = self.discrete
            for k in range(u.shape[0] - 1):
                x = d.a @ x + d.b @ u[k]
            self._x_prev, self._last_block = x, None
        return self._x_prev

    def rebuild(self, params):
        """
        Switch to new parameters mid-run without a jump in the forces.

        The last step is re-taken with the new discrete model from the physical state at that
        step, so the new model continues the same physical trajectory.
        """
        physical = self.physical_state()
        u_prev = self._u_prev
        self._build(params)
        if physical is None:
            self.reset()
            return
        a, b = self.continuous.a, self.continuous.b
        m = np.eye(self.n_states) - 0.5 * self.dt_s * a
        x_prev = m @ physical - 0.5 * self.dt_s * (b @ u_prev)
        self._x_prev = x_prev
        self._last_block = None
        self._x = self.discrete.a @ x_prev + self.discrete.b @ u_prev

    def _lifted_matrices(self):
        if self._lifted is None:
            self._lifted = self._lifted_for(self.block_length)
        return self._lifted

    def _lifted_for(self, block):
        """Markov (Toeplitz), observability, reachability and transition matrices of a block."""
        d = self.discrete
        n_out, n_in = d.c.shape[0], d.b.shape[1]
        powers = [np.eye(self.n_states)]
        for _ in range(block):
            powers.append(d.a @ powers[-1])
        markov = [d.d] + [d.c @ powers[i - 1] @ d.b for i in range(1, block)]
        toeplitz = np.zeros((block * n_out, block * n_in))
        for row in range(block):
            for col in range(row + 1):
                toeplitz[row * n_out:(row + 1) * n_out,
                         col * n_in:(col + 1) * n_in] = markov[row - col]
        observability = np.vstack([d.c @ powers[r] for r in range(block)])
        reachability = np.hstack([powers[block - 1 - c] @ d.b for c in range(block)])
        # Stored transposed so the products below are row-major GEMMs over all blocks.
        return (np.ascontiguousarray(toeplitz.T), np.ascontiguousarray(observability.T),
                np.ascontiguousarray(reachability.T), powers[block])

    def run(self, eta_m):
        """
        Step the model over a block of inputs.

        Parameters
        ----------
        eta_m : array_like
            Irregularity under axles 1..4 at consecutive steps [m], shape (n, 4).

        Returns
        -------
        numpy.ndarray
            Delta Q_1..4 [N], shape (n, 4).

        """
        u = np.asarray(eta_m, dtype=float)
        if u.ndim != 2 or u.shape[1] != 4:
            raise ValueError(f'eta_m must have shape (n, 4), got {u.shape}')
        n = u.shape[0]
        forces = np.empty((n, 4))
        if n == 0:
            return forces
        if n <= SHORT_BLOCK_MAX_STEPS:
            return self._run_short(u)
        block = self.block_length
        # Keep at least the final step for the direct update, so x_d[n-1] is known exactly
        # (a parameter rebuild re-takes the last step from it).
        n_lifted = ((n - 1) // block) * block
        if n_lifted:
            forces[:n_lifted] = self._run_lifted(u[:n_lifted])
        stacked = self._stacked
        n_states = self.n_states
        joint = np.empty(n_states + 4)
        x_prev = self._x_prev
        joint[:n_states] = self._x
        for k in range(n_lifted, n):
            joint[n_states:] = u[k]
            x_prev = joint[:n_states].copy()
            result = stacked @ joint
            forces[k] = result[:4]
            joint[:n_states] = result[4:]
        self._x, self._x_prev, self._u_prev = joint[:n_states].copy(), x_prev, u[-1].copy()
        self._last_block = None
        return forces

    def _run_short(self, u):
        """
        Step a short block (the live path: a few steps per sample) in lifted form.

        Two small matrix products instead of a Python loop over the steps, whose per-step
        overhead dominates at this size. The state before the last step, needed only by a
        parameter rebuild, is re-derived on demand from the block kept here.
        """
        n = u.shape[0]
        matrices = self._short_blocks.get(n)
        if matrices is None:
            matrices = self._short_blocks[n] = self._lifted_for(n)
        toeplitz_t, observability_t, reachability_t, transition = matrices
        flat = u.reshape(4 * n)
        x = self._x
        forces = (x @ observability_t + flat @ toeplitz_t).reshape(n, 4)
        self._last_block = (x, u.copy())
        self._x = transition @ x + flat @ reachability_t
        self._x_prev = None
        self._u_prev = u[-1].copy()
        return forces

    def _run_lifted(self, u):
        toeplitz_t, observability_t, reachability_t, transition = self._lifted_matrices()
        block = self.block_length
        n_blocks = u.shape[0] // block
        inputs = u.reshape(n_blocks, block * 4)
        driven = inputs @ reachability_t
        starts = np.empty((n_blocks, self.n_states))
        x = self._x
        for i in range(n_blocks):
            starts[i] = x
            x = transition @ x + driven[i]
        self._x = x
        return (starts @ observability_t + inputs @ toeplitz_t).reshape(n_blocks * block, 4)


#: Samples of look-ahead of the moment recursion. Measured at 300 km/h, 1 kHz, 0.25 m spacing,
#: 20 km of ORE low level: lag 0 leaves the force RMS up to 2 % high, lag 1 0.1 %, lag 2 equals
#: the global cubic spline to 0.01 % (and a C1 Hermite interpolant is 1.6 % high).
SPLINE_LAG_SAMPLES = 2
#: Samples at the start of a segment that the rear axle must have passed before outputs begin:
#: the moment recursion starts from a natural end (zero curvature), an error that decays by a
#: factor 0.27 per sample.
SPLINE_START_SAMPLES = 4


class ProfileWindow:
    """
    A bounded window of the recent profile samples with a streaming cubic-spline interpolant.

    Stores (stamp [ns], chainage [m], z [m]) of accepted samples in arrival order (chainage and
    stamp strictly increasing). Between samples the profile is a C2 cubic spline in moment form.
    A global spline needs the whole future; here each moment M_i is frozen once
    ``SPLINE_LAG_SAMPLES + 1`` later samples exist, from the spline equations on that short
    look-ahead with a parabolic run-out, continuing from the frozen M_{i-1}. The spline
    equations' influence decays by 2 - sqrt(3) = 0.27 per sample, so the frozen moments equal the
    global spline's to a fraction of a percent of the curvature. Each moment is computed by the
    same scalar recursion whatever the batching, so results do not depend on how samples arrive.

    Storage is a pre-allocated buffer compacted when full, so the live path appends in O(1).
    """

    def __init__(self, capacity=1024):
        """Start empty with room for ``capacity`` samples (grows if needed)."""
        self._capacity = int(capacity)
        self.clear()

    def clear(self):
        """Drop every sample."""
        self._t = np.empty(self._capacity, dtype=np.int64)
        self._x = np.empty(self._capacity)
        self._z = np.empty(self._capacity)
        self._m = np.empty(self._capacity)
        self._start = 0
        self._end = 0
        self._frozen_end = 0

    def __len__(self):
        """Return the number of samples held."""
        return self._end - self._start

    @property
    def stamps_ns(self):
        """Return the stamps of the samples held [ns] (a view)."""
        return self._t[self._start:self._end]

    @property
    def chainage_m(self):
        """Return the chainages of the samples held [m] (a view)."""
        return self._x[self._start:self._end]

    @property
    def z_m(self):
        """Return the irregularity of the samples held [m] (a view)."""
        return self._z[self._start:self._end]

    @property
    def moments(self):
        """Return the frozen spline moments d2z/dx2 [1/m] of the leading samples (a view)."""
        return self._m[self._start:self._frozen_end]

    @property
    def usable_count(self):
        """Return n such that the intervals between samples 0..n-1 can be evaluated."""
        return self._frozen_end - self._start

    def _interpolate_few(self, positions_m):
        """Evaluate the same spline as :meth:`interpolate` with plain floats (live path)."""
        return self.interpolate_positions(positions_m.ravel().tolist()).reshape(
            positions_m.shape)

    def interpolate_positions(self, positions, chainage=None):
        """
        Evaluate the spline at a list of chainages with plain floats [m], shape (n,).

        ``chainage`` may pass ``chainage_m.tolist()`` when the caller has it already.
        """
        x = self.chainage_m.tolist() if chainage is None else chainage
        z = self.z_m.tolist()
        moments = self.moments.tolist()
        top = len(moments) - 2
        values = []
        for position in positions:
            index = min(max(bisect.bisect_right(x, position) - 1, 0), top)
            x0 = x[index]
            h = x[index + 1] - x0
            weight_right = (position - x0) / h
            weight_left = 1.0 - weight_right
            values.append(weight_left * z[index] + weight_right * z[index + 1]
                          + ((weight_left ** 3 - weight_left) * moments[index]
                             + (weight_right ** 3 - weight_right) * moments[index + 1])
                          * h * h / 6.0)
        return np.array(values)

    def last_sample(self):
        """Return (stamp [ns], chainage [m]) of the newest sample, or None when empty."""
        if self._end == self._start:
            return None
        return int(self._t[self._end - 1]), float(self._x[self._end - 1])

    def _make_room(self, count):
        if self._end + count <= self._t.size:
            return
        held = self._end - self._start
        capacity = max(self._t.size, 2 * (held + count))
        for name in ('_t', '_x', '_z', '_m'):
            old = getattr(self, name)
            new = np.empty(capacity, dtype=old.dtype)
            new[:held] = old[self._start:self._end]
            setattr(self, name, new)
        self._frozen_end -= self._start
        self._start, self._end = 0, held

    def append(self, stamp_ns, chainage_m, z_m):
        """Append one accepted sample and freeze what can be frozen."""
        self._make_room(1)
        end = self._end
        self._t[end] = stamp_ns
        self._x[end] = chainage_m
        self._z[end] = z_m
        self._end = end + 1
        self._freeze_moments()

    def extend(self, stamps_ns, chainage_m, z_m):
        """Append accepted samples (already validated, increasing) and freeze what can be."""
        count = len(stamps_ns)
        self._make_room(count)
        end = self._end
        self._t[end:end + count] = stamps_ns
        self._x[end:end + count] = chainage_m
        self._z[end:end + count] = z_m
        self._end = end + count
        self._freeze_moments()

    def _freeze_moments(self):
        lag = SPLINE_LAG_SAMPLES
        first, last = self._frozen_end, self._end - lag - 2
        if first == self._start and self._end > self._start:
            self._m[first] = 0.0  # natural start of a segment
            first += 1
            self._frozen_end = first
        if last < first:
            return
        # Plain floats: per moment this is a handful of operations, where numpy calls would
        # cost microseconds each on the live path.
        x = self._x[first - 1:last + lag + 2].tolist()
        z = self._z[first - 1:last + lag + 2].tolist()
        h = [b - a for a, b in zip(x[:-1], x[1:])]
        slope = [(zb - za) / step for za, zb, step in zip(z[:-1], z[1:], h)]
        rhs = [6.0 * (b - a) for a, b in zip(slope[:-1], slope[1:])]
        moments = self._m
        previous = float(moments[first - 1])
        for i in range(last - first + 1):
            # Local sample k = i + 1 + step uses h[k-1], h[k] and rhs[k-1].
            k = i + 1 + lag
            denominator = 2.0 * h[k - 1] + 3.0 * h[k]
            gain = -h[k - 1] / denominator
            offset = rhs[k - 1] / denominator
            for k in range(i + lag, i, -1):
                denominator = 2.0 * (h[k - 1] + h[k]) + h[k] * gain
                gain, offset = -h[k - 1] / denominator, (rhs[k - 1] - h[k] * offset) / denominator
            previous = gain * previous + offset
            moments[first + i] = previous
        self._frozen_end = last + 1

    def drop_before(self, index):
        """Forget the samples before ``index`` (bounded memory)."""
        if index > 0:
            self._start = min(self._start + int(index), self._frozen_end)

    def front_chainage(self, times_ns, origin_ns):
        """Chainage of the leading axle at times within the stamps [m]; times as offsets."""
        stamps = (self.stamps_ns - origin_ns).astype(float)
        return np.interp(times_ns.astype(float), stamps, self.chainage_m)

    def interpolate(self, positions_m):
        """
        Evaluate the profile z at chainages between samples whose moments are frozen [m].

        Parameters
        ----------
        positions_m : numpy.ndarray
            Query chainages [m], any shape, within [x_0, x_{usable_count - 1}].

        """
        if positions_m.size <= 8:
            return self._interpolate_few(positions_m)
        x, z, moments = self.chainage_m, self.z_m, self.moments
        index = np.clip(np.searchsorted(x, positions_m, side='right') - 1, 0,
                        moments.size - 2)
        x0, x1 = x[index], x[index + 1]
        h = x1 - x0
        weight_right = (positions_m - x0) / h
        weight_left = 1.0 - weight_right
        return (weight_left * z[index] + weight_right * z[index + 1]
                + ((weight_left ** 3 - weight_left) * moments[index]
                   + (weight_right ** 3 - weight_right) * moments[index + 1]) * h * h / 6.0)


_NO_STAMPS = np.empty(0, dtype=np.int64)
_NO_STAMPS.flags.writeable = False
_NO_FORCES = np.empty((0, 4))
_NO_FORCES.flags.writeable = False


@dataclass
class EngineOutput:
    """
    What one :meth:`StreamingEngine.push` produced.

    Attributes
    ----------
    stamps_ns : numpy.ndarray
        Output stamps t_origin + k dt [ns], int64, shape (n,).
    forces_n : numpy.ndarray
        Delta Q_1..4 per wheel [N], shape (n, 4).
    events : list of tuple
        ``(kind, sample_index_in_batch, message)`` for every rejected sample and every
        re-synchronisation, in order.

    """

    stamps_ns: np.ndarray
    forces_n: np.ndarray
    events: list = field(default_factory=list)


class StreamingEngine:
    """
    Irregularity samples in, per-axle dynamic wheel forces out, on a fixed time grid.

    Parameters
    ----------
    params : VehicleTrackParameters
    rate_hz : float
        Internal step rate; the period must be a whole number of nanoseconds.
    limits : InputLimits
        Plausibility limits for the input.
    block_length : int
        Block of the lifted recursion (speed only; results equal to round-off).

    """

    def __init__(self, params, rate_hz=1000.0, limits=None, block_length=64):
        """Build the discrete model and start unsynchronised."""
        self.period_ns = rate_to_period_ns(rate_hz)
        self.rate_hz = NANOSECONDS_PER_SECOND / self.period_ns
        self.limits = limits if limits is not None else InputLimits()
        self.model = DiscreteForceModel(params, self.period_ns / NANOSECONDS_PER_SECOND,
                                        block_length)
        self.counts = dict.fromkeys(REJECTION_KINDS + RESYNC_KINDS, 0)
        self.counts[INPUT_LOST] = 0
        #: How many times input was lost (each may lose many samples).
        self.input_loss_events = 0
        self.accepted_count = 0
        self.output_count = 0
        self.implied_speed_mps = math.nan
        self.last_input_stamp_ns = None
        self.last_output_stamp_ns = None
        self._set_geometry(params)
        self.reset()

    def _set_geometry(self, params):
        self.params = params
        self.axle_distances_m = np.asarray(params.axle_distances_behind_front_m)

    @property
    def params_in_use(self):
        """Return the parameter set of the running model."""
        return self.params

    def reset(self):
        """Zero the state and forget the profile; the next sample starts a new segment."""
        self.window = ProfileWindow()
        self.model.reset()
        self.origin_ns = None
        self.next_step = 0
        self.started = False

    @property
    def synchronised(self):
        """Tell whether outputs are being produced for the current segment."""
        return self.started

    def set_parameters(self, params):
        """
        Replace the parameters while running, keeping the forces continuous.

        Only parameters that leave the axle geometry unchanged can be swapped mid-segment; a
        geometry change restarts synchronisation.
        """
        geometry_changed = tuple(params.axle_distances_behind_front_m) != tuple(
            self.params.axle_distances_behind_front_m)
        self.model.rebuild(params)
        self._set_geometry(params)
        if geometry_changed:
            self.reset()

    def push_sample(self, stamp_ns, chainage_m, z_up_m):
        """
        Feed one sample: the live node's call, the same result as ``push`` of one sample.

        Kept free of per-call array conversions, which cost more than the arithmetic when a
        message brings one sample and three or four output steps.

        Returns
        -------
        EngineOutput

        """
        stamp_ns, chainage_m, z_up_m = int(stamp_ns), float(chainage_m), float(z_up_m)
        last = self.window.last_sample()
        verdict = self._classify(stamp_ns, chainage_m, z_up_m, last is not None,
                                 *(last if last is not None else (0, 0.0)))
        if verdict is None:
            self._accept_one(stamp_ns, chainage_m, z_up_m)
            steps = self._compute_due_steps()
            if steps is None:
                return EngineOutput(_NO_STAMPS, _NO_FORCES, [])
            return EngineOutput(steps[0], steps[1], [])
        kind, message = verdict
        self.counts[kind] += 1
        events = [(kind, 0, message)]
        if kind != 'gap':
            return EngineOutput(_NO_STAMPS, _NO_FORCES, events)
        steps = self._compute_due_steps()
        self.reset()
        self._accept_one(stamp_ns, chainage_m, z_up_m)
        if steps is None:
            return EngineOutput(_NO_STAMPS, _NO_FORCES, events)
        return EngineOutput(steps[0], steps[1], events)

    def mark_input_lost(self, lost_samples):
        """
        Record that ``lost_samples`` input samples never arrived before the next one.

        Nothing is interpolated over the hole: the outputs of the samples received so far
        are returned (normally none left: each sample computes what it can) and the engine
        restarts, so the next sample begins a new synchronised segment exactly as a fresh
        engine would. Counted in ``counts['input_lost']`` (samples) and
        ``input_loss_events``, apart from a chainage ``gap`` in the track data.

        Returns
        -------
        EngineOutput

        """
        lost_samples = int(lost_samples)
        if lost_samples <= 0:
            raise ValueError(f'lost_samples = {lost_samples!r} must be >= 1')
        self.counts[INPUT_LOST] += lost_samples
        self.input_loss_events += 1
        message = (f'input overrun: {lost_samples} sample(s) lost in transport: '
                   're-synchronising')
        steps = self._compute_due_steps()
        self.reset()
        events = [(INPUT_LOST, 0, message)]
        if steps is None:
            return EngineOutput(_NO_STAMPS, _NO_FORCES, events)
        return EngineOutput(steps[0], steps[1], events)

    def push(self, stamps_ns, chainage_m, z_up_m):
        """
        Feed irregularity samples; returns every output step that became computable.

        Parameters
        ----------
        stamps_ns : array_like of int
            When the leading wheelset passes each sample [ns], shape (n,).
        chainage_m : array_like of float
            Chainage of each sample, increasing in the direction of travel [m], shape (n,).
        z_up_m : array_like of float
            Vertical irregularity, positive up (REP 103; a positive value raises the rail) [m],
            shape (n,).

        Returns
        -------
        EngineOutput

        """
        stamps = np.atleast_1d(np.asarray(stamps_ns, dtype=np.int64))
        chainage = np.atleast_1d(np.asarray(chainage_m, dtype=float))
        z_up = np.atleast_1d(np.asarray(z_up_m, dtype=float))
        if not stamps.shape == chainage.shape == z_up.shape or stamps.ndim != 1:
            raise ValueError(
                'stamps_ns, chainage_m and z_up_m must be 1-D of equal length, got shapes '
                f'{stamps.shape}, {chainage.shape}, {z_up.shape}')
        out_stamps, out_forces, events = [], [], []
        start = 0
        while start < stamps.size:
            accept_end, event = self._scan(stamps, chainage, z_up, start)
            if accept_end > start:
                self._accept(stamps[start:accept_end], chainage[start:accept_end],
                             z_up[start:accept_end])
            if event is None:
                start = accept_end
                continue
            kind, index, message = event
            events.append(event)
            self.counts[kind] += 1
            if kind == 'gap':
                steps = self._compute_due_steps()
                if steps is not None:
                    out_stamps.append(steps[0])
                    out_forces.append(steps[1])
                self.reset()
                self._accept(stamps[index:index + 1], chainage[index:index + 1],
                             z_up[index:index + 1])
            start = index + 1
        steps = self._compute_due_steps()
        if steps is not None:
            out_stamps.append(steps[0])
            out_forces.append(steps[1])
        if out_stamps:
            result_stamps = np.concatenate(out_stamps)
            result_forces = np.concatenate(out_forces)
        else:
            result_stamps = np.empty(0, dtype=np.int64)
            result_forces = np.empty((0, 4))
        return EngineOutput(result_stamps, result_forces, events)

    def _scan(self, stamps, chainage, z_up, start):
        """
        Find how far samples from ``start`` can be accepted in bulk, and the first event.

        Checks are vectorised over chunks assuming each sample follows the previous one; the
        first failing sample is then judged against the last accepted sample.
        """
        if stamps.size - start <= 8:
            # Live path (one sample per message): plain scalar checks are far cheaper.
            last = self.window.last_sample()
            has_prev = last is not None
            prev_t, prev_x = last if has_prev else (0, 0.0)
            verdict = self._classify(int(stamps[start]), float(chainage[start]),
                                     float(z_up[start]), has_prev, prev_t, prev_x)
            if verdict is None:
                return start + 1, None
            return start, (verdict[0], start, verdict[1])
        limits = self.limits
        chunk_end = min(stamps.size, start + 4096)
        s = stamps[start:chunk_end]
        x = chainage[start:chunk_end]
        z = z_up[start:chunk_end]
        if len(self.window):
            prev_t = np.concatenate([[self.window.stamps_ns[-1]], s[:-1]])
            prev_x = np.concatenate([[self.window.chainage_m[-1]], x[:-1]])
            has_prev = np.ones(s.size, dtype=bool)
        else:
            prev_t = np.concatenate([[0], s[:-1]])
            prev_x = np.concatenate([[0.0], x[:-1]])
            has_prev = np.ones(s.size, dtype=bool)
            has_prev[0] = False
        with np.errstate(divide='ignore', invalid='ignore'):
            dt_s = (s - prev_t).astype(float) / NANOSECONDS_PER_SECOND
            dx = x - prev_x
            speed = dx / dt_s
        bad = (~np.isfinite(x) | ~np.isfinite(z) | (np.abs(z) > limits.max_irregularity_m)
               | (has_prev & ((dt_s < 0) | (dx <= 0) | (dt_s > limits.max_gap_s)
                              | (dx > limits.max_gap_m) | ~(speed <= limits.max_speed_mps))))
        flagged = np.flatnonzero(bad)
        if flagged.size == 0:
            return chunk_end, None
        first = int(flagged[0])
        index = start + first
        verdict = self._classify(int(s[first]), float(x[first]), float(z[first]),
                                 bool(has_prev[first]), int(prev_t[first]), float(prev_x[first]))
        if verdict is None:  # the vectorised screen is conservative: accept and go on
            return index + 1, None
        return index, (verdict[0], index, verdict[1])

    def _classify(self, stamp, x, z, has_prev, prev_t, prev_x):
        """Judge one sample against the last accepted one: None if good, else (kind, message)."""
        limits = self.limits
        if not (math.isfinite(x) and math.isfinite(z)):
            return 'non_finite', f'non-finite sample (chainage {x!r} m, z {z!r} m)'
        if abs(z) > limits.max_irregularity_m:
            return 'implausible_irregularity', (
                f'irregularity {z!r} m beyond the plausibility limit '
                f'{limits.max_irregularity_m!r} m')
        if not has_prev:
            return None
        dt_s = (int(stamp) - int(prev_t)) / NANOSECONDS_PER_SECOND
        dx = float(x) - float(prev_x)
        if dt_s < 0:
            return 'stamp_backwards', f'stamp goes backwards by {-dt_s!r} s'
        if dx < 0:
            return 'chainage_backwards', f'chainage goes backwards by {-dx!r} m (to {x!r} m)'
        if dx == 0:
            return 'chainage_repeated', f'chainage {x!r} m repeated'
        if dt_s > limits.max_gap_s or dx > limits.max_gap_m:
            return 'gap', (f'gap of {dx!r} m / {dt_s!r} s (limits {limits.max_gap_m!r} m, '
                           f'{limits.max_gap_s!r} s): re-synchronising')
        speed = dx / dt_s if dt_s > 0 else math.inf
        if speed <= limits.max_speed_mps:
            return None
        return 'speed_out_of_range', (
            f'implied speed {speed!r} m/s outside (0, {limits.max_speed_mps!r}] m/s')

    def _accept_one(self, stamp_ns, chainage_m, z_up_m):
        if self.origin_ns is None:
            self.origin_ns = stamp_ns
        last = self.window.last_sample()
        self.window.append(stamp_ns, chainage_m, z_up_m)
        self.accepted_count += 1
        self.last_input_stamp_ns = stamp_ns
        if last is not None and stamp_ns > last[0]:
            self.implied_speed_mps = (chainage_m - last[1]) * NANOSECONDS_PER_SECOND / (
                stamp_ns - last[0])

    def _accept(self, stamps, chainage, z_up):
        if stamps.size == 0:
            return
        if self.origin_ns is None:
            self.origin_ns = int(stamps[0])
        previous = None
        if len(self.window):
            previous = (int(self.window.stamps_ns[-1]), float(self.window.chainage_m[-1]))
        self.window.extend(stamps, chainage, z_up)
        self.accepted_count += stamps.size
        self.last_input_stamp_ns = int(stamps[-1])
        if stamps.size >= 2:
            previous = (int(stamps[-2]), float(chainage[-2]))
        if previous is not None:
            dt = (int(stamps[-1]) - previous[0]) / NANOSECONDS_PER_SECOND
            if dt > 0:
                self.implied_speed_mps = (float(chainage[-1]) - previous[1]) / dt

    def _compute_few_steps(self, last_step):
        """Compute a few due steps with plain floats (the live path); same maths as below."""
        window = self.window
        origin = self.origin_ns
        period = self.period_ns
        stamps = window.stamps_ns.tolist()
        chainage = window.chainage_m.tolist()
        distances = self.axle_distances_m.tolist()
        steps = range(self.next_step, last_step + 1)
        positions = []
        for step in steps:
            offset = step * period
            # Leading axle: linear in time between the samples that bracket it.
            j = min(max(bisect.bisect_right(stamps, origin + offset) - 1, 0), len(stamps) - 2)
            t0 = float(stamps[j] - origin)
            fraction = (offset - t0) / float(stamps[j + 1] - stamps[j])
            front = chainage[j] + (chainage[j + 1] - chainage[j]) * fraction
            positions.extend(front - distance for distance in distances)
        eta = -window.interpolate_positions(positions, chainage).reshape(-1, 4)
        forces = self.model.run(eta)
        self.next_step = last_step + 1
        out_stamps = origin + period * np.arange(steps.start, steps.stop, dtype=np.int64)
        self.output_count += len(steps)
        self.last_output_stamp_ns = int(out_stamps[-1])
        rear_index = bisect.bisect_right(chainage, positions[-1]) - 2
        window.drop_before(max(0, rear_index))
        return out_stamps, forces

    def _compute_due_steps(self):
        window = self.window
        usable = window.usable_count
        if usable < SPLINE_START_SAMPLES + 2:
            return None
        origin = self.origin_ns
        # The leading axle may advance up to the last sample whose spline moment is frozen.
        available_ns = int(window.stamps_ns[usable - 1]) - origin
        last_step = available_ns // self.period_ns
        if last_step < self.next_step:
            return None
        if self.started and last_step - self.next_step < 16:
            return self._compute_few_steps(int(last_step))
        steps = np.arange(self.next_step, last_step + 1, dtype=np.int64)
        offsets_ns = steps * self.period_ns
        front = window.front_chainage(offsets_ns, origin)
        rear_limit = window.chainage_m[SPLINE_START_SAMPLES] if not self.started else -math.inf
        covered = front - self.axle_distances_m[-1] >= rear_limit
        if not self.started:
            first = int(np.argmax(covered)) if covered.any() else None
            if first is None:
                self.next_step = int(last_step) + 1
                return None
            steps, offsets_ns, front = steps[first:], offsets_ns[first:], front[first:]
        positions = front[:, None] - self.axle_distances_m[None, :]
        # The model's eta is positive downwards (the paper's convention).
        eta = -window.interpolate(positions)
        if not self.started:
            # Input rate at the first step, by a backward difference one step earlier (the
            # window still holds those samples: outputs start SPLINE_START_SAMPLES in).
            earlier = window.front_chainage(offsets_ns[:1] - self.period_ns, origin)
            eta_before = -window.interpolate(earlier[:, None] - self.axle_distances_m[None, :])
            rate = (eta[0] - eta_before[0]) * (NANOSECONDS_PER_SECOND / self.period_ns)
            self.model.start_at_equilibrium(eta[0], rate)
            self.started = True
        forces = self.model.run(eta)
        self.next_step = int(steps[-1]) + 1
        stamps = origin + offsets_ns
        self.output_count += stamps.size
        self.last_output_stamp_ns = int(stamps[-1])
        # Keep the rear axle's interval and its left neighbour; older samples are not needed.
        rear_index = int(np.searchsorted(window.chainage_m, positions[-1, -1], side='right')) - 2
        window.drop_before(max(0, rear_index))
        return stamps, forces
