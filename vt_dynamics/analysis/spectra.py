"""
Welch power spectral densities of force signals, streaming, and a self-describing array layout.

PSD convention: one-sided, density scaling, so the variance of the signal is the integral of
the PSD over frequency, ``sigma^2 = integral_0^(fs/2) P(f) df``; a force gives N^2/Hz. Hann
window, 50 % overlap, each segment's mean removed (a static wheel load would otherwise leak into
the lowest bins through the window's side lobes).

Message layout (for ``std_msgs/Float64MultiArray``, built here without ROS): a 2 x n row-major
array, row 0 the frequencies [Hz], row 1 the PSD. ``layout.dim[0]`` has label
``'frequency_hz|psd_n2_per_hz'`` (the row names, in order, joined by ``|``), size 2 and
stride 2 n; ``layout.dim[1]`` has label ``'frequency_bin'``, size n and stride n;
``data_offset`` is 0. A receiver needs nothing but the message to rebuild both axes.
"""

import math

import numpy as np

from vt_dynamics.checks import require_positive

#: Label of the frequency row in a packed spectrum.
FREQUENCY_ROW_LABEL = 'frequency_hz'
#: Default label of the PSD row in a packed spectrum (a force PSD).
FORCE_PSD_ROW_LABEL = 'psd_n2_per_hz'
#: Label of the bin dimension in a packed spectrum.
BIN_DIMENSION_LABEL = 'frequency_bin'


def welch_psd(values, sample_rate_hz, segment_samples):
    """
    One-sided Welch PSD (Hann window, 50 % overlap, density scaling, mean removed).

    Parameters
    ----------
    values : array_like
        Uniformly sampled signal, shape (n,), n >= segment_samples, finite.
    sample_rate_hz : float
        Sample rate [Hz], > 0.
    segment_samples : int
        Samples per Welch segment, >= 2; the bin spacing is sample_rate_hz / segment_samples.

    Returns
    -------
    tuple of numpy.ndarray
        (frequency_hz, psd): shapes (segment_samples // 2 + 1,); psd in unit^2/Hz.

    """
    rate = require_positive('sample_rate_hz', sample_rate_hz, 'Hz')
    if isinstance(segment_samples, bool) or int(segment_samples) != segment_samples \
            or int(segment_samples) < 2:
        raise ValueError(f'segment_samples = {segment_samples!r} must be an integer >= 2')
    segment = int(segment_samples)
    signal = np.asarray(values, dtype=float).ravel()
    if signal.size < segment:
        raise ValueError(
            f'values has {signal.size} samples, fewer than segment_samples = {segment}')
    if not np.all(np.isfinite(signal)):
        raise ValueError('values must be finite')
    # Deferred: scipy.signal takes seconds to import, paid by every node start.
    from scipy.signal import welch
    return welch(signal, fs=rate, window='hann', nperseg=segment, noverlap=segment // 2,
                 detrend='constant', return_onesided=True, scaling='density')


def band_power(frequency_hz, psd, band_hz=None):
    """
    Integral of a PSD over a frequency band, by bins (the Welch/Parseval sum).

    Each bin whose centre lies in [low, high] contributes psd * bin spacing, which for a Welch
    PSD reproduces the variance of the signal (the integral of a line is captured whole when
    the band holds the main lobe, about 2 bins either side for Hann).

    Parameters
    ----------
    frequency_hz : array_like
        Uniformly spaced bin frequencies [Hz], shape (n,), n >= 2.
    psd : array_like
        PSD [unit^2/Hz], shape (n,).
    band_hz : tuple of float, optional
        (low, high) [Hz], low <= high; default the whole axis.

    Returns
    -------
    float
        Power (variance) in the band [unit^2].

    """
    frequency = np.asarray(frequency_hz, dtype=float).ravel()
    density = np.asarray(psd, dtype=float).ravel()
    if frequency.size < 2 or frequency.shape != density.shape:
        raise ValueError(
            f'frequency_hz and psd must have equal length >= 2, got {frequency.size} '
            f'and {density.size}')
    spacing = np.diff(frequency)
    if not np.allclose(spacing, spacing[0], rtol=1e-9) or spacing[0] <= 0.0:
        raise ValueError('frequency_hz must be uniformly spaced and increasing')
    if band_hz is None:
        low, high = frequency[0], frequency[-1]
    else:
        low, high = (float(v) for v in band_hz)
        if not low <= high:
            raise ValueError(f'band_hz = {band_hz!r} must satisfy low <= high [Hz]')
    selected = (frequency >= low) & (frequency <= high)
    return math.fsum(density[selected]) * float(spacing[0])


