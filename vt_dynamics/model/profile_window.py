"""
The profile window: the recent irregularity samples and their streaming C2 cubic spline.

The engine asks it for the profile under each wheel at each output step. The spline's moment
recursion looks ``SPLINE_LAG_SAMPLES`` samples ahead (the engine's inherent latency) and starts
from a natural end at each segment, whose error has decayed after ``SPLINE_START_SAMPLES``.
"""

import bisect

import numpy as np

#: Up to this many query positions are interpolated with scalar arithmetic: the live path asks
#: for a few per sample, where numpy's per-call overhead costs more than the arithmetic.
SCALAR_INTERPOLATION_MAX_POSITIONS = 8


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
        if positions_m.size <= SCALAR_INTERPOLATION_MAX_POSITIONS:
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
