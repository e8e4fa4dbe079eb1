"""
Streaming statistics of force signals: sliding-window RMS, whole-run RMS, stamp-grid checks.

All objects are fed chunks (numpy arrays) so a ROS callback only forwards message data.
"""

from dataclasses import dataclass
import math

import numpy as np

from vt_dynamics.checks import require_int


def _as_finite_1d(name, values):
    array = np.asarray(values, dtype=float).ravel()
    if not np.all(np.isfinite(array)):
        raise ValueError(f'{name} must be finite, got a non-finite value')
    return array


class SlidingRms:
    """
    RMS over the last ``window_samples`` samples, updated incrementally.

    A ring buffer holds the squares and a running sum is moved by (new - leaving) per sample,
    so a sample costs O(1) instead of O(window). That running sum is a long chain of additions
    and subtractions: after a burst leaves the window, the remaining small sum carries the
    absolute round-off of the large one, and errors add up with the number of updates. The sum
    is therefore recomputed exactly (``math.fsum``) every ``resum_every`` samples (default:
    one window), which costs O(window) once per window, i.e. O(1) amortised per sample.

    Parameters
    ----------
    window_samples : int
        Window length [samples], >= 1.
    resum_every : int, optional
        Samples between exact re-summations, 1 <= resum_every <= window_samples
        (default ``window_samples``).

    """

    def __init__(self, window_samples, resum_every=None):
        self._window = require_int('window_samples', window_samples)
        resum = self._window if resum_every is None else require_int(
            'resum_every', resum_every)
        if resum > self._window:
            raise ValueError(
                f'resum_every = {resum_every!r} must be <= window_samples = {window_samples!r}')
        self._resum_every = resum
        self._squares = np.zeros(self._window)
        self.reset()

    def reset(self):
        """Forget all samples (e.g. after a gap in the stream)."""
        self._squares[:] = 0.0
        self._count = 0
        self._sum = 0.0
        self._since_resum = 0

    @property
    def window_samples(self):
        """Window length [samples]."""
        return self._window

    @property
    def count(self):
        """Return the number of samples received since the last reset."""
        return self._count

    @property
    def filled(self):
        """Whether a whole window of samples has been received since the last reset."""
        return self._count >= self._window

    @property
    def value(self):
        """RMS over the last min(count, window) samples [unit of the input]; NaN if empty."""
        n = min(self._count, self._window)
        if n == 0:
            return math.nan
        return math.sqrt(max(self._sum, 0.0) / n)

    def update(self, values):
        """
        Add samples and return the RMS after each of them.

        Parameters
        ----------
        values : array_like
            New samples, shape (n,), finite.

        Returns
        -------
        numpy.ndarray
            RMS over the window ending at each new sample, shape (n,).

        """
        squares = np.square(_as_finite_1d('values', values))
        out = np.empty(squares.size)
        done = 0
        while done < squares.size:
            piece = min(squares.size - done, self._resum_every - self._since_resum)
            new = squares[done:done + piece]
            global_index = self._count + np.arange(piece)
            slots = global_index % self._window
            leaving = np.where(global_index >= self._window, self._squares[slots], 0.0)
            sums = self._sum + np.cumsum(new - leaving)
            self._squares[slots] = new
            self._count += piece
            self._since_resum += piece
            if self._since_resum >= self._resum_every:
                self._sum = math.fsum(self._squares)
                sums[-1] = self._sum
                self._since_resum = 0
            else:
                self._sum = float(sums[-1])
            in_window = np.minimum(global_index + 1, self._window)
            out[done:done + piece] = np.sqrt(np.maximum(sums, 0.0) / in_window)
            done += piece
        return out