def band_rms(frequency_hz, psd, band_hz=None):
    """RMS in a band, sqrt of :func:`band_power` [unit]."""
    return math.sqrt(band_power(frequency_hz, psd, band_hz))


class WelchEstimator:
    """
    Welch PSD over the last ``window_s`` seconds of a contiguous stream.

    Feed samples with :meth:`update`; call :meth:`reset` when the stream has a gap or changes
    rate (see :class:`vt_dynamics.analysis.running.StampedStream`), since Welch assumes
    uniform contiguous samples. :meth:`estimate` returns None until a whole window of
    contiguous samples has arrived since the last reset.

    Parameters
    ----------
    sample_rate_hz : float
        Sample rate [Hz], > 0.
    window_s : float
        Length of signal analysed [s]; rounded to whole samples, >= one segment.
    segment_s : float
        Welch segment length [s]; sets the bin spacing 1 / segment_s [Hz], >= 2 samples.

    """

    def __init__(self, sample_rate_hz, window_s, segment_s):
        self._configure(sample_rate_hz, window_s, segment_s)

    def _configure(self, sample_rate_hz, window_s, segment_s):
        rate = require_positive('sample_rate_hz', sample_rate_hz, 'Hz')
        window = require_positive('window_s', window_s, 's')
        segment = require_positive('segment_s', segment_s, 's')
        segment_samples = int(round(segment * rate))
        window_samples = int(round(window * rate))
        if segment_samples < 2:
            raise ValueError(
                f'segment_s = {segment_s!r} s is under 2 samples at {rate!r} Hz')
        if window_samples < segment_samples:
            raise ValueError(
                f'window_s = {window_s!r} s must be at least segment_s = {segment_s!r} s')
        self._rate = rate
        self._window_s = window
        self._segment_s = segment
        self._segment_samples = segment_samples
        self._buffer = np.zeros(window_samples)
        self._write = 0
        self._count = 0

    @property
    def sample_rate_hz(self):
        """Sample rate [Hz]."""
        return self._rate

    @property
    def window_samples(self):
        """Return the number of samples analysed per estimate."""
        return self._buffer.size

    @property
    def segment_samples(self):
        """Return the number of samples per Welch segment."""
        return self._segment_samples

    @property
    def contiguous_samples(self):
        """Contiguous samples received since the last reset (capped at the window)."""
        return min(self._count, self._buffer.size)

    @property
    def ready(self):
        """Whether a whole window of contiguous samples is available."""
        return self._count >= self._buffer.size

    def reset(self, sample_rate_hz=None):
        """Discard the buffered samples; optionally switch to a new sample rate [Hz]."""
        if sample_rate_hz is not None:
            self._configure(sample_rate_hz, self._window_s, self._segment_s)
        self._write = 0
        self._count = 0

    def update(self, values):
        """Append contiguous samples, shape (n,), finite."""
        new = np.asarray(values, dtype=float).ravel()
        if not np.all(np.isfinite(new)):
            raise ValueError('values must be finite')
        size = self._buffer.size
        # A ring buffer: O(n) per update whatever the window, so per-sample feeding is cheap.
        if new.size >= size:
            self._buffer[:] = new[-size:]
            self._write = 0
        else:
            slots = (self._write + np.arange(new.size)) % size
            self._buffer[slots] = new
            self._write = int((self._write + new.size) % size)
        self._count += new.size

    def estimate(self):
        """
        Welch PSD of the last window, or None if fewer contiguous samples have arrived.

        Returns
        -------
        tuple of numpy.ndarray or None
            (frequency_hz, psd [unit^2/Hz]), shapes (segment_samples // 2 + 1,).

        """
        if not self.ready:
            return None
        ordered = np.concatenate((self._buffer[self._write:], self._buffer[:self._write]))
        return welch_psd(ordered, self._rate, self._segment_samples)


