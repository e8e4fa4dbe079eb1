"""
Vehicle speed along the route, and when the leading wheelset passes each chainage.

The stamps of an irregularity stream follow from it (``irregularity_source``,
``make-profile``, the HIL kit's profiles).
"""

import math

import numpy as np


def _log1p_ratio(u):
    """Return log(1 + u) / u, with its limit 1 at u = 0 (u > -1), vectorised."""
    u = np.asarray(u, dtype=float)
    small = np.abs(u) < 1e-6
    safe = np.where(small, 1.0, u)
    return np.where(small, 1.0 - u / 2.0 + u * u / 3.0, np.log1p(safe) / safe)


def _expm1_ratio(u):
    """Return (exp(u) - 1) / u, with its limit 1 at u = 0, vectorised."""
    u = np.asarray(u, dtype=float)
    small = np.abs(u) < 1e-6
    safe = np.where(small, 1.0, u)
    return np.where(small, 1.0 + u / 2.0 + u * u / 6.0, np.expm1(safe) / safe)


class SpeedSchedule:
    """
    Vehicle speed as a function of chainage, and the exact passing time of each chainage.

    The speed is piecewise linear in chainage between the given points and constant outside
    them. With v linear on a segment, dt = dx / v integrates to a logarithm:
    t(s) = ln(1 + g s / v_a) / g for the slope g = dv/dx (s / v_a when g = 0), evaluated
    through log1p so equal or nearly equal speeds lose no accuracy.

    Parameters
    ----------
    speed_mps : float or sequence of (float, float)
        A constant speed [m/s], or (chainage_m, speed_mps) points with strictly increasing
        chainages and positive finite speeds.
    start_chainage_m : float
        Chainage where t = 0 [m] (the leading wheelset passes it at time zero).

    """

    def __init__(self, speed_mps, start_chainage_m=0.0):
        if np.ndim(speed_mps) == 0:
            points = [(0.0, speed_mps)]
        else:
            points = list(speed_mps)
            if not points:
                raise ValueError('speed_mps: the list of (chainage_m, speed_mps) points is empty')
        try:
            table = np.array(points, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(
                f'speed_mps = {speed_mps!r} must be a number [m/s] or a list of '
                '(chainage_m, speed_mps) pairs') from None
        if table.ndim != 2 or table.shape[1] != 2:
            raise ValueError(
                f'speed_mps = {speed_mps!r} must be a list of (chainage_m, speed_mps) pairs')
        chainage, speed = table[:, 0], table[:, 1]
        if not np.all(np.isfinite(chainage)):
            raise ValueError(f'speed schedule chainages {chainage.tolist()!r} must be finite')
        bad = ~(np.isfinite(speed) & (speed > 0.0))
        if np.any(bad):
            raise ValueError(
                f'speed_mps = {speed[bad][0]!r} must be a positive finite speed [m/s]')
        if np.any(np.diff(chainage) <= 0.0):
            raise ValueError(
                f'speed schedule chainages {chainage.tolist()!r} must be strictly increasing')
        start = float(start_chainage_m)
        if not math.isfinite(start):
            raise ValueError(f'start_chainage_m = {start_chainage_m!r} must be finite [m]')
        self._chainage = chainage
        self._speed = speed
        self._slope = np.diff(speed) / np.diff(chainage)
        segment_time = np.diff(chainage) / speed[:-1] * _log1p_ratio(
            np.diff(speed) / speed[:-1])
        self._knot_time = np.concatenate(([0.0], np.cumsum(segment_time)))
        self._time_offset = 0.0
        self._time_offset = float(self.time_at(start))

    @property
    def points(self):
        """Return the (chainage_m, speed_mps) points, shape (n_points, 2)."""
        return np.column_stack((self._chainage, self._speed))

    def speed_at(self, chainage_m):
        """Speed [m/s] at the chainages [m], same shape."""
        return np.interp(np.asarray(chainage_m, dtype=float), self._chainage, self._speed)

    def time_at(self, chainage_m):
        """
        Time [s] at which the leading wheelset reaches each chainage [m], same shape.

        Strictly increasing in chainage; zero at ``start_chainage_m``, negative before it.
        """
        segment, s, v_a, slope = self._segments(self._chainage, chainage_m)
        time = self._knot_time[segment] + s / v_a * _log1p_ratio(slope * s / v_a)
        return time - self._time_offset

    def _segments(self, knots, values):
        """Segment index, offset into it, its start speed and slope, for each value."""
        values = np.asarray(values, dtype=float)
        segment = np.clip(np.searchsorted(knots, values, side='right') - 1,
                          0, self._chainage.size - 1)
        offset = values - knots[segment]
        slope = np.concatenate((self._slope, [0.0]))[segment]
        # Before the first point the speed is constant: the linear formula with zero slope.
        return segment, offset, self._speed[segment], np.where(offset < 0.0, 0.0, slope)

    def chainage_at(self, time_s):
        """Chainage [m] the leading wheelset reaches at each time [s] (inverse of time_at)."""
        segment, tau, v_a, slope = self._segments(
            self._knot_time, np.asarray(time_s, dtype=float) + self._time_offset)
        return self._chainage[segment] + v_a * tau * _expm1_ratio(slope * tau)
