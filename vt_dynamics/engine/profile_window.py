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


#: Up to this many new samples, moments or intervals are set up with plain floats instead of
#: numpy (the live path brings one per message); the arithmetic, hence every bit, is the same.
SCALAR_MAX_NEW = 2


def _speed(t0_ns, x0_m, t1_ns, x1_m):
    """Leading axle's speed over a sample interval [m/ns]; floats or arrays alike."""
    return (x1_m - x0_m) / (t1_ns - t0_ns)


def _pairs(values):
    """(values[:-1], values[1:]) of a list."""
    return values[:-1], values[1:]


def _sweep(h_at, rhs_at, lag):
    """
    Gain and offset of a frozen moment: M_i = gain * M_(i-1) + offset.

    The spline equations on the ``lag`` samples of look-ahead with a parabolic run-out, swept
    back to sample i. ``h_at(k)`` and ``rhs_at(k)`` give the interval lengths and right-hand
    sides k places after the moment's left neighbour: floats for one moment, array slices for
    many; the same expressions either way, so the same bits.
    """
    denominator = 2.0 * h_at(lag) + 3.0 * h_at(lag + 1)
    gain = -h_at(lag) / denominator
    offset = rhs_at(lag) / denominator
    for step in range(lag, 0, -1):
        h_left, h_right = h_at(step - 1), h_at(step)
        denominator = 2.0 * (h_left + h_right) + h_right * gain
        gain, offset = -h_left / denominator, (rhs_at(step - 1) - h_right * offset) / denominator
    return gain, offset


def _cubic(x0, x1, z0, z1, moment0, moment1):
    """
    Horner form of a spline interval: (x0, 1 / h, a, b, c, d); floats or arrays alike.

    z = (1 - w) z0 + w z1 + ((1 - w)^3 - (1 - w)) m0 + (w^3 - w) m1 with m = M h^2 / 6,
    expanded in w = (x - x0) / h: z = a + w (b + w (c + w d)).
    """
    h = x1 - x0
    curvature = h * h / 6.0
    m0 = moment0 * curvature
    m1 = moment1 * curvature
    return x0, 1.0 / h, z0, (z1 - z0) - 2.0 * m0 - m1, 3.0 * m0, m1 - m0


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
        if self._end - first <= SCALAR_MAX_NEW:
            t, x = self._t[first:self._end].tolist(), self._x[first:self._end].tolist()
            for i in range(len(t) - 1):
                self._speed[first + i] = _speed(t[i], x[i], t[i + 1], x[i + 1])
        else:
            t, x = self._t[first:self._end], self._x[first:self._end]
            self._speed[first:self._end - 1] = _speed(t[:-1], x[:-1], t[1:], x[1:])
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
        if count <= SCALAR_MAX_NEW:
            # The live path (a moment per sample): the same arithmetic on plain floats, which
            # is cheaper than numpy's per-call cost at this size and gives the same bits.
            x, z = x.tolist(), z.tolist()
            h = [b - a for a, b in zip(x[:-1], x[1:])]
            rhs = [6.0 * (s1 - s0) for s0, s1 in zip(*_pairs(
                [(zb - za) / step for za, zb, step in zip(z[:-1], z[1:], h)]))]
            gains, offsets = [], []
            for i in range(count):
                gain, offset = _sweep(lambda k, i=i: h[i + k], lambda k, i=i: rhs[i + k], lag)
                gains.append(gain)
                offsets.append(offset)
        else:
            h = x[1:] - x[:-1]
            rhs = 6.0 * np.diff((z[1:] - z[:-1]) / h)
            gains, offsets = _sweep(lambda k: h[k:k + count], lambda k: rhs[k:k + count], lag)
            gains, offsets = gains.tolist(), offsets.tolist()
        # The recurrence itself is sequential: plain floats, a multiply-add each.
        moments = self._m
        previous = float(moments[first - 1])
        for index, (gain, offset) in enumerate(zip(gains, offsets), first):
            previous = gain * previous + offset
            moments[index] = previous
        self._frozen_end = last + 1
        self._set_cubics(first - 1, last)

    def _set_cubics(self, first, stop):
        """Horner coefficients of the spline intervals first .. stop - 1 (both moments frozen)."""
        if stop - first <= SCALAR_MAX_NEW:
            x, z = self._x[first:stop + 1].tolist(), self._z[first:stop + 1].tolist()
            m = self._m[first:stop + 1].tolist()
            for i in range(stop - first):
                self._cubic[first + i] = _cubic(x[i], x[i + 1], z[i], z[i + 1], m[i], m[i + 1])
            return
        cubic = self._cubic[first:stop]
        columns = _cubic(self._x[first:stop], self._x[first + 1:stop + 1], self._z[first:stop],
                         self._z[first + 1:stop + 1], self._m[first:stop],
                         self._m[first + 1:stop + 1])
        for column, values in enumerate(columns):
            cubic[:, column] = values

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
        # answer does not depend on whether later samples have arrived yet. (The method, not
        # np.searchsorted: the same search without the dispatch, 1 us a call live.)
        index = stamps.searchsorted(times, side='left') - 1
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
        index = self._x[self._start:self._frozen_end].searchsorted(positions_m, side='left') - 1
        np.minimum(index, self.usable_count - 2, out=index)
        np.maximum(index, 0, out=index)
        index += self._start
        cubic = self._cubic[index]
        w = (positions_m - cubic[..., 0]) * cubic[..., 1]
        return cubic[..., 2] + w * (cubic[..., 3] + w * (cubic[..., 4] + w * cubic[..., 5]))
