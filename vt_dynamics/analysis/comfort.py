"""
Ride comfort from vertical carbody acceleration: ISO/EN frequency weighting and Sperling's Wz.

Both indices work from a PSD (the model's prediction, :mod:`vt_dynamics.model.carbody_response`)
and from a time series (a measurement or a simulation), through the same band arithmetic, so a
prediction and a run can be compared number for number. Accelerations are in m/s^2; PSDs are
one-sided densities in (m/s^2)^2/Hz whose integral over f is the variance (the convention of
:mod:`.spectra`).

Frequency weighting (ISO 2631-1:1997 Annex A, ISO 8041-1 Table 3.1): the product of a
band-limiting high pass (f1, Q1) and low pass (f2, Q2), both Butterworth, Q1 = Q2 = 1/sqrt(2),
an acceleration-velocity transition and an upward step, times a gain K::

    H_h(s) = s^2 / (s^2 + w1 s / Q1 + w1^2),      H_l(s) = w2^2 / (s^2 + w2 s / Q2 + w2^2),
    H_t(s) = (1 + s / w3) / (1 + s / (Q4 w4) + s^2 / w4^2),
    H_s(s) = (1 + s / (Q5 w5) + s^2 / w5^2) / (1 + s / (Q6 w6) + s^2 / w6^2) * (w5 / w6)^2,

with w_i = 2 pi f_i. Vertical comfort on railway vehicles uses **Wb** (ISO 2631-4:2001, taken
over by EN 12299:2009): f1 = 0.4, f2 = 100, f3 = f4 = 16 Hz, Q4 = 0.55, f5 = 2.5 Hz, Q5 = 0.9,
f6 = 4 Hz, Q6 = 0.95, K = 1.024. ISO 2631-1's vertical seated weighting **Wk** (f3 = f4 =
12.5 Hz, Q4 = 0.63, f5 = 2.37 Hz, Q5 = 0.91, f6 = 3.35 Hz, Q6 = 0.91, K = 1) and the horizontal
**Wd** (f3 = f4 = 2 Hz, Q4 = 0.63, no step) are given for comparison. Parameters as tabulated
from ISO 8041 (Table 3.1 of the Larson Davis HVM200 reference manual, "source: ISO 8041"); the
tests hold the formula to the ISO 8041-1:2017 Annex B design-goal factors per one-third-octave
band (Tables B.1 Wb, B.8 Wk).

EN 12299 mean comfort, standard method: ``N_MV = 6 sqrt(a_XP95^2 + a_YP95^2 + a_ZP95^2)``,
a_P95 the 95th percentile of the weighted RMS over consecutive 5 s windows (Wd for x and y, Wb
for z). Only the vertical term is computed here, ``N_MV,z = 6 a_ZP95^Wb``. From a PSD the
percentile is not defined; :func:`mean_comfort_vertical_from_psd` uses the overall weighted RMS
a_wz, which a stationary Gaussian run's a_ZP95 exceeds by the scatter of its 5 s RMS values.

Sperling's ride index, vertical (Sperling and Betzhold 1956, as given e.g. by Garg and
Dukkipati, Dynamics of Railway Vehicle Systems, 1984): for a harmonic of peak acceleration a
[cm/s^2] at f [Hz], ``Wz = 0.896 (a^3 F(f) / f)^(1/10)`` with ``F = 0.325 f^2`` (f < 5.9 Hz),
``400 / f^2`` (5.9-20 Hz), ``1`` (> 20 Hz); a spectrum combines as ``Wz = (sum Wz_i^10)^(1/10)``
over frequency bands, each band's harmonic carrying the band's variance (a_i = sqrt(2 var_i)).
F(f) and the constant are not checked here against Sperling's text; the tests hold them to the
independent filter form ``Wz = 4.42 (B(f) a_rms)^0.3`` of the same index (within 3 %, 1-12 Hz).
Because a_i^3 is not additive in variance, Wz depends weakly on the band width (as
band^(1/20)): prediction and measurement must use the same bands.
"""

from dataclasses import dataclass
import math

import numpy as np

from vt_dynamics.analysis.spectra import welch_psd


