"""
The profile window: the recent irregularity samples and their streaming C2 cubic spline.

The engine asks it for the profile under each wheel at each output step. The spline's moment
recursion looks ``SPLINE_LAG_SAMPLES`` samples ahead (the engine's inherent latency) and starts
from a natural end at each segment, whose error has decayed after ``SPLINE_START_SAMPLES``.
"""

import numpy as np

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
    global spline's to a fraction of a percent of the curvature.

    Once both its moments are frozen, each interval gets its cubic in Horner form, and each
    sample interval the leading axle's speed, so that an evaluation is one row lookup and a
    few multiply-adds. Everything is elementwise arithmetic (and one scalar recurrence for the
    moments), so every value is the same whether samples arrive one by one or in bulk.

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
        #: Per sample interval i: the leading axle's speed (x_{i+1} - x_i) / (t_{i+1} - t_i)
        #: [m/ns].
        self._speed = np.empty(self._capacity)
        #: Per spline interval i: x_i, 1 / h_i and the cubic's coefficients a, b, c, d in
        #: w = (x - x_i) / h_i, so z = a + w (b + w (c + w d)).
        self._cubic = np.empty((self._capacity, 6))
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
        for name in ('_t', '_x', '_z', '_m', '_speed', '_cubic'):
            old = getattr(self, name)
            new = np.empty((capacity,) + old.shape[1:], dtype=old.dtype)
            new[:held] = old[self._start:self._end]
            setattr(self, name, new)
        self._frozen_end -= self._start
        self._start, self._end = 0, held

    def append(self, stamp_ns, chainage_m, z_m):
        """Append one accepted sample and freeze what can be frozen."""
        self.extend((stamp_ns,), (chainage_m,), (z_m,))

    def extend(self, stamps_ns, chainage_m, z_m):
        """Append accepted samples (already validated, increasing) and freeze what can be."""
        count = len(stamps_ns)
        self._make_room(count)
        end = self._end
        self._t[end:end + count] = stamps_ns
        self._x[end:end + count] = chainage_m
        self._z[end:end + count] = z_m
        self._end = end + count
        first = max(self._start, end - 1)
        t, x = self._t[first:self._end], self._x[first:self._end]
        self._speed[first:self._end - 1] = (x[1:] - x[:-1]) / (t[1:] - t[:-1])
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
        count = last - first + 1
        x = self._x[first - 1:last + lag + 2]
        z = self._z[first - 1:last + lag + 2]
        h = x[1:] - x[:-1]
        rhs = 6.0 * np.diff((z[1:] - z[:-1]) / h)
        # Moment first + i from the spline equations on its look-ahead, swept back to it: the
        # sweep is the same for every i, so it runs over all of them at once.
        h_left, h_right = h[lag:lag + count], h[lag + 1:lag + 1 + count]
        denominator = 2.0 * h_left + 3.0 * h_right
        gain = -h_left / denominator
        offset = rhs[lag:lag + count] / denominator
        for step in range(lag, 0, -1):
            h_left, h_right = h[step - 1:step - 1 + count], h[step:step + count]
            denominator = 2.0 * (h_left + h_right) + h_right * gain
            gain, offset = (-h_left / denominator,
                            (rhs[step - 1:step - 1 + count] - h_right * offset) / denominator)
        # The recurrence itself is sequential: plain floats, a multiply-add each.
        moments = self._m
        previous = float(moments[first - 1])
        for index, (g, o) in enumerate(zip(gain.tolist(), offset.tolist()), first):
            previous = g * previous + o
            moments[index] = previous
        self._frozen_end = last + 1
        self._set_cubics(first - 1, last)

    def _set_cubics(self, first, stop):
        """Horner coefficients of the spline intervals first .. stop - 1 (both moments frozen)."""
        x0, x1 = self._x[first:stop], self._x[first + 1:stop + 1]
        z0, z1 = self._z[first:stop], self._z[first + 1:stop + 1]
        h = x1 - x0
        curvature = h * h / 6.0
        m0 = self._m[first:stop] * curvature
        m1 = self._m[first + 1:stop + 1] * curvature
        # z = (1 - w) z0 + w z1 + ((1 - w)^3 - (1 - w)) m0 + (w^3 - w) m1, expanded in w.
        cubic = self._cubic[first:stop]
        cubic[:, 0] = x0
        cubic[:, 1] = 1.0 / h
        cubic[:, 2] = z0
        cubic[:, 3] = (z1 - z0) - 2.0 * m0 - m1
        cubic[:, 4] = 3.0 * m0
        cubic[:, 5] = m1 - m0

    def drop_before(self, index):
        """Forget the samples before ``index`` (bounded memory)."""
        if index > 0:
            self._start = min(self._start + int(index), self._frozen_end)

    def front_chainage(self, times_ns, origin_ns):
        """
        Chainage of the leading axle at times within the stamps [m], linear in time.

        Parameters
        ----------
        times_ns : numpy.ndarray
            Times as offsets from ``origin_ns`` [ns], int64, any shape.
        origin_ns : int
            The segment's origin stamp [ns].

        Notes
        -----
        Elementwise arithmetic only, so a value is the same whether asked for alone or in an
        array (the engine's live and offline paths rely on it).

        """
        stamps = self.stamps_ns
        times = np.asarray(times_ns, dtype=np.int64) + origin_ns
        # side='left': a time on a stamp belongs to the interval that ends there, so the
        # answer does not depend on whether later samples have arrived yet.
        index = np.searchsorted(stamps, times, side='left') - 1
        np.minimum(index, stamps.size - 2, out=index)
        np.maximum(index, 0, out=index)
        index += self._start
        return self._x[index] + (times - self._t[index]) * self._speed[index]

    def interpolate(self, positions_m):
        """
        Evaluate the profile z at chainages between samples whose moments are frozen [m].

        Parameters
        ----------
        positions_m : numpy.ndarray
            Query chainages [m], any shape, within [x_0, x_{usable_count - 1}]; each row
            sorted is fastest (the search starts from the previous hit).

        Notes
        -----
        Elementwise arithmetic only (no BLAS, no ``pow``), so a value does not depend on the
        array it is part of.

        """
        # side='left': see front_chainage (a knot belongs to the interval that ends there).
        index = np.searchsorted(self._x[self._start:self._frozen_end], positions_m,
                                side='left') - 1
        np.minimum(index, self.usable_count - 2, out=index)
        np.maximum(index, 0, out=index)
        index += self._start
        cubic = self._cubic[index]
        w = (positions_m - cubic[..., 0]) * cubic[..., 1]
        return cubic[..., 2] + w * (cubic[..., 3] + w * (cubic[..., 4] + w * cubic[..., 5]))