class RunRms:
    """
    RMS, peak and count over a whole run, with compensated summation of the squares.

    Each chunk is summed exactly (``math.fsum``) and added to a Neumaier-compensated total,
    so a run of 10^8 samples loses no digits to the order of summation.
    """

    def __init__(self):
        self.reset()

    def reset(self):
        """Forget all samples."""
        self._total = 0.0
        self._compensation = 0.0
        self._count = 0
        self._peak = 0.0

    def update(self, values):
        """Add samples, shape (n,), finite."""
        array = _as_finite_1d('values', values)
        if array.size == 0:
            return
        chunk = math.fsum(np.square(array))
        total = self._total + chunk
        if abs(self._total) >= abs(chunk):
            self._compensation += (self._total - total) + chunk
        else:
            self._compensation += (chunk - total) + self._total
        self._total = total
        self._count += array.size
        self._peak = max(self._peak, float(np.max(np.abs(array))))

    @property
    def count(self):
        """Return the number of samples received."""
        return self._count

    @property
    def sum_of_squares(self):
        """Sum of the squared samples [unit^2]."""
        return self._total + self._compensation

    @property
    def value(self):
        """RMS over the run [unit of the input]; NaN if empty."""
        if self._count == 0:
            return math.nan
        return math.sqrt(self.sum_of_squares / self._count)

    @property
    def peak_abs(self):
        """Largest absolute sample [unit of the input]; 0 if empty."""
        return self._peak


#: Event kinds reported by :class:`StampedStream`.
GAP = 'gap'
REPEAT = 'repeat'
BACKWARDS = 'backwards'
PERIOD_CHANGE = 'period_change'
#: An off-grid step longer than this many periods is a gap onto a new grid, not a new period
#: (a producer restarted; no sample rate falls tenfold off its own grid).
REGRID_GAP_PERIODS = 10


@dataclass(frozen=True)
class StreamEvent:
    """
    An irregularity in a stream of stamps.

    Attributes
    ----------
    kind : str
        One of ``'gap'``, ``'repeat'``, ``'backwards'``, ``'period_change'``.
    index : int
        Position of the offending stamp in the chunk given to :meth:`StampedStream.update`.
    stamp_s : float
        The offending stamp [s].
    lost_samples : int
        For a gap, the grid points missed (negative for a period change that revises the
        previous gap); otherwise 0.
    period_s : float
        Sample period in force after the event [s].
    detail : str
        Human-readable description.

    """

    kind: str
    index: int
    stamp_s: float
    lost_samples: int
    period_s: float
    detail: str


