"""
The track estimator: a Kalman filter and fixed-lag smoother on the vehicle-track model.

Measured vertical accelerations in, the irregularity under each axle, the dynamic wheel
forces and their standard deviations out, on the 16-DOF state space the forward engine
integrates. The augmented state is::

    x = [ vehicle (32, the engine's Tustin state) | sensor biases (m) |
          prior state at the front node (4) | profile nodes 0..N: (z, dz/dx) each ]

- **Discretisation.** The vehicle is the engine's own: Tustin at dt / substeps, stepped
  ``substeps`` times per sample with the input evaluated at every internal instant, and a
  sample's measurement is ``C x_d[kS] + D u[kS]`` as the engine outputs ``Delta Q`` (the
  bilinear realisation, :func:`.state_space.discretise_bilinear`). Over one sample,
  ``x_d[(k+1)S] = A^S x_d[kS] + sum_i A^(S-1-i) B u[kS+i]``.
- **Irregularity shared by the axles.** The profile is a grid of nodes fixed in chainage,
  ``node_spacing_m`` apart, from just ahead of the leading axle to ``smoother_lag_m`` (or the
  rear axle, whichever is further) behind it. Each node holds z and its slope; the input of
  axle j is the cubic Hermite interpolant at its chainage, so the rear axles see the nodes the
  front one saw. The forward engine's input is smooth too (a C2 spline): a kinked estimator
  input would excite the stiff wheelset-track modes it does not see in the data.
- **Prior.** When the leading axle reaches the front node, a new node enters ahead of it,
  predicted from the front node's prior state over one spacing (:mod:`.prior`: the ORE PSD
  with a 100 m high-pass, an exact spatial Gauss-Markov step); the oldest node leaves.
- **Fixed-lag smoother.** Nodes stay in the state after the axles have passed them, so later
  measurements still correct them (state augmentation: the exact fixed-lag smoother for the
  nodes). A node is published once the leading axle is ``smoother_lag_m`` past it.
- **Biases** are states, constant with a slow random walk; the noise is white per sample.
- **Steady state (the cost).** At a constant speed the filter is periodic: the node spacing
  is set at the first sample to a whole number K of sample advances (``K v dt``, the largest
  not above ``node_spacing_m``), so the axles stand at the same places between nodes every K
  samples and the covariance recursion converges to a K-periodic solution (the periodic
  Riccati equation's). The full recursion (covariance of about 150 states per sample) runs
  from the start; after every node shift its predicted covariance is compared with the one K
  samples before, each entry scaled by ``sqrt(P_ii P_jj)``; once the largest change is at
  most ``steady_tolerance``, one more period is run in full and recorded (per phase: the
  gain, the measurement, output and transition matrices, the output standard deviations,
  the covariance), and from then on a sample is a few matrix-vector products with the
  recorded phase's matrices. A speed that differs from the grid's (any change of the float),
  a missing sensor, or a phase that does not match the record returns to the full recursion,
  from the recorded covariance of that phase (exact: it is the covariance the full
  recursion would hold there, to the tolerance), and the detection starts again.
  ``steady_tolerance = 0`` runs the full recursion at every sample.

One call per sample (:meth:`TrackEstimator.step`) for the live node and the offline command,
so both give the same bits (the switch to the steady state depends on the data's stamps,
values and speeds only).
"""

from dataclasses import dataclass
import math

import numpy as np

from vt_dynamics.contract import NANOSECONDS_PER_SECOND
from vt_dynamics.engine.force_model import check_substeps, DEFAULT_SUBSTEPS, rate_to_period_ns
from vt_dynamics.model.state_space import discretise_bilinear

from .prior import DEFAULT_LONGEST_WAVELENGTH_M, ore_prior
from .sensors import sensor_state_space, sensor_subset

