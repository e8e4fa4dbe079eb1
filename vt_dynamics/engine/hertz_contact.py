"""
The nonlinear, unilateral Hertzian contact: the ``contact: hertz`` law of the engine.

The paper linearises the wheel/rail contact (k_H per wheel). Where a wheel unloads (a severe
dipped joint, a wheel flat) the linear spring pulls the wheel down onto the rail, which a real
contact cannot. The law here is Hertz's, with loss of contact::

    Q = C_H delta^(3/2)   for a compression delta > 0,     Q = 0 otherwise,

with the compression delta = delta_0 + s, s = z_w - z_r - eta the relative displacement of the
linear model (positive down, the paper's convention) and delta_0 the static compression. C_H is
fixed so that the law's tangent stiffness at the static load Q0 is the paper's k_H, so the two
laws agree for small motions::

    Q0 = C_H delta_0^(3/2),   k_H = dQ/d delta (delta_0) = 3/2 C_H delta_0^(1/2)
    =>  delta_0 = 3 Q0 / (2 k_H),   C_H = Q0 / delta_0^(3/2).

Table 1 (Q0 = 58.18 kN, k_H = 1.5 GN/m) gives delta_0 = 58.2 um and C_H = 1.31e11 N/m^1.5.

How it is integrated (:class:`HertzForceModel`): the linear model keeps k_H, and the
nonlinear remainder r = Q - Q0 - k_H s of each wheel enters as a change of its input,
eta_eff = eta - r / k_H (the contact term of the linear model is k_H (g - eta), so this adds
exactly r to the wheel and its reaction to the track). The Tustin (trapezoidal) recursion of the
linear model is kept as it is; at every internal step the four remainders are solved so that
the force of the step's physical state is the Hertz force of its compression: the implicit
trapezoidal rule of the nonlinear system (A-stable, second order). The four equations are
coupled only through the 4 x 4 feed-through of the discrete model, whose off-diagonal terms
are 1e-7 of the diagonal; each wheel's scalar equation is monotone and convex, so a Newton
iteration per wheel (Jacobi over the four) converges from the last step's remainder in one or
two iterations.

Around a lift-off the force changes within a fraction of a millisecond: a step whose forces
leave :data:`REFINE_BAND` is taken again as :data:`REFINE_FACTOR` finer trapezoidal steps, and
so are the steps after it for :data:`REFINE_HOLD_S` (the input linear in time between internal
steps, the convention the trapezoidal rule integrates). On a track that keeps the forces in
the band (any ORE track) no step is refined.
"""

from dataclasses import dataclass
import math

import numpy as np

from vt_dynamics.engine.force_model import (DEFAULT_BLOCK_STEPS, DiscreteSizes, EngineError,
                                            N_FORCE_OUTPUTS, output_state_space)
from vt_dynamics.model.state_space import discretise_bilinear

#: The contact laws of the engine: the paper's linearised spring (default) and Hertz's.
CONTACT_LAWS = ('linear', 'hertz')
#: Newton stops when no wheel's compression changed by more than this [m] (k_H times it is
#: 1.5e-5 N: far below any force the model resolves, far above round-off of delta ~ 1e-4 m).
NEWTON_TOLERANCE_M = 1e-14
#: Iterations after which the Newton iteration is declared failed (it takes 1-3).
NEWTON_MAX_ITERATIONS = 50
#: While a wheel's total force is outside this band of Q0 (or the wheel is off the rail), the
#: next internal step is taken as :data:`REFINE_FACTOR` finer steps: a landing is an impact
#: on the stiffening contact, over in a millisecond, which 5 kHz steps cannot follow (the
#: landing peak of a 20 mrad dipped joint at 200 km/h is 9.5 % low with 5 substeps and no
#: refinement, 0.1 % with 20). Inside the band (any ORE track) the steps are never refined.
REFINE_BAND = (0.5, 2.0)
#: Refinement goes on this long after the forces came back into the band [s]: a wheel that
#: landed rattles (the track mass bounces between wheel and foundation, contacts under a
#: millisecond), and the landing instants, hence the sampled impact peaks, follow the whole
#: sequence.
REFINE_HOLD_S = 0.02
#: Fine steps per internal step while refined.
REFINE_FACTOR = 8


