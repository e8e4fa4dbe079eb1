"""
The discrete force model: the Tustin-discretised vehicle-track state space, stepped in blocks.

Inputs are the irregularity under each wheel eta_j(t_k) and its rate; outputs the dynamic
wheel/rail forces Delta Q_1..4 and the vertical carbody accelerations above the front pivot, at
the centre and above the rear pivot (:func:`output_state_space`). The state space is
:mod:`vt_dynamics.model.state_space`; this module steps it fast, with a lifted (block) form
whose length is cached for short live blocks. The stepping is generic in the number of outputs
(the rows of C).
"""

import math

import numpy as np

from vt_dynamics.contract import NANOSECONDS_PER_SECOND

from vt_dynamics.model.carbody_response import carbody_displacement_map, CARBODY_POINTS
from vt_dynamics.model.state_space import continuous_state_space, discretise_bilinear, StateSpace

#: Output rows of the model: Delta Q_1..4 [N] first ...
N_FORCE_OUTPUTS = 4
#: ... then the carbody points' vertical accelerations [m/s^2, positive up], in this order.
ACCELERATION_POINTS = CARBODY_POINTS


class EngineError(ValueError):
    """Invalid engine configuration (rate, limits)."""


def output_state_space(params):
    """
    Return the continuous state space the engine steps: force rows, then acceleration rows.

    The accelerations are outputs of the same state: q'' is the velocity rows of
    ``x' = A x + B u``, so ``a = S A[n:] x + S B[n:] u`` with S the carbody displacement map
    (:func:`.carbody_response.carbody_displacement_map`). The model's coordinates are positive
    down; these rows are negated so the engine's accelerations are positive up (REP 103).

    Returns
    -------
    StateSpace
        A (2n, 2n), B (2n, 4), C and D with ``N_FORCE_OUTPUTS + len(ACCELERATION_POINTS)`` rows.

    """
    forces = continuous_state_space(params)
    n = forces.n_states // 2
    up = -carbody_displacement_map(params, ACCELERATION_POINTS)
    return StateSpace(forces.a, forces.b, np.vstack([forces.c, up @ forces.a[n:]]),
                      np.vstack([forces.d, up @ forces.b[n:]]))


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


#: Output steps per block of the anchored recursion (see :class:`DiscreteForceModel`): the state
#: is carried from block to block, outputs inside a block come from the block's first state and
#: its inputs. Longer blocks mean fewer sequential steps offline but longer products per output
#: live (about 4 S B inputs); 16 at S = 5 keeps both near their floor (``bench_stepping``).
DEFAULT_BLOCK_STEPS = 16
#: Internal steps per output step, chosen by measurement (README "Isolated defects"): the P2
#: force of a dipped joint (V, 2 alpha = 10 mrad, 2 m) at 1 kHz of output against a Radau
#: reference, 80-300 km/h: worst error 4.8 % with 1 (the kink excites the stiff track modes,
#: which Tustin at 1 kHz warps), 2.1 % with 2, 0.82 % with 4, 0.57 % with 5, 0.26 % with 8.
#: 5 is the smallest with a margin of 40 % of the 1 % target at every speed.
DEFAULT_SUBSTEPS = 5
#: Largest accepted number of substeps (cost grows with it; 20 kHz internal is plenty).
MAX_SUBSTEPS = 64


def check_substeps(substeps, period_ns=None):
    """
    Return ``substeps`` as an int, or raise :class:`EngineError` naming the problem.

    With ``period_ns`` the internal step period_ns / substeps must be whole nanoseconds, so
    internal instants are exact integers like the output stamps.
    """
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or not (
            1 <= substeps <= MAX_SUBSTEPS):
        raise EngineError(f'substeps = {substeps!r} must be an integer in [1, {MAX_SUBSTEPS}]')
    if period_ns is not None and period_ns % int(substeps):
        raise EngineError(
            f'substeps = {substeps!r} does not divide the output step of {period_ns} ns into '
            'whole nanoseconds; choose a divisor of it (e.g. 2, 4, 5, 8, 10 at 1 kHz)')
    return int(substeps)


