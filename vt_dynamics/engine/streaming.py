"""
The streaming engine: irregularity samples in, per-axle dynamic wheel forces out.

The live node, the offline bag processor and the tests all drive this one class, so their
numbers cannot drift apart::

    samples (stamp, chainage, z) -> ProfileWindow -> eta_j(t_k) -> DiscreteForceModel -> dQ_1..4
                                                                   (and carbody accelerations)

- Time follows the input stamps: output step k of a synchronised segment is at
  ``t_k = t_origin + k * dt`` (integer nanoseconds), where ``t_origin`` is the stamp of the
  segment's first sample. The same input gives the same output however fast it arrives.
- The model steps ``substeps`` times per output step (internal step dt / substeps, the
  profile evaluated at every one) and outputs every substeps-th: a kink in the track (a
  dipped joint) excites the 700 Hz track-on-contact mode, which Tustin at the 1 kHz output
  rate alone gets 3 % wrong in the P2 force (``test_isolated_defect``).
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

One path for every caller: :meth:`StreamingEngine.push_sample` (the live node's call, one
sample) and :meth:`StreamingEngine.push` (arrays: bags, studies) run the same code and give the
same bits however the samples are grouped. The profile is evaluated with elementwise
arithmetic only (no BLAS, no ``pow``), so each value is the same alone or in an array; the
model's block grid is fixed by the segment, not by the calls
(:class:`~vt_dynamics.engine.force_model.DiscreteForceModel`).
``test_engine`` holds this for any grouping, and ``test_forces_fixture`` holds both to a stored
fixture. Parts: :mod:`.force_model`, :mod:`.profile_window`, :mod:`.input_checks`,
:mod:`.engine_types`.
"""

import math

import numpy as np

from vt_dynamics.contract import NANOSECONDS_PER_SECOND

from vt_dynamics.engine.force_model import (check_substeps, DEFAULT_BLOCK_STEPS, DEFAULT_SUBSTEPS,
                                            DiscreteForceModel, rate_to_period_ns)
from vt_dynamics.engine.hertz_contact import check_contact, HertzForceModel
from vt_dynamics.engine.input_checks import (classify_sample, InputLimits, REJECTION_KINDS,
                                             RESYNC_KINDS)
from vt_dynamics.engine.outputs import engine_output, INPUT_LOST
from vt_dynamics.engine.profile_window import ProfileWindow, SPLINE_START_SAMPLES

#: At most this many samples from the scan position are checked one by one with scalar code
#: (the live path: one sample per message), where numpy's per-call overhead dominates; the
#: verdicts are the same either way.
SCALAR_SCAN_MAX_SAMPLES = 8
#: Samples checked per vectorised chunk of a bulk push: bounds the temporaries, and a bad
#: sample is found within one chunk.
SCAN_CHUNK_SAMPLES = 4096


#: Stamps are int64 nanoseconds (ROS time as the node decodes it); others are refused.
_INT64_RANGE = (-2**63, 2**63 - 1)


def _stamp_ns(value):
    """Return one stamp as an int [ns], or raise ValueError for one that is no int64."""
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        stamp = int(value)
    else:
        as_float = float(value)
        if not (math.isfinite(as_float) and as_float.is_integer()):
            raise ValueError(f'stamp_ns = {value!r} is not a whole number of nanoseconds')
        stamp = int(as_float)
    if not _INT64_RANGE[0] <= stamp <= _INT64_RANGE[1]:
        raise ValueError(f'stamp_ns = {value!r} is outside the int64 range of ROS stamps')
    return stamp


def _stamps_ns(values):
    """Return stamps as a 1-D int64 array [ns], or raise ValueError naming the first bad one."""
    array = np.atleast_1d(np.asarray(values))
    if array.dtype.kind in 'iub':
        if array.dtype.kind == 'u' and array.size and array.max() > _INT64_RANGE[1]:
            raise ValueError(f'stamps_ns: {int(array.max())!r} is outside the int64 range')
        return array.astype(np.int64)
    as_float = array.astype(float)
    bad = ~np.isfinite(as_float)
    bad[~bad] = (as_float[~bad] != np.round(as_float[~bad])) | (
        np.abs(as_float[~bad]) >= 2.0**63)
    if bad.any():
        index = int(np.flatnonzero(bad)[0])
        raise ValueError(f'stamps_ns[{index}] = {array.ravel()[index]!r} is not a whole number '
                         'of nanoseconds in the int64 range')
    return as_float.astype(np.int64)