class StampedStream:
    """
    Check stamps against the grid t0 + k * dt and report gaps, repeats, reversals, new periods.

    The grid is anchored at the first stamp; the period is ``period_s`` if given, otherwise
    learnt from the first two stamps. Each new stamp is rounded to its grid index k:

    * k = previous + 1: in order;
    * k > previous + 1: ``'gap'``, k - previous - 1 samples lost;
    * k = previous: ``'repeat'`` (dropped);
    * k < previous: ``'backwards'`` (dropped);
    * off the grid by more than ``tolerance`` periods after more than
      :data:`REGRID_GAP_PERIODS` periods: ``'gap'`` of the whole periods in between, the grid
      re-anchored at this stamp with the same period (a restarted producer);
    * off the grid by more than ``tolerance`` periods otherwise: ``'period_change'``, the grid
      is re-anchored at this stamp with the new spacing as period.

    A rate that drops to an integer fraction (e.g. 2 kHz to 1 kHz) stays on the old grid and
    first looks like a gap; when a second consecutive step has the same multiple of the period,
    it is reported as ``'period_change'`` with a negative ``lost_samples`` that revises the
    previous gap. Callers should reset spectral windows on every event but ``'repeat'``.

    Parameters
    ----------
    period_s : float, optional
        Expected sample period [s], > 0; learnt from the stream if omitted.
    tolerance : float
        Allowed distance of a stamp from the grid [periods], 0 < tolerance < 0.5.

    """

    def __init__(self, period_s=None, tolerance=0.1):
        if period_s is not None:
            period_s = float(period_s)
            if not math.isfinite(period_s) or period_s <= 0.0:
                raise ValueError(f'period_s = {period_s!r} must be a positive finite time [s]')
        tolerance = float(tolerance)
        if not 0.0 < tolerance < 0.5:
            raise ValueError(f'tolerance = {tolerance!r} must be in (0, 0.5) periods')
        self._initial_period = period_s
        self._tolerance = tolerance
        self.reset()

    def reset(self):
        """Forget the grid and the counters."""
        self._period = self._initial_period
        self._anchor = None
        self._index = 0
        self._last_stamp = None
        self._last_step = 1
        self.received = 0
        self.accepted = 0
        self.lost_samples = 0
        self.repeats = 0
        self.backwards = 0
        self.period_changes = 0

    @property
    def period_s(self):
        """Sample period in force [s]; None until known."""
        return self._period

    def update(self, stamps_s):
        """
        Check a chunk of stamps.

        Parameters
        ----------
        stamps_s : array_like
            Stamps [s], shape (n,), finite, in arrival order.

        Returns
        -------
        tuple
            (events, accepted): the :class:`StreamEvent` list, and a bool mask, shape (n,),
            False for stamps to drop (repeats and backward stamps).

        """
        stamps = _as_finite_1d('stamps_s', stamps_s)
        events = []
        accepted = np.ones(stamps.size, dtype=bool)
        for position, stamp in enumerate(stamps.tolist()):
            self.received += 1
            event = self._check(position, stamp)
            if event is not None:
                events.append(event)
                if event.kind in (REPEAT, BACKWARDS):
                    accepted[position] = False
            if accepted[position]:
                self.accepted += 1
        return events, accepted

    def _reanchor(self, stamp, period):
        self._anchor = stamp
        self._index = 0
        self._period = period
        self._last_stamp = stamp
        self._last_step = 1

    def _check(self, position, stamp):
        if self._anchor is None:
            self._reanchor(stamp, self._period)
            return None
        if self._period is None:
            spacing = stamp - self._last_stamp
            if spacing <= 0.0:
                return self._drop(position, stamp, spacing)
            self._reanchor(stamp, spacing)
            return None
        grid = (stamp - self._anchor) / self._period
        index = round(grid)
        if abs(grid - index) > self._tolerance:
            spacing = stamp - self._last_stamp
            if spacing <= self._tolerance * self._period:
                return self._drop(position, stamp, spacing)
            if spacing > REGRID_GAP_PERIODS * self._period:
                # A long hole onto another grid (a restarted producer anchors a new one):
                # the same period, the whole periods in the hole missing.
                missing = int(spacing // self._period) - 1
                self._reanchor(stamp, self._period)
                self.lost_samples += missing
                return StreamEvent(GAP, position, stamp, missing, self._period,
                                   f'gap: {missing} samples missing before stamp {stamp!r} s '
                                   '(then a new grid)')
            old = self._period
            self._reanchor(stamp, spacing)
            self.period_changes += 1
            return StreamEvent(PERIOD_CHANGE, position, stamp, 0, spacing,
                               f'sample period changed from {old!r} s to {spacing!r} s')
        step = index - self._index
        if step <= 0:
            return self._drop(position, stamp, step * self._period)
        previous_step, self._last_step = self._last_step, step
        self._index = index
        self._last_stamp = stamp
        if step == 1:
            return None
        if step == previous_step:
            revised = -(step - 1)
            self.lost_samples += revised
            old = self._period
            self._reanchor(stamp, step * old)
            self.period_changes += 1
            return StreamEvent(PERIOD_CHANGE, position, stamp, revised, self._period,
                               f'sample period changed from {old!r} s to {self._period!r} s '
                               f'(the previous gap of {step - 1} samples was the first step)')
        self.lost_samples += step - 1
        return StreamEvent(GAP, position, stamp, step - 1, self._period,
                           f'gap: {step - 1} samples missing before stamp {stamp!r} s')

    def _drop(self, position, stamp, spacing):
        if abs(spacing) <= self._tolerance * (self._period or 0.0) or spacing == 0.0:
            self.repeats += 1
            return StreamEvent(REPEAT, position, stamp, 0, self._period,
                               f'repeated stamp {stamp!r} s')
        self.backwards += 1
        return StreamEvent(BACKWARDS, position, stamp, 0, self._period,
                           f'stamp {stamp!r} s is {-spacing!r} s behind the last one')