#: Vehicle states held per coordinate at the start beyond the static response [m or rad].
START_DISPLACEMENT_STD = 5e-4
#: ... and per velocity [m/s or rad/s].
START_VELOCITY_STD = 1e-2
#: Default convergence tolerance of the periodic covariance (scaled entries) [-].
STEADY_TOLERANCE = 1e-4
#: Longest period [samples] whose recorded matrices are kept (below about 18 km/h at 1 kHz
#: with 0.5 m nodes the full recursion runs throughout; it is real time there too).
MAX_STEADY_PERIOD = 100


@dataclass(frozen=True)
class EstimatorConfig:
    """
    The estimator's declared models and its geometry.

    Attributes
    ----------
    sensors : str or tuple
        A subset name of :data:`.sensors.SENSOR_SUBSETS` or sensor names.
    rate_hz : float
        Sample rate of the accelerations [Hz].
    substeps : int
        Internal model steps per sample (the forward engine's default).
    noise_mps2 : float
        Standard deviation of each sensor's white noise per sample [m/s^2].
    bias_std_mps2 : float
        Prior standard deviation of each sensor's constant bias [m/s^2].
    bias_walk_mps2 : float
        Random walk of the bias per square root of a second [m/s^2/sqrt(s)].
    track : str or float
        ORE level of the prior ('low', 'high' or A [m rad]).
    longest_wavelength_m : float
        High-pass corner of the prior [m].
    node_spacing_m : float
        Spacing of the profile nodes [m].
    smoother_lag_m : float
        A profile node is published when the leading axle is this far past it [m].
    input_noise_m : float
        Model error on each axle's input per internal step [m] (the interpolant is not the
        truth's): process noise of the vehicle states.
    steady_tolerance : float
        Convergence tolerance of the periodic covariance before the switch to its recorded
        steady state [-]; 0 runs the full recursion at every sample.

    """

    sensors: object = 'all'
    rate_hz: float = 1000.0
    substeps: int = DEFAULT_SUBSTEPS
    noise_mps2: float = 0.02
    bias_std_mps2: float = 0.1
    bias_walk_mps2: float = 1e-3
    track: object = 'low'
    longest_wavelength_m: float = DEFAULT_LONGEST_WAVELENGTH_M
    node_spacing_m: float = 0.5
    smoother_lag_m: float = 25.0
    input_noise_m: float = 1e-6
    steady_tolerance: float = STEADY_TOLERANCE

    def checked(self):
        """Return the sensor tuple, or raise ValueError naming the first bad field."""
        for name in ('noise_mps2', 'bias_std_mps2', 'node_spacing_m'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} = {value!r} must be a positive finite number')
        for name in ('bias_walk_mps2', 'smoother_lag_m', 'input_noise_m',
                     'steady_tolerance'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} = {value!r} must be a finite number >= 0')
        if self.node_spacing_m > 1.0:
            raise ValueError(f'node_spacing_m = {self.node_spacing_m!r} must be <= 1 m (the '
                             'D1 band reaches 3 m)')
        return sensor_subset(self.sensors)


@dataclass
class EstimateStep:
    """
    The estimate of one sample (posterior at its stamp).

    Attributes
    ----------
    stamp_ns : int
    front_chainage_m : float
        Odometer chainage of the leading axle [m].
    irregularity_up_m, irregularity_std_m : numpy.ndarray
        z under axles 1..4 [m, up] and its standard deviation, shape (4,).
    forces_n, forces_std_n : numpy.ndarray
        Delta Q_1..4 [N] and standard deviation, shape (4,).
    profile : numpy.ndarray
        Smoothed profile nodes final at this sample: rows (chainage [m], z up [m], std [m]),
        shape (k, 3), usually 0 or 1 row.
    measured : bool
        False when a sensor's value was missing (non-finite): the update used the others,
        or none (prediction only).

    """

    stamp_ns: int
    front_chainage_m: float
    irregularity_up_m: np.ndarray
    irregularity_std_m: np.ndarray
    forces_n: np.ndarray
    forces_std_n: np.ndarray
    profile: np.ndarray
    measured: bool = True