class StreamingEngine:
    """
    Irregularity samples in, per-axle dynamic wheel forces out, on a fixed time grid.

    Parameters
    ----------
    params : VehicleTrackParameters
    rate_hz : float
        Output (sample) rate [Hz]: one output step every 1/rate_hz, on the grid
        t_origin + k / rate_hz; the period must be a whole number of nanoseconds. The model
        steps internally at ``rate_hz * substeps``.
    limits : InputLimits
        Plausibility limits for the input.
    block_length : int
        Output steps per block of the anchored recursion (speed only: results equal to
        round-off for any length, and bit-equal for any grouping of the input at one length).
    substeps : int
        Internal model steps per output step (the output stays on the ``rate_hz`` grid);
        must divide the output period into whole nanoseconds.
    contact : str
        The contact law: ``'linear'`` (the paper's k_H, the default: the lifted block
        recursion) or ``'hertz'`` (Q = C_H delta^1.5 with loss of contact,
        :mod:`.hertz_contact`); the outputs are Q - Q0 either way.

    """

    def __init__(self, params, rate_hz=1000.0, limits=None, block_length=DEFAULT_BLOCK_STEPS,
                 substeps=DEFAULT_SUBSTEPS, contact='linear'):
        """Build the discrete model and start unsynchronised."""
        self.period_ns = rate_to_period_ns(rate_hz)
        self.rate_hz = NANOSECONDS_PER_SECOND / self.period_ns
        self.substeps = check_substeps(substeps, self.period_ns)
        #: Internal step [ns]: output step k is internal step k * substeps.
        self.step_ns = self.period_ns // self.substeps
        self.limits = limits if limits is not None else InputLimits()
        #: The contact law, ``'linear'`` or ``'hertz'``.
        self.contact = check_contact(contact)
        model_class = DiscreteForceModel if contact == 'linear' else HertzForceModel
        self.model = model_class(params, self.period_ns / NANOSECONDS_PER_SECOND,
                                 block_length, self.substeps)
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

        The sample is checked with scalar code (cheaper than numpy for one sample); the
        outputs come from the same code as :meth:`push`.

        Returns
        -------
        EngineOutput

        """
        stamp_ns, chainage_m, z_up_m = _stamp_ns(stamp_ns), float(chainage_m), float(z_up_m)
        last = self.window.last_sample()
        verdict = classify_sample(self.limits, stamp_ns, chainage_m, z_up_m,
                                  last is not None, *(last if last is not None else (0, 0.0)))
        if verdict is None:
            self._accept_one(stamp_ns, chainage_m, z_up_m)
            return engine_output(self._compute_due_steps(), [])
        kind, message = verdict
        self.counts[kind] += 1
        events = [(kind, 0, message)]
        if kind != 'gap':
            return engine_output(None, events)
        steps = self._compute_due_steps()
        self.reset()
        self._accept_one(stamp_ns, chainage_m, z_up_m)
        return engine_output(steps, events)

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
        return engine_output(steps, [(INPUT_LOST, 0, message)])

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
        stamps = _stamps_ns(stamps_ns)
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
        if not out_stamps:
            return engine_output(None, events)
        return engine_output((np.concatenate(out_stamps), np.concatenate(out_forces)), events)

    def _scan(self, stamps, chainage, z_up, start):
        """
        Find how far samples from ``start`` can be accepted in bulk, and the first event.

        Checks are vectorised over chunks assuming each sample follows the previous one; the
        first failing sample is then judged against the last accepted sample.
        """
        if stamps.size - start <= SCALAR_SCAN_MAX_SAMPLES:
            # Live path (one sample per message): plain scalar checks are far cheaper.
            last = self.window.last_sample()
            has_prev = last is not None
            prev_t, prev_x = last if has_prev else (0, 0.0)
            verdict = classify_sample(self.limits, int(stamps[start]),
                                      float(chainage[start]), float(z_up[start]), has_prev,
                                      prev_t, prev_x)
            if verdict is None:
                return start + 1, None
            return start, (verdict[0], start, verdict[1])
        limits = self.limits
        chunk_end = min(stamps.size, start + SCAN_CHUNK_SAMPLES)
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
        verdict = classify_sample(self.limits, int(s[first]), float(x[first]),
                                  float(z[first]), bool(has_prev[first]), int(prev_t[first]),
                                  float(prev_x[first]))
        if verdict is None:  # the vectorised screen is conservative: accept and go on
            return index + 1, None
        return index, (verdict[0], index, verdict[1])

    def _accept_one(self, stamp_ns, chainage_m, z_up_m):
        if self.origin_ns is None:
            self.origin_ns = stamp_ns
        last = self.window.last_sample()
        self.window.append(stamp_ns, chainage_m, z_up_m)
        self.accepted_count += 1
        self.last_input_stamp_ns = stamp_ns
        if last is not None:
            self._note_speed(last[0], last[1], stamp_ns, chainage_m)

    def _note_speed(self, stamp_0_ns, chainage_0_m, stamp_1_ns, chainage_1_m):
        """Set the implied speed from two consecutive accepted samples [m/s]."""
        if stamp_1_ns > stamp_0_ns:
            self.implied_speed_mps = (chainage_1_m - chainage_0_m) * NANOSECONDS_PER_SECOND / (
                stamp_1_ns - stamp_0_ns)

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
            self._note_speed(previous[0], previous[1], int(stamps[-1]), float(chainage[-1]))

    def _first_covered_step(self, first_step, last_step):
        """First output step whose rear axle is past the spline's start-up samples, or None."""
        window = self.window
        steps = np.arange(first_step, last_step + 1, dtype=np.int64)
        front = window.front_chainage(steps * self.period_ns, self.origin_ns)
        covered = front - self.axle_distances_m[-1] >= window.chainage_m[SPLINE_START_SAMPLES]
        return int(steps[np.argmax(covered)]) if covered.any() else None

    def _eta_at(self, internal_steps):
        """
        Irregularity under each wheel at internal steps [m, positive down], shape (n, 4).

        Also returns the wheels' chainages [m], shape (4, n): one sorted row per axle, the
        layout in which the spline lookup is fastest.
        """
        front = self.window.front_chainage(internal_steps * self.step_ns, self.origin_ns)
        positions = front[None, :] - self.axle_distances_m[:, None]
        # The model's eta is positive downwards (the paper's convention).
        return -self.window.interpolate(positions).T, positions

    def _compute_due_steps(self):
        """Step the model to the last output step the profile covers; (stamps, outputs)."""
        window = self.window
        usable = window.usable_count
        if usable < SPLINE_START_SAMPLES + 2:
            return None
        # The leading axle may advance up to the last sample whose spline moment is frozen.
        last_step = (int(window.stamps_ns[usable - 1]) - self.origin_ns) // self.period_ns
        if last_step < self.next_step:
            return None
        first_step = self.next_step
        substeps = self.substeps
        if not self.started:
            first_step = self._first_covered_step(first_step, last_step)
            if first_step is None:
                self.next_step = last_step + 1
                return None
        # Output step k from internal steps (k - 1) S + 1 .. k S (the profile at each); a start
        # also takes the internal step before, for the input rate.
        begin = (first_step - 1) * substeps + (1 if self.started else 0)
        internal = np.arange(begin, last_step * substeps + 1, dtype=np.int64)
        eta, positions = self._eta_at(internal)
        if not self.started:
            rate = (eta[1] - eta[0]) * (NANOSECONDS_PER_SECOND / self.step_ns)
            eta = eta[1:]
            self.model.start_at_equilibrium(eta[0], rate)
            self.started = True
        outputs = self.model.run(eta)  # forces, then accelerations
        self.next_step = last_step + 1
        stamps = self.origin_ns + np.arange(first_step, last_step + 1,
                                            dtype=np.int64) * self.period_ns
        self.output_count += stamps.size
        self.last_output_stamp_ns = int(stamps[-1])
        # Keep the rear axle's interval and its left neighbour; older samples are not needed.
        rear_index = int(window.chainage_m.searchsorted(positions[-1, -1], side='right')) - 2
        window.drop_before(max(0, rear_index))
        return stamps, outputs