@dataclass(frozen=True)
class Weighting:
    """
    Parameters of an ISO 2631 / ISO 8041 frequency weighting; frequencies [Hz], inf = absent.

    ``q1``, ``q2`` are the band-limiting Q factors (1/sqrt(2), Butterworth).
    """

    f1_hz: float
    f2_hz: float
    f3_hz: float
    f4_hz: float
    q4: float
    f5_hz: float
    q5: float
    f6_hz: float
    q6: float
    gain: float
    q1: float = 1.0 / math.sqrt(2.0)
    q2: float = 1.0 / math.sqrt(2.0)


#: The weightings (ISO 8041 Table 3.1 parameters): Wb vertical railway (ISO 2631-4, EN 12299),
#: Wk vertical seated (ISO 2631-1), Wd horizontal (ISO 2631-1, EN 12299).
WEIGHTINGS = {
    'Wb': Weighting(0.4, 100.0, 16.0, 16.0, 0.55, 2.5, 0.9, 4.0, 0.95, 1.024),
    'Wk': Weighting(0.4, 100.0, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91, 1.0),
    'Wd': Weighting(0.4, 100.0, 2.0, 2.0, 0.63, math.inf, 1.0, math.inf, 1.0, 1.0),
}
#: Window of the EN 12299 weighted RMS values [s].
EN12299_WINDOW_S = 5.0
#: EN 12299 comfort scale of N_MV: upper bounds and the words, as commonly quoted from EN 12299
#: (< 1 very comfortable, 1-2 comfortable, 2-4 medium, 4-5 uncomfortable, >= 5 very
#: uncomfortable); not checked here against the standard's own text.
N_MV_SCALE = ((1.0, 'very comfortable'), (2.0, 'comfortable'), (4.0, 'medium'),
              (5.0, 'uncomfortable'), (math.inf, 'very uncomfortable'))
#: Sperling's vertical comfort scale: Wz at or above each value, and the sensation (as
#: tabulated in Urban Rail Transit 1 (2015), doi:10.1007/s40864-015-0007-8, Table 4).
SPERLING_COMFORT_SCALE = ((1.0, 'just noticeable'), (2.0, 'clearly noticeable'),
                          (2.5, 'more pronounced but not unpleasant'),
                          (3.0, 'strong, irregular, but still tolerable'),
                          (3.25, 'very irregular'), (3.5, 'extremely irregular, unpleasant'),
                          (4.0, 'extremely unpleasant; prolonged exposure harmful'))
#: Sperling's ride quality scale of a vehicle: Wz up to each value, and the grade (as commonly
#: quoted, e.g. Garg and Dukkipati 1984; not checked here against Sperling's text).
SPERLING_RIDE_QUALITY_SCALE = ((1.0, 'very good'), (2.0, 'good'), (3.0, 'satisfactory'),
                               (4.0, 'acceptable for running'),
                               (4.5, 'not acceptable for running'),
                               (5.0, 'not running-safe'), (math.inf, 'dangerous'))
#: ISO 2631-1:1997 Annex C (C.2.3), likely comfort reactions of passengers to the weighted RMS
#: acceleration [m/s^2]: (lower, upper, reaction); the ranges overlap as in the standard.
ISO2631_COMFORT_SCALE = ((0.0, 0.315, 'not uncomfortable'),
                         (0.315, 0.63, 'a little uncomfortable'),
                         (0.5, 1.0, 'fairly uncomfortable'), (0.8, 1.6, 'uncomfortable'),
                         (1.25, 2.5, 'very uncomfortable'),
                         (2.0, math.inf, 'extremely uncomfortable'))
#: Default Sperling bands [Hz]: 0.5 Hz wide from 0.5 to 30 Hz.
SPERLING_BAND_EDGES_HZ = tuple(0.5 * k for k in range(1, 61))


def _weighting(name):
    try:
        return WEIGHTINGS[name]
    except KeyError:
        raise ValueError(f'weighting {name!r} is not one of {sorted(WEIGHTINGS)}') from None