def pack_spectrum(frequency_hz, psd, psd_label=FORCE_PSD_ROW_LABEL):
    """
    Lay out a spectrum as a self-describing 2 x n array for ``std_msgs/Float64MultiArray``.

    Parameters
    ----------
    frequency_hz : array_like
        Bin frequencies [Hz], shape (n,), n >= 1.
    psd : array_like
        PSD, shape (n,), in the unit that ``psd_label`` names.
    psd_label : str
        Name of row 1 (default ``'psd_n2_per_hz'``), without ``|``.

    Returns
    -------
    tuple
        (layout_dims, data): layout_dims a list of (label: str, size: int, stride: int) for
        ``layout.dim[0]`` and ``layout.dim[1]``; data a list of 2 n floats, frequencies first.

    """
    frequency = np.asarray(frequency_hz, dtype=float).ravel()
    density = np.asarray(psd, dtype=float).ravel()
    if frequency.size == 0 or frequency.shape != density.shape:
        raise ValueError(
            f'frequency_hz and psd must have equal length >= 1, got {frequency.size} '
            f'and {density.size}')
    if not psd_label or '|' in psd_label:
        raise ValueError(f'psd_label = {psd_label!r} must be non-empty without "|"')
    n = int(frequency.size)
    dims = [(f'{FREQUENCY_ROW_LABEL}|{psd_label}', 2, 2 * n), (BIN_DIMENSION_LABEL, n, n)]
    data = frequency.tolist() + density.tolist()
    return dims, data


def unpack_spectrum(layout_dims, data, data_offset=0):
    """
    Rebuild (frequency_hz, psd) from :func:`pack_spectrum` output or a received message.

    Parameters
    ----------
    layout_dims : sequence
        Two dimensions, each a (label, size, stride) tuple or an object with ``label``,
        ``size`` and ``stride`` attributes (``std_msgs/MultiArrayDimension``).
    data : sequence of float
        The array data.
    data_offset : int
        ``layout.data_offset``.

    Returns
    -------
    tuple
        (frequency_hz, psd, psd_label): two arrays of shape (n,) and the PSD row label.

    Raises
    ------
    ValueError
        If the layout is not the one :func:`pack_spectrum` writes.

    """
    dims = []
    for dim in layout_dims:
        if hasattr(dim, 'label'):
            dims.append((dim.label, int(dim.size), int(dim.stride)))
        else:
            label, size, stride = dim
            dims.append((label, int(size), int(stride)))
    if len(dims) != 2:
        raise ValueError(f'layout_dims must have 2 dimensions, got {len(dims)}')
    (row_label, rows, row_stride), (bin_label, n, bin_stride) = dims
    names = row_label.split('|')
    if rows != 2 or len(names) != 2 or names[0] != FREQUENCY_ROW_LABEL:
        raise ValueError(
            f"layout dim[0] = {dims[0]!r} is not ('{FREQUENCY_ROW_LABEL}|<psd>', 2, 2 n)")
    if bin_label != BIN_DIMENSION_LABEL or bin_stride != n or row_stride != 2 * n:
        raise ValueError(
            f"layout dim[1] = {dims[1]!r} is not ('{BIN_DIMENSION_LABEL}', n, n) "
            f'with dim[0].stride = 2 n')
    values = np.asarray(data, dtype=float)
    offset = int(data_offset)
    if offset < 0 or values.size < offset + 2 * n:
        raise ValueError(
            f'data has {values.size} values, needs data_offset + 2 n = {offset + 2 * n}')
    return values[offset:offset + n], values[offset + n:offset + 2 * n], names[1]
