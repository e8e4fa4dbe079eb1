"""
Messages in, estimates out: the one path of the live ``track_estimator`` node and ``estimate``.

Accelerations arrive one message per sensor and sample, the speed on its own topic and rate.
:class:`EstimatorStream` assembles them into samples and runs the estimator, by rules that
depend on the messages' stamps only, never on their arrival order, so the live node and the
offline command (which feed the same messages) give the same bits:

- A sample (stamp t) is taken once every configured sensor has either a value for it or a
  later stamp (each topic arrives in order, so that sensor's value for t is lost and is left
  out of the sample's update), and once a speed message stamped at or after t has arrived.
  Its speed is that of the last speed message stamped at or before t (samples before the
  first speed are dropped).
- Samples are taken in stamp order, one period apart. A missing stamp (every sensor lost)
  up to :data:`MAX_PREDICTED_GAP_S` is bridged by prediction steps; a longer gap, or a stamp
  off the period grid, restarts the estimator with the odometer carried on.
- A message for a stamp already taken is late: counted, dropped.
- At the end of a bag, the samples after the last speed message, or with a sensor whose
  value never came, are not estimated: the live node would still wait for them.
"""

import bisect
import math

import numpy as np

from vt_dynamics.contract import NANOSECONDS_PER_SECOND

from .kalman import TrackEstimator

#: Longest run of lost samples bridged by prediction [s]; a longer one restarts the filter.
MAX_PREDICTED_GAP_S = 0.2
#: The latest stamp of a sensor that has sent nothing yet (before every stamp) [ns].
NO_STAMP = -2 ** 63


class EstimatorStream:
    """
    Assemble samples from per-sensor messages and run :class:`.kalman.TrackEstimator`.

    Parameters
    ----------
    params, config, start_chainage_m
        As for :class:`.kalman.TrackEstimator`.

    """

    def __init__(self, params, config, start_chainage_m=0.0):
        """Start with no sample; the estimator starts at the first complete one."""
        self.params, self.config = params, config
        self.estimator = TrackEstimator(params, config, start_chainage_m)
        self.sensors = self.estimator.sensors
        self.period_ns = self.estimator.period_ns
        self._pending = {}
        self._pending_stamps = []
        self._index = {name: i for i, name in enumerate(self.sensors)}
        #: Latest stamp received from each sensor (NO_STAMP: none yet).
        self._latest = [NO_STAMP] * len(self.sensors)
        self._speed_stamps, self._speeds = [], []
        self.last_stamp_ns = None
        self.counts = {'late': 0, 'before_speed': 0, 'bridged': 0, 'restarts': 0,
                       'incomplete': 0, 'bad_speed': 0}

    def add_acceleration(self, sensor, stamp_ns, value_mps2):
        """Take one sensor's reading [m/s^2, up]; returns the estimates now ready (list)."""
        index = self._index[sensor]
        stamp = int(stamp_ns)
        if self.last_stamp_ns is not None and stamp <= self.last_stamp_ns:
            self.counts['late'] += 1
            return []
        row = self._pending.get(stamp)
        if row is None:
            row = self._pending[stamp] = np.full(len(self.sensors), np.nan)
            bisect.insort(self._pending_stamps, stamp)
        row[index] = float(value_mps2)
        if stamp > self._latest[index]:
            self._latest[index] = stamp
        # Only a sample at or before the oldest latest stamp can be ready.
        if min(self._latest) < self._pending_stamps[0]:
            return []
        return self._drain()

    def add_speed(self, stamp_ns, speed_mps):
        """Take one speed message [m/s]; returns the estimates now ready (list)."""
        speed = float(speed_mps)
        stamp = int(stamp_ns)
        if not (math.isfinite(speed) and speed > 0.0) or (
                self._speed_stamps and stamp <= self._speed_stamps[-1]):
            self.counts['bad_speed'] += 1
            return []
        self._speed_stamps.append(stamp)
        self._speeds.append(speed)
        return self._drain()

    def _ready(self, stamp):
        if not self._speed_stamps or self._speed_stamps[-1] < stamp:
            return False
        # Each topic arrives in order (reliable DDS, a bag's log order): a sensor that has
        # sent a later stamp will not send this one. Arrival order across topics does not
        # matter, so live and offline take the same samples with the same values.
        oldest = min(self._latest)
        if oldest != stamp:  # every sensor past the stamp, or one not there yet
            return oldest > stamp
        values = self._pending[stamp]
        return all(math.isfinite(value) or latest > stamp
                   for value, latest in zip(values, self._latest))

    def _drain(self):
        out = []
        while self._pending_stamps and self._ready(self._pending_stamps[0]):
            stamp = self._pending_stamps.pop(0)
            values = self._pending.pop(stamp)
            index = bisect.bisect_right(self._speed_stamps, stamp) - 1
            if index < 0:
                self.counts['before_speed'] += 1
                continue
            if not np.all(np.isfinite(values)):
                self.counts['incomplete'] += 1
            out.extend(self._take(stamp, values, self._speeds[index]))
        # Speeds older than the one in use are no longer needed.
        if not out:
            return out
        keep = max(0, bisect.bisect_right(self._speed_stamps, self.last_stamp_ns or 0) - 1)
        del self._speed_stamps[:keep], self._speeds[:keep]
        return out

    def _take(self, stamp, values, speed):
        out = []
        last = self.last_stamp_ns
        if last is not None and stamp - last != self.period_ns:
            gap = stamp - last
            missing = gap // self.period_ns - 1
            if gap % self.period_ns or (
                    missing * self.period_ns > MAX_PREDICTED_GAP_S * NANOSECONDS_PER_SECOND):
                self._restart(speed * (gap - self.period_ns) / NANOSECONDS_PER_SECOND)
            else:
                nothing = np.full(len(self.sensors), np.nan)
                for k in range(1, missing + 1):
                    out.append(self.estimator.step(last + k * self.period_ns, nothing, speed))
                self.counts['bridged'] += missing
        out.append(self.estimator.step(stamp, values, speed))
        self.last_stamp_ns = stamp
        return out

    def _restart(self, advance_m):
        estimator = self.estimator
        front = (estimator.front_m if estimator.started else estimator.start_chainage_m)
        self.estimator = TrackEstimator(self.params, self.config, front + advance_m)
        self.counts['restarts'] += 1
