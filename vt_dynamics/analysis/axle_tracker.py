"""
Streaming statistics of one axle's dynamic wheel force, as the force monitor keeps them.

Pure numpy (no ROS): fed chunks of stamps [ns] and forces [N] in arrival order, it checks
the stamps (gaps, repeats, backwards, period changes), keeps the sliding and the run RMS,
the window peaks and a Welch spectrum of the recent signal.
"""

from collections import deque
import math

import numpy as np

from vt_dynamics.analysis.running import (BACKWARDS, GAP, PERIOD_CHANGE, REPEAT, RunRms,
                                          SlidingRms, StampedStream)
from vt_dynamics.analysis.spectra import WelchEstimator
from vt_dynamics.checks import require_positive
from vt_dynamics.contract import NANOSECONDS_PER_SECOND


class AxleTracker:
    """
    Streaming statistics of one axle's force: stamp checks, sliding/run RMS, Welch, peaks.

    Pure numpy (no ROS): fed chunks of stamps [ns] and forces [N] in arrival order.

    Parameters
    ----------
    window_s : float
        Sliding RMS window [s].
    spectrum_window_s, spectrum_segment_s : float
        Welch analysis length and segment [s].
    max_gap_s : float
        A forward stamp jump above this starts a new run (restart) [s].

    """

    def __init__(self, window_s, spectrum_window_s, spectrum_segment_s, max_gap_s):
        self.window_s = require_positive('window_s', window_s, 's')
        self.spectrum_window_s = require_positive('spectrum_window_s', spectrum_window_s, 's')
        self.spectrum_segment_s = require_positive(
            'spectrum_segment_s', spectrum_segment_s, 's')
        if self.spectrum_segment_s > self.spectrum_window_s:
            raise ValueError(f'spectrum_segment_s = {spectrum_segment_s!r} must be <= '
                             f'spectrum_window_s = {spectrum_window_s!r} [s]')
        self.max_gap_s = require_positive('max_gap_s', max_gap_s, 's')
        self.run = RunRms()
        self.received = 0
        self.gaps = 0
        self.lost_samples = 0
        self.period_changes = 0
        self.restarts = 0
        self.repeats = 0
        self.spectrum_resets = 0
        self.spectrum_error = ''
        #: dQ at or below this counts as a loss of contact: -Q0 (the owner sets it; -inf = never).
        self.contact_loss_threshold_n = -math.inf
        #: Samples (whole life, across restarts) with dQ <= contact_loss_threshold_n.
        self.contact_loss_samples = 0
        self._begin_run()

    def _begin_run(self):
        self.stream = StampedStream()
        self.epoch_ns = None
        self.sliding = None
        self.welch = None
        self._windows_period_s = None
        self._held = []
        self.run.reset()
        self.max_dq_n = -math.inf
        self.min_dq_n = math.inf
        self.latest_stamp_ns = None
        self._peaks = deque()

    @property
    def period_s(self):
        """Sample period in force [s], None until two stamps arrived."""
        return self.stream.period_s

    def _is_restart(self, event):
        if event.kind == BACKWARDS:
            return True
        if event.kind == GAP:
            return (event.lost_samples + 1) * event.period_s > self.max_gap_s
        return event.kind == PERIOD_CHANGE and event.period_s > self.max_gap_s

    def update(self, stamps_ns, forces_n):
        """
        Add a chunk.

        Parameters
        ----------
        stamps_ns : numpy.ndarray
            Header stamps [ns], int64, shape (n,), in arrival order.
        forces_n : numpy.ndarray
            Delta Q [N], shape (n,), finite.

        """
        stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
        forces_n = np.asarray(forces_n, dtype=float)
        self.received += stamps_ns.size
        start = 0
        while start < stamps_ns.size:
            if self.epoch_ns is None:
                self.epoch_ns = int(stamps_ns[start])
            # Until the period is known the stream learns it from two stamps: feed those alone
            # so every later piece is cut with a known period.
            take = stamps_ns.size - start if self.stream.period_s is not None else min(
                2, stamps_ns.size - start)
            stamps = stamps_ns[start:start + take]
            relative_s = (stamps - self.epoch_ns) * 1e-9
            events, accepted = self.stream.update(relative_s)
            stop, restart = take, False
            for event in events:
                if self._is_restart(event):
                    stop, restart = event.index, True
                    break
            cuts = []
            for event in events:
                if event.index >= stop:
                    break
                if event.kind == REPEAT:
                    self.repeats += 1
                elif event.kind == GAP:
                    self.gaps += 1
                    self.lost_samples += event.lost_samples
                    cuts.append(event.index)
                elif event.kind == PERIOD_CHANGE:
                    self.period_changes += 1
                    if event.lost_samples < 0:
                        # The previous "gap" was the first step at the new rate.
                        self.gaps -= 1
                        self.lost_samples += event.lost_samples
                    cuts.append(event.index)
            bounds = [0] + cuts + [stop]
            for piece_start, piece_stop in zip(bounds[:-1], bounds[1:]):
                if piece_start in cuts:
                    self._reset_windows()
                mask = accepted[piece_start:piece_stop]
                chunk = slice(start + piece_start, start + piece_stop)
                self._consume(stamps_ns[chunk][mask], forces_n[chunk][mask])
            start += stop
            if restart:
                self.restarts += 1
                self._begin_run()

    def _reset_windows(self):
        if self.welch is not None and self.welch.contiguous_samples:
            self.spectrum_resets += 1
        self.sliding = None
        self.welch = None
        self._windows_period_s = None

    def _configure_windows(self, period_s):
        self._windows_period_s = period_s
        self.sliding = SlidingRms(max(1, int(round(self.window_s / period_s))))
        try:
            self.welch = WelchEstimator(1.0 / period_s, self.spectrum_window_s,
                                        self.spectrum_segment_s)
            self.spectrum_error = ''
        except ValueError as exc:
            self.welch = None
            self.spectrum_error = str(exc)

    def _consume(self, stamps_ns, forces_n):
        if stamps_ns.size == 0:
            return
        period = self.stream.period_s
        if period is None:
            self._held.append((stamps_ns, forces_n))
            return
        if self._held:
            stamps_ns = np.concatenate([s for s, _ in self._held] + [stamps_ns])
            forces_n = np.concatenate([f for _, f in self._held] + [forces_n])
            self._held = []
        if self._windows_period_s != period:
            self._configure_windows(period)
        self.sliding.update(forces_n)
        if self.welch is not None:
            self.welch.update(forces_n)
        self.run.update(forces_n)
        chunk_max = float(np.max(forces_n))
        chunk_min = float(np.min(forces_n))
        chunk_abs = max(chunk_max, -chunk_min)
        self.max_dq_n = max(self.max_dq_n, chunk_max)
        self.min_dq_n = min(self.min_dq_n, chunk_min)
        # Samples without contact (see __init__): the linear model's wheel load Q0 + dQ is
        # negative there, the Hertz law's exactly zero (dQ = -Q0), hence <=.
        self.contact_loss_samples += int(np.count_nonzero(
            forces_n <= self.contact_loss_threshold_n))
        self.latest_stamp_ns = int(stamps_ns[-1])
        self._peaks.append((self.latest_stamp_ns, chunk_max, chunk_abs, chunk_min))
        horizon_ns = self.latest_stamp_ns - int(self.window_s * NANOSECONDS_PER_SECOND)
        while self._peaks and self._peaks[0][0] <= horizon_ns:
            self._peaks.popleft()

    @property
    def rms_window_n(self):
        """Sliding RMS [N]; NaN before data."""
        return math.nan if self.sliding is None else self.sliding.value

    @property
    def window_peaks_n(self):
        """(max dQ, max |dQ|) over the chunks of the last window_s [N]; NaN before data."""
        if not self._peaks:
            return math.nan, math.nan
        return (max(peak[1] for peak in self._peaks), max(peak[2] for peak in self._peaks))

    @property
    def window_min_dq_n(self):
        """Minimum dQ over the chunks of the last window_s [N] (most unloading); NaN before."""
        if not self._peaks:
            return math.nan
        return min(peak[3] for peak in self._peaks)

    def spectrum(self):
        """(frequency_hz, psd [N^2/Hz]) of the last spectrum window, or None."""
        return None if self.welch is None else self.welch.estimate()