def weighting_response(frequency_hz, weighting='Wb'):
    """
    Complex frequency response H(i 2 pi f) of a weighting.

    Parameters
    ----------
    frequency_hz : array_like
        f [Hz], >= 0.
    weighting : str
        'Wb' (EN 12299 vertical), 'Wk' or 'Wd'.

    Returns
    -------
    numpy.ndarray
        complex, same shape as ``frequency_hz``; |H| is the weighting factor.

    """
    w = _weighting(weighting)
    s = 2j * math.pi * np.asarray(frequency_hz, dtype=float)
    w1, w2 = 2.0 * math.pi * w.f1_hz, 2.0 * math.pi * w.f2_hz
    response = s * s / (s * s + w1 * s / w.q1 + w1 * w1)
    response = response * w2 * w2 / (s * s + w2 * s / w.q2 + w2 * w2)
    w4 = 2.0 * math.pi * w.f4_hz
    numerator = 1.0 + s / (2.0 * math.pi * w.f3_hz)
    response = response * numerator / (1.0 + s / (w.q4 * w4) + (s / w4) ** 2)
    if math.isfinite(w.f5_hz):
        w5, w6 = 2.0 * math.pi * w.f5_hz, 2.0 * math.pi * w.f6_hz
        response = response * ((s * s + w5 * s / w.q5 + w5 * w5)
                               / (s * s + w6 * s / w.q6 + w6 * w6))
    return w.gain * response


def weighting_zpk(weighting='Wb'):
    """
    Zeros, poles [rad/s] and gain of the analogue weighting (as scipy.signal's zpk).

    Returns
    -------
    tuple
        (zeros, poles, gain).

    """
    w = _weighting(weighting)
    w1, w2, w4 = (2.0 * math.pi * f for f in (w.f1_hz, w.f2_hz, w.f4_hz))
    zeros = [0.0, 0.0]
    poles = list(np.roots([1.0, w1 / w.q1, w1 * w1]))
    poles += list(np.roots([1.0, w2 / w.q2, w2 * w2]))
    poles += list(np.roots([1.0, w4 / w.q4, w4 * w4]))
    gain = w.gain * w2 * w2 * w4 * w4
    if math.isfinite(w.f3_hz):
        w3 = 2.0 * math.pi * w.f3_hz
        zeros.append(-w3)
        gain /= w3
    if math.isfinite(w.f5_hz):
        w5, w6 = 2.0 * math.pi * w.f5_hz, 2.0 * math.pi * w.f6_hz
        zeros += list(np.roots([1.0, w5 / w.q5, w5 * w5]))
        poles += list(np.roots([1.0, w6 / w.q6, w6 * w6]))
    return np.asarray(zeros, dtype=complex), np.asarray(poles, dtype=complex), float(gain)


def weight_time_series(acceleration_mps2, sample_rate_hz, weighting='Wb'):
    """
    Filter a signal with the weighting in time (bilinear transform, second-order sections).

    The bilinear map shifts the response by less than 0.5 % in frequency below
    ``sample_rate_hz / 25`` (40 Hz at 1 kHz); sample well above the band of interest.

    Parameters
    ----------
    acceleration_mps2 : array_like
        Uniformly sampled signal, shape (n,) or (n, k) (columns filtered separately).
    sample_rate_hz : float
        Sample rate [Hz].
    weighting : str
        'Wb', 'Wk' or 'Wd'.

    Returns
    -------
    numpy.ndarray
        The weighted signal, same shape.

    """
    from scipy.signal import bilinear_zpk, sosfilt, zpk2sos  # deferred: slow import
    zeros, poles, gain = weighting_zpk(weighting)
    sos = zpk2sos(*bilinear_zpk(zeros, poles, gain, float(sample_rate_hz)))
    return sosfilt(sos, np.asarray(acceleration_mps2, dtype=float), axis=0)


def _check_spectrum(frequency_hz, psd):
    frequency = np.asarray(frequency_hz, dtype=float).ravel()
    density = np.asarray(psd, dtype=float)
    if density.shape[0] != frequency.size or frequency.size < 2:
        raise ValueError(f'psd rows ({density.shape}) must match frequency_hz '
                         f'({frequency.size} >= 2 values)')
    if np.any(np.diff(frequency) <= 0.0) or frequency[0] < 0.0:
        raise ValueError('frequency_hz must be >= 0 and strictly increasing [Hz]')
    return frequency, density


def _trapezoid(values, frequency):
    steps = np.diff(frequency)
    shape = (-1,) + (1,) * (values.ndim - 1)
    return np.sum(0.5 * (values[1:] + values[:-1]) * steps.reshape(shape), axis=0)