def check_contact(contact):
    """Return ``contact`` if it is one of :data:`CONTACT_LAWS`, else raise EngineError."""
    if contact not in CONTACT_LAWS:
        raise EngineError(f"contact = {contact!r} must be one of {', '.join(CONTACT_LAWS)}")
    return contact


def contact_loss_mask(forces_n, static_load_n, contact):
    """
    Return where a wheel has lost contact: dQ [N] (array) of the law ``contact``.

    Linear law: Q0 + dQ < 0 (a pull the contact cannot give: the model is outside its validity
    there). Hertz law: Q0 + dQ <= 0, i.e. exactly zero (the law gives dQ = -Q0 off the rail).
    """
    total = static_load_n + np.asarray(forces_n)
    return total < 0.0 if contact == 'linear' else total <= 0.0


def quasi_static_state(continuous, eta_m, eta_rate_mps=None):
    """
    Return the physical state (q, q') of the linear model's quasi-static start.

    Displacements are the static equilibrium of ``x' = A x + B u`` under eta [m] (shape (4,)),
    velocities the static response to the rate eta' [m/s] (default 0): the start of
    :meth:`~vt_dynamics.engine.force_model.DiscreteForceModel.start_at_equilibrium`, shape
    (n_states,).
    """
    eta = np.asarray(eta_m, dtype=float)
    rate = np.zeros_like(eta) if eta_rate_mps is None else np.asarray(eta_rate_mps, dtype=float)
    a, b = continuous.a, continuous.b
    n = a.shape[0] // 2
    static_map = -np.linalg.solve(a[n:, :n], b[n:])
    return np.concatenate([static_map @ eta, static_map @ rate])


@dataclass(frozen=True)
class HertzLaw:
    """
    The per-wheel Hertz law Q = C_H delta^(3/2) (delta > 0), 0 otherwise.

    Attributes
    ----------
    static_load_n : float
        Q0, the static wheel load [N].
    stiffness_n_per_m : float
        k_H, the tangent stiffness at Q0 [N/m] (the paper's linearised contact, per wheel).
    static_compression_m : float
        delta_0 = 3 Q0 / (2 k_H) [m].
    coefficient_n_per_m15 : float
        C_H = Q0 / delta_0^(3/2) [N/m^1.5].

    """

    static_load_n: float
    stiffness_n_per_m: float
    static_compression_m: float
    coefficient_n_per_m15: float

    @classmethod
    def from_params(cls, params):
        """Return the law whose tangent stiffness at the static wheel load is the paper's k_H."""
        q0, k_h = float(params.static_wheel_load_n), float(params.k_h)
        delta_0 = 1.5 * q0 / k_h
        return cls(q0, k_h, delta_0, q0 / (delta_0 * math.sqrt(delta_0)))

    def total_force_n(self, compression_m):
        """Return Q [N] of compressions delta [m] (arrays): C_H delta^1.5, 0 where delta <= 0."""
        delta = np.maximum(np.asarray(compression_m, dtype=float), 0.0)
        return self.coefficient_n_per_m15 * delta * np.sqrt(delta)

    def dynamic_force_n(self, relative_m):
        """Return Q - Q0 [N] of relative displacements s = z_w - z_r - eta [m] (arrays)."""
        return self.total_force_n(self.static_compression_m + np.asarray(relative_m)) - (
            self.static_load_n)