class _BlockForms:
    """
    The lifted matrices of one block: per-output observability and Markov rows, reachability.

    A block is ``block`` output steps of ``substeps`` internal steps each. With x0 the state
    before the block's first internal input and u_0 .. u_{B S - 1} its inputs, output r is
    taken at internal step m = (r + 1) S - 1::

        y_r   = C A^m x0 + sum_{i <= m} M_{m - i} u_i          M_0 = D, M_j = C A^(j-1) B
        x_end = A^(B S) x0 + sum_i A^(B S - 1 - i) B u_i

    Everything is stored transposed, so a product is ``vector @ matrix``: numpy hands each such
    product to the same BLAS matrix-vector kernel whether it is one call (live) or one slice of
    a stacked ``(G, 1, K) @ (K, N)`` product (offline), which is what makes both paths give the
    same bits (a full matrix-matrix product would round differently).
    """

    def __init__(self, discrete, block, substeps):
        a, b, c, d = discrete.a, discrete.b, discrete.c, discrete.d
        internal = block * substeps
        powers = [np.eye(a.shape[0])]
        for _ in range(internal):
            powers.append(a @ powers[-1])
        markov = [d] + [c @ powers[j - 1] @ b for j in range(1, internal)]
        #: Per output r: [(C A^m)^T; the Markov rows of inputs 0..m], shape
        #: (n_states + (m + 1) n_in, n_out), to multiply [x0, u_0, .., u_m].
        self.output_t = []
        for r in range(block):
            m = (r + 1) * substeps - 1
            self.output_t.append(np.ascontiguousarray(np.vstack(
                [(c @ powers[m]).T] + [markov[m - i].T for i in range(m + 1)])))
        #: Inputs of a whole block to the next block's first state, shape (B S n_in, n_states).
        self.reachability_t = np.ascontiguousarray(
            np.vstack([(powers[internal - 1 - i] @ b).T for i in range(internal)]))
        #: (A^(B S))^T, shape (n_states, n_states).
        self.transition_t = np.ascontiguousarray(powers[internal].T)


class DiscreteSizes:
    """
    What the linear and the Hertz model share: their sizes and how a start state is made.

    Both step ``self.discrete`` (the Tustin form of ``self.continuous``, step ``self.step_s``).
    """

    def _set_steps(self, dt_s, block_length, substeps):
        """Keep the output step ``dt_s`` [s], the block length and the substeps."""
        self.block_length = int(block_length)
        self.substeps = check_substeps(substeps)
        #: Output step [s]; the model steps at ``step_s = dt_s / substeps``.
        self.dt_s = float(dt_s)
        self.step_s = self.dt_s / self.substeps

    def tustin_state(self, physical, eta):
        """Return the discrete state x_d of the physical state ``physical`` under input ``eta``."""
        a, b = self.continuous.a, self.continuous.b
        m = np.eye(self.n_states) - 0.5 * self.step_s * a
        return m @ physical - 0.5 * self.step_s * (b @ eta)

    def checked_state(self, state):
        """Return a copy of a discrete state given by a caller, checked for its shape."""
        state = np.asarray(state, dtype=float)
        if state.shape != (self.n_states,):
            raise ValueError(f'state must have shape ({self.n_states},), got {state.shape}')
        return state.copy()

    @property
    def n_states(self):
        """Return the number of states."""
        return self.discrete.n_states

    @property
    def n_inputs(self):
        """Return the number of inputs (the irregularity under each wheel)."""
        return self.discrete.b.shape[1]

    @property
    def n_outputs(self):
        """Return the number of outputs (the rows of C: forces, then accelerations)."""
        return self.discrete.c.shape[0]