class _Layout:
    """Column indices of the augmented state."""

    def __init__(self, n_vehicle, n_sensors, n_prior, n_nodes):
        self.n_vehicle = n_vehicle
        self.vehicle = np.arange(n_vehicle)
        self.bias = n_vehicle + np.arange(n_sensors)
        self.prior = n_vehicle + n_sensors + np.arange(n_prior)
        self.node0 = n_vehicle + n_sensors + n_prior
        self.n_nodes = n_nodes
        self.n = self.node0 + 2 * n_nodes


@dataclass
class _Phase:
    """One recorded sample of the periodic steady state (see the module docstring)."""

    shifts: int
    #: Update: x += gain (y - h x[update_columns]).
    update_columns: np.ndarray
    h: np.ndarray
    gain: np.ndarray
    #: Outputs out x[columns] with their std; transition x_v <- g x[columns].
    columns: np.ndarray
    out: np.ndarray
    std: np.ndarray
    g: np.ndarray
    #: Diagonal of the posterior covariance (the published nodes' std), shape (n,).
    posterior_diagonal: np.ndarray
    #: Covariance predicted at the end of the sample (to resume the full recursion).
    p_next: np.ndarray


class TrackEstimator:
    """
    The Kalman filter and fixed-lag smoother, one :meth:`step` per sample.

    Parameters
    ----------
    params : VehicleTrackParameters
    config : EstimatorConfig
    start_chainage_m : float
        Odometer chainage of the leading axle at the first sample [m].

    """

    def __init__(self, params, config=None, start_chainage_m=0.0):
        """Discretise the model and the prior; the first sample starts the filter."""
        self.config = config if config is not None else EstimatorConfig()
        self.sensors = self.config.checked()
        self.params = params
        self.period_ns = rate_to_period_ns(self.config.rate_hz)
        self.substeps = check_substeps(self.config.substeps, self.period_ns)
        self.dt_s = self.period_ns / NANOSECONDS_PER_SECOND
        self._build_model(params)
        self.prior = ore_prior(self.config.track, self.config.longest_wavelength_m)
        self.value_slope = self.prior.value_slope_map
        self.start_chainage_m = float(start_chainage_m)
        self._all_rows = np.arange(len(self.sensors))
        self._instant_fractions = np.arange(self.substeps) / self.substeps
        self._six = np.arange(6)
        self._axle_index = np.arange(4)[None, :, None]
        self._row_index = np.arange(4 * self.substeps)[:, None]
        self.samples = 0
        self.skipped_samples = 0
        #: Samples run with the recorded steady state (the rest: the full recursion).
        self.steady_samples = 0
        self.started = False
        self._table = self._recording = self._snapshot = None
        self._snapshot_sample = 0
        self._since_shift = 0

    def _build_model(self, params):
        step_s = self.dt_s / self.substeps
        discrete = discretise_bilinear(sensor_state_space(params, self.sensors), step_s)
        s = self.substeps
        a, b = discrete.a, discrete.b
        powers = [np.eye(a.shape[0])]
        for _ in range(s):
            powers.append(a @ powers[-1])
        self.a_sample = powers[s]
        #: A^(S-1-i) B side by side for internal instants i = 0..S-1, shape (32, 4 S).
        self.b_sample = np.hstack([powers[s - 1 - i] @ b for i in range(s)])
        self.c_force, self.d_force = discrete.c[:4], discrete.d[:4]
        self.c_meas, self.d_meas = discrete.c[4:], discrete.d[4:]
        self.axle_distances_m = np.asarray(params.axle_distances_behind_front_m)
        noise = self.config.input_noise_m ** 2
        self.q_vehicle = noise * self.b_sample @ self.b_sample.T
        continuous = sensor_state_space(params, self.sensors)
        n = continuous.n_states // 2
        static = -np.linalg.solve(continuous.a[n:, :n], continuous.b[n:])
        m = np.eye(2 * n) - 0.5 * step_s * continuous.a
        #: eta (4,) -> the discrete state of the static response (the engine's start).
        self.static_state = m[:, :n] @ static - 0.5 * step_s * continuous.b

    def _build_grid(self, speed):
        """Node spacing: K sample advances at the first speed (K = 0: no steady state)."""
        cfg = self.config
        advance = speed * self.dt_s
        whole = int(math.floor(cfg.node_spacing_m / advance * (1.0 + 1e-12)))
        self.grid_speed_mps = speed
        self.h_m = whole * advance if whole >= 1 else float(cfg.node_spacing_m)
        #: Samples per node spacing at the grid speed when the steady state may be used.
        self.period_samples = (whole if whole >= 1 and cfg.steady_tolerance > 0.0
                               and whole <= MAX_STEADY_PERIOD else 0)
        self.phi, self.q_prior = self.prior.transition(self.h_m)
        reach = max(cfg.smoother_lag_m, self.axle_distances_m[-1])
        n_nodes = int(math.ceil(reach / self.h_m)) + 4
        self.layout = _Layout(self.a_sample.shape[0], len(self.sensors), self.prior.n_states,
                              n_nodes)
        lay = self.layout
        nodes = lay.node0 + np.arange(2 * lay.n_nodes)
        #: Row order after a shift: nodes move back by one (two rows); node 0 is recomputed.
        self._shift_source = np.arange(lay.n)
        self._shift_source[nodes[2:]] = nodes[:-2]
        self._new_node = nodes[:2]
        #: The states whose std decides the convergence (the biases learn as 1/t, slowly).
        self._steady_rows = np.setdiff1d(np.arange(lay.n), lay.bias)

    # --- start ------------------------------------------------------------------------
    def _start(self, front_m, speed):
        self._build_grid(speed)
        lay, ns = self.layout, self.prior.n_states
        self.front_m = front_m
        #: Chainage of node 0; node i is at front_node_m - i h. Half a sample advance off
        #: the sample instants, so a shift never hangs on the rounding of a tie.
        self.front_node_m = front_m + self.h_m - 0.5 * speed * self.dt_s
        x = np.zeros(lay.n)
        p = np.zeros((lay.n, lay.n))
        # Joint stationary covariance of the chain: node i is i spacings behind node 0.
        sigma = self.prior.stationary_covariance()
        powers = [np.eye(ns)]
        for _ in range(lay.n_nodes):
            powers.append(self.phi @ powers[-1])
        cols = [lay.prior] + [lay.node0 + 2 * i + np.arange(2) for i in range(lay.n_nodes)]
        maps = [np.eye(ns)] + [self.value_slope] * lay.n_nodes
        lag_of = [0] + list(range(lay.n_nodes))
        for ci, mi, li in zip(cols, maps, lag_of):
            for cj, mj, lj in zip(cols, maps, lag_of):
                cov = powers[lj - li] @ sigma if lj >= li else sigma @ powers[li - lj].T
                p[np.ix_(ci, cj)] = mi @ cov @ mj.T
        bias = self.config.bias_std_mps2 ** 2
        p[lay.bias, lay.bias] = bias
        # The vehicle starts on the static response of the first profile under its axles.
        rows = self._profile_rows(front_m - self.axle_distances_m)
        start = self.static_state @ (-rows)
        p[:, lay.vehicle] = p @ start.T
        p[lay.vehicle, :] = p[:, lay.vehicle].T
        p[np.ix_(lay.vehicle, lay.vehicle)] = start @ p @ start.T
        n_dof = lay.vehicle.size // 2
        p[lay.vehicle, lay.vehicle] += np.repeat([START_DISPLACEMENT_STD ** 2,
                                                  START_VELOCITY_STD ** 2], n_dof)
        self.x, self.p = x, 0.5 * (p + p.T)
        self.next_publish_m = self.h_m * math.ceil(
            (front_m - self.axle_distances_m[-1] - self.front_node_m) / self.h_m
        ) + self.front_node_m
        self.started = True

    # --- profile interpolation -------------------------------------------------------------
    def _profile_rows(self, chainage_m):
        """Dense rows (k, n): z up [m] at the chainages by cubic Hermite between nodes."""
        rows = np.zeros((chainage_m.size, self.layout.n))
        cols, weights = self._hermite(chainage_m)
        for r in range(chainage_m.size):
            rows[r, cols[r]] += weights[r]
        return rows

    def _hermite(self, chainage_m):
        """Columns and weights (k, 4) of the Hermite interpolant at the chainages."""
        h = self.h_m
        back = (self.front_node_m - chainage_m) / h
        i = np.floor(back).astype(np.intp)
        if i.min() < 0 or i.max() >= self.layout.n_nodes - 1:
            raise ValueError('chainage outside the node grid (internal error)')
        t = 1.0 - (back - i)  # 0 at the older node i + 1, 1 at node i
        t2 = t * t
        t3 = t2 * t
        weights = np.empty((t.size, 4))
        weights[:, 0] = 2 * t3 - 3 * t2 + 1
        weights[:, 1] = h * (t3 - 2 * t2 + t)
        weights[:, 2] = -2 * t3 + 3 * t2
        weights[:, 3] = h * (t3 - t2)
        cols = np.empty((t.size, 4), dtype=np.intp)
        cols[:, 2] = self.layout.node0 + 2 * i
        cols[:, 3] = cols[:, 2] + 1
        cols[:, 0] = cols[:, 2] + 2
        cols[:, 1] = cols[:, 2] + 3
        return cols, weights

    def _sample_inputs(self, front_m):
        """
        Return the profile's columns and weights under the axles at a sample's S instants.

        Returns ``(columns, matrix)``: the node columns (k,) and the weights of the input
        u = -z of axle j at instant i on them, shape (S, 4, k). Over one sample an axle moves
        less than a node spacing, so it stays within three nodes: six columns per axle, a
        fixed shape (some weights zero).
        """
        s = self.substeps
        instants = front_m + self._speed * self.dt_s * self._instant_fractions
        positions = (instants[:, None] - self.axle_distances_m[None, :]).ravel()
        cols, weights = self._hermite(positions)
        first = cols.reshape(s, 4, 4)[:, :, 2].min(axis=0)  # newest node of each axle
        columns = (first[:, None] + self._six).ravel()
        matrix = np.zeros((s, 4, 24))
        offset = cols.reshape(s, 4, 4) - first[None, :, None] + 6 * self._axle_index
        matrix.reshape(s * 4, 24)[self._row_index, offset.reshape(s * 4, 4)] = -weights
        return columns, matrix

    # --- the recursion ---------------------------------------------------------------------
    def step(self, stamp_ns, accelerations_mps2, speed_mps):
        """
        Take one sample: update with its accelerations, publishable outputs, predict on.

        Parameters
        ----------
        stamp_ns : int
            Stamp of the sample [ns] (consecutive samples one period apart).
        accelerations_mps2 : array_like
            One value per configured sensor, in :attr:`sensors` order [m/s^2, up].
        speed_mps : float
            Vehicle speed [m/s], > 0, held over the coming period.

        Returns
        -------
        EstimateStep

        """
        y = np.asarray(accelerations_mps2, dtype=float)
        if y.shape != (len(self.sensors),):
            raise ValueError(f'accelerations must have shape ({len(self.sensors)},), got '
                             f'{y.shape}')
        speed = float(speed_mps)
        if not (math.isfinite(speed) and 0.0 < speed <= 150.0):
            raise ValueError(f'speed_mps = {speed_mps!r} must be in (0, 150] m/s')
        self._speed = speed
        if not self.started:
            self._start(self.start_chainage_m, speed)
        present = np.isfinite(y)
        measured = bool(present.all())
        phase = self._steady_phase(speed, measured)
        if phase is not None:
            result = self._steady_step(int(stamp_ns), y, phase)
        else:
            result = self._full_step(int(stamp_ns), y, present, measured)
        if not measured:
            self.skipped_samples += 1
        self.samples += 1
        return result

    def _steady_phase(self, speed, measured):
        """Return the recorded phase of this sample (grid shifted), or None: full recursion."""
        if self._table is None:
            return None
        index = self._since_shift + 1
        shifts = int(self.front_m + speed * self.dt_s > self.front_node_m)
        index = 0 if shifts else index
        if index < len(self._table) and measured and speed == self.grid_speed_mps:
            phase = self._table[index]
            if phase.shifts == shifts:
                if shifts:
                    self._shift(covariance=False)
                self._since_shift = index
                return phase
        # Resume the full recursion from the covariance the last sample predicted.
        self.p = self._table[self._since_shift].p_next.copy()
        self._table = None
        return None

    def _steady_step(self, stamp_ns, y, phase):
        x = self.x
        x += phase.gain @ (y - phase.h @ x[phase.update_columns])
        values = phase.out @ x[phase.columns]
        result = self._result(stamp_ns, values, phase.std, phase.posterior_diagonal, True)
        x[:self.layout.n_vehicle] = phase.g @ x[phase.columns]
        self.front_m += self._speed * self.dt_s
        self.steady_samples += 1
        return result

    def _full_step(self, stamp_ns, y, present, measured):
        speed = self._speed
        shifts = 0
        # The inputs of this sample's instants, with the grid ahead of the coming period.
        while self.front_m + speed * self.dt_s > self.front_node_m:
            self._shift()
            shifts += 1
        self._since_shift = 0 if shifts else self._since_shift + 1
        record = self._watch(shifts, measured, speed)
        columns, inputs = self._sample_inputs(self.front_m)
        update = None
        if measured:
            update = self._update(y, columns, inputs[0], self._all_rows)
        elif present.any():  # a sensor missing from this sample: update with the others
            self._update(y[present], columns, inputs[0], np.flatnonzero(present))
        active, out, std = self._outputs(columns, inputs[0])
        result = self._result(stamp_ns, out @ self.x[active], std, np.diag(self.p), measured)
        g_a = self._predict(active, inputs)
        if record:
            self._recording.append(_Phase(shifts, *update, active, out, std, g_a,
                                          np.diag(self.p).copy(), self.p.copy()))
        return result

    def _watch(self, shifts, measured, speed):
        """
        Detect the periodic steady state at node shifts; returns whether to record this sample.

        A period is K samples at the grid speed, every sample measured; the covariance after
        a shift is compared with the one a period before (entries scaled by
        sqrt(P_ii P_jj)); the first converged period is recorded, and the shift that
        completes the record switches to it (from the next sample).
        """
        period = self.period_samples
        if not (period and measured and speed == self.grid_speed_mps):
            self._snapshot = self._recording = None
            return False
        if shifts:
            if self._recording is not None:
                complete = len(self._recording) == period and self._since_shift == 0
                self._table = self._recording if complete else None
                self._recording = self._snapshot = None
                return False
            if (self._snapshot is not None and self.samples - self._snapshot_sample == period
                    and self._converged(self._snapshot)):
                self._recording = []
            self._snapshot, self._snapshot_sample = self.p.copy(), self.samples
        return self._recording is not None

    def _converged(self, before):
        """Whether the standard deviations of the non-bias states changed by <= tolerance."""
        keep = self._steady_rows
        now, then = np.diag(self.p)[keep], np.diag(before)[keep]
        change = np.abs(np.sqrt(now) - np.sqrt(then)) / np.sqrt(np.maximum(now, 1e-300))
        return float(change.max()) <= self.config.steady_tolerance

    def _update(self, y, columns, u_rows, rows):
        """Measurement update; returns (columns, H, gain) of the update."""
        lay = self.layout
        nv, m = lay.n_vehicle, y.size
        active = np.concatenate([np.arange(nv), lay.bias[rows], columns])
        h_a = np.zeros((m, active.size))
        h_a[:, :nv] = self.c_meas[rows]
        h_a[:, nv:nv + m] = np.eye(m)
        h_a[:, nv + m:] = self.d_meas[rows] @ u_rows
        pht = self.p[:, active] @ h_a.T
        innovation_cov = h_a @ pht[active]
        innovation_cov.flat[::m + 1] += self.config.noise_mps2 ** 2
        # P -= (P H^T) S^-1 (P H^T)^T as L L^T with S = c c^T: numpy computes L @ L.T with
        # the symmetric rank-k kernel, so P stays exactly symmetric (its entries span 1e-12
        # to 1e6, and an asymmetry left to grow wrecks the filter within tens of samples).
        inverse_factor = np.linalg.inv(np.linalg.cholesky(innovation_cov))
        spread = pht @ inverse_factor.T
        gain = spread @ inverse_factor
        self.x += gain @ (y - h_a @ self.x[active])
        self.p -= spread @ spread.T
        return active, h_a, gain

    def _outputs(self, columns, u_rows):
        """Return the columns, the map (8, k) of z under the axles and the forces, their std."""
        lay = self.layout
        nv = lay.n_vehicle
        active = np.concatenate([np.arange(nv), columns])
        out = np.zeros((8, active.size))
        out[:4, nv:] = -u_rows
        out[4:, :nv] = self.c_force
        out[4:, nv:] = self.d_force @ u_rows
        cov = out @ self.p[active][:, active]
        std = np.sqrt(np.maximum(np.einsum('ij,ij->i', cov, out), 0.0))
        return active, out, std

    def _result(self, stamp_ns, values, std, diagonal, measured):
        """Return the step's outputs, with the profile nodes final at this sample."""
        profile = []
        while self.next_publish_m <= self.front_m - self.config.smoother_lag_m:
            i = int(round((self.front_node_m - self.next_publish_m) / self.h_m))
            col = self.layout.node0 + 2 * i
            profile.append((self.next_publish_m, self.x[col],
                            math.sqrt(max(diagonal[col], 0.0))))
            self.next_publish_m += self.h_m
        return EstimateStep(stamp_ns, self.front_m, values[:4], std[:4], values[4:], std[4:],
                            np.array(profile, dtype=float).reshape(-1, 3), measured)

    def _predict(self, active, inputs):
        """Predict over the coming period; returns the vehicle transition on ``active``."""
        lay = self.layout
        nv = lay.n_vehicle
        # x_v <- A^S x_v + sum_i A^(S-1-i) B u_i, u_i = -z under the axles at instant i.
        g_a = np.empty((nv, active.size))
        g_a[:, :nv] = self.a_sample
        g_a[:, nv:] = self.b_sample @ inputs.reshape(-1, active.size - nv)
        p = self.p
        fp = g_a @ p[active]
        self.x[:nv] = g_a @ self.x[active]
        p[:nv] = fp
        p[:, :nv] = fp.T
        block = fp[:, active] @ g_a.T
        p[:nv, :nv] = 0.5 * (block + block.T) + self.q_vehicle
        bias = lay.bias
        p[bias, bias] += self.config.bias_walk_mps2 ** 2 * self.dt_s
        self.front_m += self._speed * self.dt_s
        return g_a

    def _shift(self, covariance=True):
        """Enter a new node ahead of node 0 (prior prediction); the oldest node leaves."""
        lay = self.layout
        source, new = self._shift_source, self._new_node
        f, vs = self.phi, self.value_slope
        for matrix in ('x', 'p') if covariance else ('x',):
            value = getattr(self, matrix)
            shifted = value[source]
            shifted[lay.prior] = f @ value[lay.prior]
            shifted[new] = vs @ shifted[lay.prior]
            if matrix == 'p':
                shifted = shifted[:, source]
                shifted[:, lay.prior] = shifted[:, lay.prior] @ f.T
                shifted[:, new] = shifted[:, lay.prior] @ vs.T
                noise_cols = np.concatenate([lay.prior, new])
                lift = np.vstack([np.eye(f.shape[0]), vs])
                shifted[np.ix_(noise_cols, noise_cols)] += lift @ self.q_prior @ lift.T
                # Round-off of the rank-m updates: the shift copies P anyway.
                shifted = 0.5 * (shifted + shifted.T)
            setattr(self, matrix, shifted)
        self.front_node_m += self.h_m