def weighted_rms_from_psd(frequency_hz, psd, weighting='Wb'):
    """
    Frequency-weighted RMS ``a_w = sqrt(integral |W(f)|^2 P(f) df)`` (trapezoidal rule).

    Parameters
    ----------
    frequency_hz : array_like
        f [Hz], shape (n,), increasing.
    psd : array_like
        One-sided PSD [(m/s^2)^2/Hz], shape (n,) or (n, k).
    weighting : str
        'Wb' (the EN 12299 vertical a_wz), 'Wk' or 'Wd'.

    Returns
    -------
    float or numpy.ndarray
        a_w [m/s^2], shape () or (k,).

    """
    frequency, density = _check_spectrum(frequency_hz, psd)
    gain = np.abs(weighting_response(frequency, weighting)) ** 2
    shape = (-1,) + (1,) * (density.ndim - 1)
    return np.sqrt(_trapezoid(density * gain.reshape(shape), frequency))


def weighted_rms_from_time_series(acceleration_mps2, sample_rate_hz, weighting='Wb',
                                  settle_s=0.0):
    """
    Weighted RMS of a signal filtered in time, dropping the first ``settle_s`` [s].

    Returns
    -------
    float or numpy.ndarray
        a_w [m/s^2], per column.

    """
    weighted = weight_time_series(acceleration_mps2, sample_rate_hz, weighting)
    start = int(round(settle_s * sample_rate_hz))
    return np.sqrt(np.mean(weighted[start:] ** 2, axis=0))


def mean_comfort_vertical(acceleration_mps2, sample_rate_hz, settle_s=0.0):
    """
    EN 12299 mean comfort, vertical term: ``N_MV,z = 6 a_ZP95`` (Wb, 5 s windows).

    Parameters
    ----------
    acceleration_mps2 : array_like
        Vertical floor acceleration [m/s^2], shape (n,), at least one 5 s window after the
        settling time (EN 12299 evaluates 5 min: 60 windows).
    sample_rate_hz : float
        Sample rate [Hz].
    settle_s : float
        Initial stretch discarded after filtering [s].

    Returns
    -------
    float
        N_MV,z [-].

    """
    weighted = weight_time_series(np.ravel(acceleration_mps2), sample_rate_hz, 'Wb')
    weighted = weighted[int(round(settle_s * sample_rate_hz)):]
    window = int(round(EN12299_WINDOW_S * sample_rate_hz))
    n_windows = weighted.size // window
    if n_windows < 1:
        raise ValueError(f'need at least {EN12299_WINDOW_S} s of signal after settling')
    rms = np.sqrt(np.mean(weighted[:n_windows * window].reshape(n_windows, window) ** 2,
                          axis=1))
    return 6.0 * float(np.percentile(rms, 95.0))


def mean_comfort_vertical_from_psd(frequency_hz, psd):
    """Estimate N_MV,z as ``6 a_wz`` from a PSD (a_wz standing in for a_ZP95, see the module)."""
    return 6.0 * weighted_rms_from_psd(frequency_hz, psd, 'Wb')


def comfort_class(n_mv):
    """Return the EN 12299 comfort class of a mean comfort index N_MV ('very comfortable' ...)."""
    for bound, words in N_MV_SCALE:
        if n_mv < bound:
            return words
    return N_MV_SCALE[-1][1]


def sperling_correction_vertical(frequency_hz):
    """
    Sperling's vertical frequency correction F(f) [-].

    ``0.325 f^2`` below 5.9 Hz, ``400 / f^2`` from 5.9 to 20 Hz, ``1`` above (the low branch is
    also used below 0.5 Hz, where the published table starts).
    """
    f = np.asarray(frequency_hz, dtype=float)
    high = 400.0 / np.maximum(f, 1e-300) ** 2
    return np.where(f < 5.9, 0.325 * f * f, np.where(f < 20.0, high, 1.0))