class DiscreteForceModel(DiscreteSizes):
    """
    The Tustin-discretised model with its state, stepped over blocks of inputs.

    One recursion for every caller, anchored on a fixed block grid: the state is carried from
    the start of one block of ``block_length`` output steps to the next, and every output is
    computed from its block's first state and the block's inputs so far (:class:`_BlockForms`).
    Where the block boundaries fall depends only on how many output steps were run since the
    start (or the last :meth:`rebuild`), never on how the inputs were grouped into calls, and
    every product has the same shape whichever way it is computed: one output step at a time
    (the live node) and a whole route at once (``process``) give the same bits.

    With ``substeps`` S > 1 the model is discretised at ``dt_s / S`` and stepped S times per
    output step: inputs are given at every internal step, outputs kept at every S-th (the last
    internal step of each group of S).

    Inputs are eta_1..4 [m, positive down, the paper's convention], shape (n S, 4); outputs
    the rows of :func:`output_state_space`, shape (n, n_out): the per-wheel dynamic forces
    Delta Q_1..4 [N] (columns ``:N_FORCE_OUTPUTS``), then the carbody accelerations [m/s^2,
    positive up] at :data:`ACCELERATION_POINTS`.
    """

    def __init__(self, params, dt_s, block_length=DEFAULT_BLOCK_STEPS, substeps=1):
        """Discretise ``params`` at step ``dt_s / substeps`` [s]; the state starts at rest."""
        if isinstance(block_length, bool) or int(block_length) < 1:
            raise EngineError(f'block_length = {block_length!r} must be at least 1')
        self._set_steps(dt_s, block_length, substeps)
        self._build(params)
        self.reset()

    def _output_space(self, params):
        """Return the continuous state space to step (a subclass may add output rows)."""
        return output_state_space(params)

    def _build(self, params):
        self.params = params
        self.continuous = self._output_space(params)
        self.discrete = discretise_bilinear(self.continuous, self.step_s)
        self._forms = _BlockForms(self.discrete, self.block_length, self.substeps)
        #: Inputs of one block, flattened internal-step major.
        self._block_inputs = self.block_length * self.substeps * self.n_inputs
        #: The block's working vector: its first state, then its inputs.
        self._block_width = self.n_states + self._block_inputs

    def reset(self):
        """Put the state at rest (all coordinates and velocities zero)."""
        self._start_block(np.zeros(self.n_states), last_step=None)

    def _start_block(self, anchor, last_step):
        """Begin a block grid at state ``anchor``; ``last_step`` = (x_d, u) of the step before."""
        #: [x0, u_0, u_1, ...]: the state before the current block's first internal input, then
        #: the block's inputs so far (the first ``_filled`` internal steps' worth).
        self._block = np.zeros(self._block_width)
        self._block[:self.n_states] = anchor
        self._filled = 0
        #: The working vector of the last completed block, or None.
        self._completed = None
        #: (x_d, u) of the last internal step before this grid began, or None.
        self._step_before = last_step

    def start_at_equilibrium(self, eta_m, eta_rate_mps=None):
        """
        Start from the quasi-static state that follows the input eta [m] (shape (4,)).

        Displacements are the static equilibrium under eta; velocities the static response to
        the input rate eta' [m/s] (shape (4,), default 0). A train entering the simulation at
        speed has its wheelsets moving with the rail: starting them at rest would hit the
        stiff contact with the full velocity mismatch, a start transient of several kN.
        The state is that of the internal step at which the next ``run`` starts.
        """
        eta = np.asarray(eta_m, dtype=float)
        rate = (np.zeros(self.n_inputs) if eta_rate_mps is None
                else np.asarray(eta_rate_mps, dtype=float))
        a, b = self.continuous.a, self.continuous.b
        n = self.n_states // 2
        # Static equilibrium of x' = A x + B u with x = (q, 0): A[n:, :n] q + B[n:] u = 0.
        static_map = -np.linalg.solve(a[n:, :n], b[n:])
        physical = np.concatenate([static_map @ eta, static_map @ rate])
        self._start_block(self.tustin_state(physical, eta), last_step=None)

    def start_from_state(self, state):
        """Start a new block grid from the discrete state x_d ``state`` (shape (n_states,))."""
        self._start_block(self.checked_state(state), last_step=None)

    @property
    def state(self):
        """Copy of the discrete state x_d[k] (the state before the next internal step)."""
        x_before, u_last = self._last_step() or (None, None)
        if x_before is None:
            return self._block[:self.n_states].copy()
        d = self.discrete
        return d.a @ x_before + d.b @ u_last

    def _last_step(self):
        """(x_d[k-1], u[k-1]) of the last internal step taken, or None before any."""
        if self._filled:
            block, steps = self._block, self._filled
        elif self._completed is not None:
            block, steps = self._completed, self.block_length * self.substeps
        else:
            return self._step_before
        # Re-step the block to the last internal step (only a parameter change needs this).
        d, n = self.discrete, self.n_states
        u = block[n:n + steps * self.n_inputs].reshape(steps, self.n_inputs)
        x = block[:n]
        for k in range(steps - 1):
            x = d.a @ x + d.b @ u[k]
        return x, u[-1].copy()

    def physical_state(self):
        """
        Continuous state (q, q') at the last step taken, or None before any step.

        The Tustin realisation's state is shifted by the input: x = M^-1 (x_d + dt/2 B u) with
        M = I - A dt/2. Rebuilding from this keeps the trajectory, hence the forces, continuous.
        """
        last = self._last_step()
        if last is None:
            return None
        x_before, u_last = last
        a, b = self.continuous.a, self.continuous.b
        m = np.eye(self.n_states) - 0.5 * self.step_s * a
        return np.linalg.solve(m, x_before + 0.5 * self.step_s * (b @ u_last))

    def rebuild(self, params):
        """
        Switch to new parameters mid-run without a jump in the forces.

        The last step is re-taken with the new discrete model from the physical state at that
        step, so the new model continues the same physical trajectory; a new block grid starts
        at the next output step.
        """
        last = self._last_step()
        physical = self.physical_state()
        self._build(params)
        if physical is None:
            self.reset()
            return
        u_last = last[1]
        a, b = self.continuous.a, self.continuous.b
        m = np.eye(self.n_states) - 0.5 * self.step_s * a
        x_before = m @ physical - 0.5 * self.step_s * (b @ u_last)
        d = self.discrete
        self._start_block(d.a @ x_before + d.b @ u_last, last_step=(x_before, u_last))

    def run(self, eta_m):
        """
        Step the model over consecutive internal inputs.

        Parameters
        ----------
        eta_m : array_like
            Irregularity under axles 1..4 at consecutive internal steps [m], shape
            (n * substeps, 4).

        Returns
        -------
        numpy.ndarray
            The outputs at every substeps-th internal step: Delta Q_1..4 [N], then the
            carbody accelerations [m/s^2, up], shape (n, n_out).

        """
        u = np.asarray(eta_m, dtype=float)
        substeps, n_in = self.substeps, self.n_inputs
        if u.ndim != 2 or u.shape[1] != n_in or u.shape[0] % substeps:
            raise ValueError(f'eta_m must have shape (n * {substeps}, {n_in}) (inputs at every '
                             f'internal step), got {u.shape}')
        n = u.shape[0] // substeps
        outputs = np.empty((n, self.n_outputs))
        flat = np.ascontiguousarray(u).reshape(u.size)
        per_step = substeps * n_in
        done = 0
        if self._filled:  # finish the block in progress
            done = min(n, self.block_length - self._filled // substeps)
            self._run_in_block(flat[:done * per_step], outputs[:done])
        whole = (n - done) // self.block_length
        if whole:
            stop = done + whole * self.block_length
            self._run_whole_blocks(flat[done * per_step:stop * per_step], outputs[done:stop])
            done = stop
        if done < n:
            self._run_in_block(flat[done * per_step:], outputs[done:])
        return outputs

    def _run_in_block(self, inputs, outputs):
        """Append ``inputs`` (whole output steps) to the block in progress, one output each."""
        forms, n_in, n = self._forms, self.n_inputs, self.n_states
        block = self._block
        start = n + self._filled * n_in
        block[start:start + inputs.size] = inputs
        first = self._filled // self.substeps
        per_step = self.substeps * n_in
        for row in range(outputs.shape[0]):
            r = first + row
            outputs[row] = block[:n + (r + 1) * per_step] @ forms.output_t[r]
        self._filled += inputs.size // n_in
        if self._filled == self.block_length * self.substeps:
            anchor = block[:n] @ forms.transition_t + block[n:] @ forms.reachability_t
            self._start_block(anchor, last_step=None)
            self._completed = block

    def _run_whole_blocks(self, inputs, outputs):
        """
        Run whole blocks from a block boundary: the same products as one by one, stacked.

        Each ``(G, 1, K) @ (K, N)`` below is G matrix-vector products, bit-equal to the ones
        :meth:`_run_in_block` makes one by one; only the state's hop from block to block is a
        Python loop (one per ``block_length`` output steps).
        """
        forms, n, per_step = self._forms, self.n_states, self.substeps * self.n_inputs
        count = inputs.size // self._block_inputs
        blocks = np.empty((count, 1, self._block_width))
        blocks[:, 0, n:] = inputs.reshape(count, self._block_inputs)
        driven = (blocks[:, :, n:] @ forms.reachability_t)[:, 0]
        x = self._block[:n]
        transition_t = forms.transition_t
        for i in range(count):
            blocks[i, 0, :n] = x
            x = x @ transition_t + driven[i]
        per_block = outputs.reshape(count, self.block_length, self.n_outputs)
        for r in range(self.block_length):
            per_block[:, r] = (blocks[:, :, :n + (r + 1) * per_step] @ forms.output_t[r])[:, 0]
        self._start_block(x, last_step=None)
        self._completed = blocks[-1, 0].copy()