class HertzForceModel(DiscreteSizes):
    """
    The engine's model under the Hertz law: the linear Tustin model plus a per-step contact solve.

    The same interface as :class:`~vt_dynamics.engine.force_model.DiscreteForceModel` (``reset``,
    ``start_at_equilibrium``,
    ``run``, ``rebuild``, ``state``, ``physical_state``), the same inputs and outputs: eta_1..4
    at every internal step [m, positive down], out the per-wheel dynamic force Q - Q0 [N] (the
    Hertz force: exactly -Q0 while a wheel is off the rail) and the carbody accelerations.

    It steps one internal step at a time (the contact makes the recursion nonlinear, so no
    lifted block form exists); every step is the same code with the same shapes, so the live
    path (one sample per call) and a whole route give the same bits.

    Per internal step k, with x the discrete (shifted) state x_d[k] and the force rows of the
    discrete model split as y = C_f x + D_f u, the free force y_free = C_f x + D_f eta_k (the
    linear model's force) and E = D_f / k_H + I, the compressions s solve, per wheel::

        k_H s_i + sum_j E_ij r_j(s_j) = y_free_i,    r(s) = Q(delta_0 + s) - Q0 - k_H s,

    and the step's input is u_k = eta_k - r / k_H: one product [x, u_k] @ W then gives the next
    state, its free force rows and the step's accelerations.
    """

    def __init__(self, params, dt_s, block_length=DEFAULT_BLOCK_STEPS, substeps=1):
        """Discretise ``params`` at ``dt_s / substeps`` [s]; ``block_length`` is not used."""
        self._set_steps(dt_s, block_length, substeps)
        self._build(params)
        self.reset()

    def _build(self, params):
        self.params = params
        self.law = HertzLaw.from_params(params)
        self.continuous = output_state_space(params)
        self.discrete = discretise_bilinear(self.continuous, self.step_s)
        law = self.law
        self._coarse = _Stepper(self.discrete, law)
        self._fine = _Stepper(discretise_bilinear(self.continuous, self.step_s / REFINE_FACTOR),
                              law)
        a, b, c, d = self.continuous.a, self.continuous.b, self.continuous.c, self.continuous.d
        n, f = self.n_states, N_FORCE_OUTPUTS
        identity = np.eye(n)
        h = self.step_s

        def transposed(*blocks):
            return np.ascontiguousarray(np.hstack(blocks).T)

        # Conversions between the discrete states and the physical state xi = (q, q') of the
        # trapezoidal rule, all as [x, u] @ matrix: xi = M^-1 (x_d + h/2 B u) with
        # M = I - A h/2, and the discrete state of the next step x_d' = N xi + h/2 B u with
        # N = I + A h/2 (for the coarse step h and the fine one h / REFINE_FACTOR).
        inverse = np.linalg.inv(identity - 0.5 * h * a)
        self._to_physical_t = transposed(inverse, inverse @ (0.5 * h * b))
        self._to_coarse_t = transposed(identity + 0.5 * h * a, 0.5 * h * b)
        h_fine = h / REFINE_FACTOR
        self._to_fine_t = transposed(identity + 0.5 * h_fine * a, 0.5 * h_fine * b)
        inverse_fine = np.linalg.inv(identity - 0.5 * h_fine * a)
        self._fine_to_physical_t = transposed(inverse_fine, inverse_fine @ (0.5 * h_fine * b))
        #: The accelerations of a physical state: rows C_a xi + D_a u.
        self._accelerations_t = transposed(c[f:], d[f:])
        self._hold_steps = int(math.ceil(REFINE_HOLD_S / h))
        self._band = (law.static_load_n * (REFINE_BAND[0] - 1.0),
                      law.static_load_n * (REFINE_BAND[1] - 1.0))

    def reset(self):
        """Put the state at rest (all coordinates and velocities zero)."""
        self._set_state(np.zeros(self.n_states), last_step=None)

    def _set_state(self, state, last_step):
        """Set x_d (the state before the next internal step); ``last_step`` = (xi, u) or None."""
        #: The working vector [x_k, u_k] of the step product.
        self._vector = np.zeros(self.n_states + self.n_inputs)
        self._vector[:self.n_states] = state
        #: C_f x_k of the state, as plain floats.
        self._free = self._coarse.free_force(self._vector[:self.n_states])
        #: The remainders r of the last step [N]: the next step's Newton starts from them.
        self._remainders = [0.0] * self.n_inputs
        #: (physical state xi, u) of the last internal step taken, or None.
        self._step_before = last_step
        #: The last step taken, (discrete vector [x_d, u] or None, xi or None, u, eta), or None.
        self._last = None
        #: Internal steps still to refine after the forces came back into the band.
        self._hold = 0

    def start_at_equilibrium(self, eta_m, eta_rate_mps=None):
        """
        Start from the linear model's quasi-static state under eta [m] and its rate [m/s].

        The linear equilibrium (see
        :meth:`~vt_dynamics.engine.force_model.DiscreteForceModel.start_at_equilibrium`): on
        level track it is the Hertz one too; under a displaced start the Hertz remainder is of
        second order in the contact's deflection (a few newtons for an ORE track).
        """
        eta = np.asarray(eta_m, dtype=float)
        physical = quasi_static_state(self.continuous, eta, eta_rate_mps)
        self._set_state(self.tustin_state(physical, eta), last_step=None)

    def start_from_state(self, state):
        """Start from the discrete state x_d ``state`` (shape (n_states,))."""
        self._set_state(self.checked_state(state), last_step=None)

    @property
    def state(self):
        """Copy of the discrete state x_d[k] (the state before the next internal step)."""
        return self._vector[:self.n_states].copy()

    def physical_state(self):
        """Continuous state (q, q') at the last step taken, or None before any step."""
        return None if self._step_before is None else self._step_before[0].copy()

    def rebuild(self, params):
        """
        Switch to new parameters mid-run, continuing the physical trajectory.

        As :meth:`~vt_dynamics.engine.force_model.DiscreteForceModel.rebuild`: the new model
        continues from the physical
        state of the last step with the same (effective) input.
        """
        last = self._step_before
        self._build(params)
        if last is None:
            self.reset()
            return
        xi, u_last = last
        self._set_state(np.concatenate([xi, u_last]) @ self._to_coarse_t, last_step=last)

    def run(self, eta_m):
        """
        Step the model over consecutive internal inputs, as :meth:`DiscreteForceModel.run`.

        ``eta_m`` is the irregularity under axles 1..4 at consecutive internal steps [m],
        shape (n * substeps, 4); the outputs at every substeps-th internal step are Q - Q0
        per wheel [N], then the carbody accelerations [m/s^2, up], shape (n, n_out).

        """
        u = np.asarray(eta_m, dtype=float)
        substeps, n_in = self.substeps, self.n_inputs
        if u.ndim != 2 or u.shape[1] != n_in or u.shape[0] % substeps:
            raise ValueError(f'eta_m must have shape (n * {substeps}, {n_in}) (inputs at every '
                             f'internal step), got {u.shape}')
        outputs = np.empty((u.shape[0] // substeps, self.n_outputs))
        if u.shape[0]:
            self._step_all(u, outputs)
        return outputs

    def _step_all(self, eta, outputs):
        """
        Take the internal steps: a contact solve and one product each (a Python loop).

        A step whose forces leave :data:`REFINE_BAND` is taken again by
        :meth:`_refined_step` from the step before, and so are the steps after it until
        the forces have been back in the band for :data:`REFINE_HOLD_S`.
        """
        n, f, k_h = self.n_states, N_FORCE_OUTPUTS, self.law.stiffness_n_per_m
        solve, product_t = self._coarse.solve, self._coarse.product_t
        low, high = self._band
        eta_rows = eta.tolist()
        feed_rows = self._coarse.feed_through(eta).tolist()
        vector, free = self._vector, self._free
        substeps, remainders = self.substeps, self._remainders
        for k, (eta_k, feed_k) in enumerate(zip(eta_rows, feed_rows)):
            refine = self._hold > 0
            if not refine:
                forces = solve([free[i] + feed_k[i] for i in range(f)], remainders)
                # Leaving the band: this step is taken again, refined, from the last one.
                refine = self._last is not None and not low <= min(forces) <= max(
                    forces) <= high
            if refine:
                forces, u_k, xi, accelerations = self._refined_step(self._last, eta_k)
                vector[:n] = np.concatenate([xi, u_k]) @ self._to_coarse_t
                free = self._coarse.free_force(vector[:n])
                self._last = (None, xi, u_k, eta_k)
            else:
                u_k = [eta_k[i] - remainders[i] / k_h for i in range(f)]
                vector[n:] = u_k
                self._last = (vector.copy(), None, u_k, eta_k)
                result = vector @ product_t
                vector[:n] = result[:n]
                free = result[n:n + f].tolist()
                accelerations = result[n + f:]
            if (k + 1) % substeps == 0:
                row = outputs[k // substeps]
                row[:f] = forces
                row[f:] = accelerations
            if not low <= min(forces) <= max(forces) <= high:
                self._hold = self._hold_steps
            elif self._hold:
                self._hold -= 1
        self._free = free
        xi, u_last, _ = self._physical(self._last)
        self._step_before = (xi, np.array(u_last))

    def _physical(self, last):
        """(xi, u, eta) of a step recorded as (discrete vector or None, xi or None, u, eta)."""
        vector, xi, u_last, eta_last = last
        if xi is None:
            xi = vector @ self._to_physical_t
        return xi, u_last, eta_last

    def _refined_step(self, last, eta_next):
        """
        Take the next internal step as REFINE_FACTOR fine steps of the trapezoidal rule.

        From the physical state of the last step, with the input linear in time between the
        two internal steps (the engine's convention). Returns (Q - Q0, u, xi, accelerations)
        of the internal step reached.
        """
        xi, u_last, eta_last = self._physical(last)
        fine, k_h, f = self._fine, self.law.stiffness_n_per_m, N_FORCE_OUTPUTS
        n, remainders = self.n_states, self._remainders
        vector = np.concatenate([np.concatenate([xi, u_last]) @ self._to_fine_t, u_last])
        free = fine.free_force(vector[:n])
        for j in range(1, REFINE_FACTOR + 1):
            w = j / REFINE_FACTOR
            eta_j = [eta_last[i] + w * (eta_next[i] - eta_last[i]) for i in range(f)]
            feed = fine.feed
            total = [free[i] + sum(feed[i][m] * eta_j[m] for m in range(f)) for i in range(f)]
            forces = fine.solve(total, remainders)
            u_j = [eta_j[i] - remainders[i] / k_h for i in range(f)]
            vector[n:] = u_j
            if j < REFINE_FACTOR:
                result = vector @ fine.product_t
                vector[:n] = result[:n]
                free = result[n:n + f].tolist()
        xi = vector @ self._fine_to_physical_t
        accelerations = np.concatenate([xi, u_j]) @ self._accelerations_t
        return forces, u_j, xi, accelerations


class _Stepper:
    """One Tustin discretisation of the model with its step product and contact solver."""

    def __init__(self, discrete, law):
        d, f = discrete, N_FORCE_OUTPUTS
        k_h = law.stiffness_n_per_m
        #: D_f, the force rows' feed-through (4, 4), as rows of plain floats.
        self.feed = d.d[:f, :f].tolist()
        #: E = D_f / k_H + I: how the remainders move the forces (0.15 on the diagonal at 5 kHz).
        coupling = (d.d[:f, :f] / k_h + np.eye(f)).tolist()
        # One product per step, [x_k, u_k] @ W: x_{k+1} (n), C_f x_{k+1} (4), accelerations at
        # step k (the non-force rows of C x_k + D u_k). Stored transposed (vector @ matrix).
        stacked = np.vstack([np.hstack([d.a, d.b]),
                             np.hstack([d.c[:f] @ d.a, d.c[:f] @ d.b]),
                             np.hstack([d.c[f:], d.d[f:]])])
        self.product_t = np.ascontiguousarray(stacked.T)
        self.force_rows_t = np.ascontiguousarray(d.c[:f].T)
        self.solve = _contact_solver(k_h, law.static_load_n, law.static_compression_m,
                                     law.coefficient_n_per_m15, coupling)

    def free_force(self, state):
        """C_f x of a discrete state [N], as plain floats."""
        return (state @ self.force_rows_t).tolist()

    def feed_through(self, eta):
        """D_f eta of every step [N], shape (n, 4): elementwise, the same bits in any batch."""
        feed = self.feed
        columns = [eta[:, j] for j in range(N_FORCE_OUTPUTS)]
        rows = []
        for i in range(N_FORCE_OUTPUTS):
            total = columns[0] * feed[i][0]
            for j in range(1, N_FORCE_OUTPUTS):
                total = total + columns[j] * feed[i][j]
            rows.append(total)
        return np.stack(rows, axis=1)


def _contact_solver(k_h, q0, delta_0, coefficient, coupling):
    """
    Return solve(y_free, r) -> Q - Q0 per wheel: the compressions of one internal step.

    Per wheel a Newton iteration on F(s) = k_H s + E_ii r(s) - (y_free - sum_(j != i) E_ij r_j)
    = 0, started from the previous step's remainder r (updated in place), the other wheels'
    r taken from the previous pass (Jacobi). F is increasing and convex, so Newton converges
    monotonically; it stops when the error left after a step, (F'' / 2 F') step^2, is below
    :data:`NEWTON_TOLERANCE_M`. The off-diagonal E_ij are 1e-7 of E_ii, so one pass is enough
    unless the remainders moved so much that the coupling could shift a compression by more
    than the tolerance (a lift-off or a landing): then the pass is repeated. Plain floats,
    written out: for four scalars numpy's per-call cost would dominate.
    """
    wheels = range(len(coupling))
    diagonal = [coupling[i][i] for i in wheels]
    off = [[(j, coupling[i][j]) for j in wheels if j != i] for i in wheels]
    # Largest shift of a compression per newton of change in another wheel's remainder [m/N].
    off_gain = max(abs(weight) for row in off for _, weight in row) / (
        k_h * (1.0 - max(diagonal)))
    tolerance = NEWTON_TOLERANCE_M
    sqrt = math.sqrt
    curvature = 0.75 * coefficient  # d2Q/d delta2 = curvature / sqrt(delta)

    def solve(free, r):
        forces = [0.0] * len(free)
        for _ in range(NEWTON_MAX_ITERATIONS):
            previous = r[:]
            moved = 0.0
            for i in wheels:
                target = free[i]
                for j, weight in off[i]:
                    target -= weight * previous[j]
                weight = diagonal[i]
                s = (target - weight * previous[i]) / k_h
                for _ in range(NEWTON_MAX_ITERATIONS):
                    delta = delta_0 + s
                    if delta > 0.0:
                        root = sqrt(delta)
                        force = coefficient * delta * root
                        slope = k_h + weight * (1.5 * coefficient * root - k_h)
                        step = (k_h * s + weight * (force - q0 - k_h * s) - target) / slope
                        left = weight * curvature / root / (2.0 * slope) * step * step
                    else:  # off the rail: F is linear, Newton is exact
                        slope = k_h - weight * k_h
                        step = (k_h * s - weight * (q0 + k_h * s) - target) / slope
                        left = 0.0 if delta_0 + s - step <= 0.0 else abs(step)
                    s -= step
                    if left <= tolerance:
                        break
                else:
                    raise EngineError(f'the Hertz contact solve did not converge in '
                                      f'{NEWTON_MAX_ITERATIONS} iterations')
                delta = delta_0 + s
                force = coefficient * delta * sqrt(delta) if delta > 0.0 else 0.0
                forces[i] = force - q0
                r[i] = force - q0 - k_h * s
                moved = max(moved, abs(r[i] - previous[i]))
            if moved * off_gain <= tolerance:
                return forces
        raise EngineError('the Hertz contact solve did not converge between the wheels')

    return solve