def sperling_index_harmonic(peak_mps2, frequency_hz):
    """
    Wz of one harmonic, ``0.896 (a^3 F(f) / f)^(1/10)`` with a the peak [cm/s^2].

    Parameters
    ----------
    peak_mps2 : array_like
        Peak acceleration [m/s^2] (converted to cm/s^2 inside).
    frequency_hz : array_like
        f [Hz], > 0.

    Returns
    -------
    numpy.ndarray
        Wz [-].

    """
    a_cm = 100.0 * np.asarray(peak_mps2, dtype=float)
    f = np.asarray(frequency_hz, dtype=float)
    return 0.896 * (a_cm ** 3 * sperling_correction_vertical(f) / f) ** 0.1


def sperling_index_from_psd(frequency_hz, psd, band_edges_hz=SPERLING_BAND_EDGES_HZ):
    """
    Sperling's Wz of a spectrum: ``(sum_i Wz_i^10)^(1/10)`` over bands.

    Band i's variance (the PSD integrated over the band by the trapezoidal rule on the
    cumulative integral) is one harmonic of peak ``sqrt(2 var_i)`` at the band centre.

    Parameters
    ----------
    frequency_hz, psd
        As for :func:`weighted_rms_from_psd`.
    band_edges_hz : sequence of float
        Increasing band edges [Hz], > 0 (default 0.5 Hz bands from 0.5 to 30 Hz).

    Returns
    -------
    float or numpy.ndarray
        Wz [-], shape () or (k,).

    """
    frequency, density = _check_spectrum(frequency_hz, psd)
    edges = np.asarray(band_edges_hz, dtype=float)
    if edges.size < 2 or np.any(np.diff(edges) <= 0.0) or edges[0] <= 0.0:
        raise ValueError('band_edges_hz must be > 0 and strictly increasing, >= 2 edges [Hz]')
    flat = density.reshape(frequency.size, -1)
    steps = np.diff(frequency)[:, None]
    cumulative = np.vstack([np.zeros((1, flat.shape[1])),
                            np.cumsum(0.5 * (flat[1:] + flat[:-1]) * steps, axis=0)])
    at_edges = np.column_stack([np.interp(edges, frequency, cumulative[:, k])
                                for k in range(flat.shape[1])])
    variance = np.maximum(np.diff(at_edges, axis=0), 0.0)
    centres = 0.5 * (edges[1:] + edges[:-1])
    per_band = sperling_index_harmonic(np.sqrt(2.0 * variance), centres[:, None])
    result = np.sum(per_band ** 10, axis=0) ** 0.1
    return result.reshape(density.shape[1:]) if density.ndim > 1 else float(result[0])


def sperling_index_from_time_series(acceleration_mps2, sample_rate_hz, segment_s=10.0,
                                    band_edges_hz=SPERLING_BAND_EDGES_HZ, settle_s=0.0):
    """
    Sperling's Wz of a signal: its Welch PSD (:func:`.spectra.welch_psd`), then the bands.

    ``segment_s`` sets the Welch resolution (1 / segment_s Hz), which must be finer than the
    bands.

    Returns
    -------
    float
        Wz [-].

    """
    signal = np.ravel(acceleration_mps2)[int(round(settle_s * sample_rate_hz)):]
    frequency, psd = welch_psd(signal, sample_rate_hz, int(round(segment_s * sample_rate_hz)))
    return sperling_index_from_psd(frequency, psd, band_edges_hz)


def sperling_comfort(wz):
    """Return the sensation of Sperling's vertical comfort scale for a Wz value."""
    words = 'below perception'
    for bound, sensation in SPERLING_COMFORT_SCALE:
        if wz >= bound:
            words = sensation
    return words


def sperling_ride_quality(wz):
    """Return the grade of Sperling's ride quality scale for a Wz value ('very good' ...)."""
    for bound, grade in SPERLING_RIDE_QUALITY_SCALE:
        if wz <= bound:
            return grade
    return SPERLING_RIDE_QUALITY_SCALE[-1][1]


def iso2631_comfort(a_w_mps2):
    """
    Return the ISO 2631-1 Annex C comfort reaction(s) to a weighted RMS [m/s^2].

    Where the standard's ranges overlap both reactions are named ('a little uncomfortable to
    fairly uncomfortable' at 0.55 m/s^2).
    """
    if not a_w_mps2 >= 0.0:
        return 'unknown'
    reactions = [words for lower, upper, words in ISO2631_COMFORT_SCALE
                 if lower <= a_w_mps2 < upper]
    return ' to '.join(reactions)
