"""
Ride comfort of a live stream of carbody accelerations, and the model's prediction of it.

The force monitor keeps the latest ``window_s`` of the vertical accelerations of each carbody
point (:class:`ComfortWindow`) and evaluates, per point:

- a_wz: the Wb-weighted RMS (EN 12299 / ISO 2631-4 vertical weighting), and
- Sperling's Wz,

from the window's Welch PSD (Hann, 50 % overlap) through the frequency forms of
:mod:`vt_dynamics.analysis.comfort`: ``a_wz = sqrt(integral |W_b(f)|^2 P(f) df)`` and
Sperling's bands. The Welch form is chosen over a causal IIR filter because the prediction
(:func:`predicted_comfort`: the model's acceleration PSD at the current speed,
:mod:`vt_dynamics.model.carbody_response`) goes through the very same two functions, so live
and predicted values differ only by the signal; a restart (gap, reset) needs no filter to
settle. The weighting integral covers the Welch bins
up to Nyquist; Wb falls off above 100 Hz, and the accelerations carry little there.
"""

from dataclasses import dataclass
import math

import numpy as np

from vt_dynamics.analysis.comfort import sperling_index_from_psd, weighted_rms_from_psd
from vt_dynamics.analysis.spectra import welch_psd
from vt_dynamics.contract import NANOSECONDS_PER_SECOND
from vt_dynamics.model.carbody_response import predicted_acceleration_spectrum
from vt_dynamics.model.ore import DEFAULT_WAVELENGTH_BAND_M

#: Relative deviation of a step from the window's sample period that restarts the window.
PERIOD_TOLERANCE = 0.01


@dataclass(frozen=True)
class ComfortValues:
    """
    Ride comfort per carbody point.

    Attributes
    ----------
    a_wz_mps2 : numpy.ndarray
        Wb-weighted RMS [m/s^2], shape (n_points,).
    wz : numpy.ndarray
        Sperling's Wz [-], shape (n_points,).
    duration_s : float
        Signal length evaluated [s] (NaN for a prediction).

    """

    a_wz_mps2: np.ndarray
    wz: np.ndarray
    duration_s: float = math.nan


def comfort_from_psd(frequency_hz, psd, duration_s=math.nan):
    """Return the :class:`ComfortValues` of one-sided PSDs [(m/s^2)^2/Hz], shape (n, k)."""
    return ComfortValues(np.atleast_1d(weighted_rms_from_psd(frequency_hz, psd, 'Wb')),
                         np.atleast_1d(sperling_index_from_psd(frequency_hz, psd)),
                         float(duration_s))


def predicted_comfort(params, speed_mps, track='low', wavelength_band_m=DEFAULT_WAVELENGTH_BAND_M):
    """
    Predict a_wz and Wz at the carbody points from the model's acceleration PSD.

    Parameters
    ----------
    params : VehicleTrackParameters
        The vehicle-track parameters.
    speed_mps : float
        Speed [m/s], > 0.
    track : str or float
        ORE level preset ('low', 'high') or A [m rad].
    wavelength_band_m : (float, float)
        Irregularity wavelengths included [m].

    Returns
    -------
    ComfortValues

    """
    frequency, psd = predicted_acceleration_spectrum(params, speed_mps, track,
                                                     tuple(wavelength_band_m))
    return comfort_from_psd(frequency, psd)


class ComfortWindow:
    """
    The latest ``window_s`` of accelerations at a uniform step; a_wz and Wz on demand.

    A stamp step other than the window's period (a gap, a re-synchronisation, a lost
    message, stamps going back) restarts the window: Welch needs one uniform grid.

    Parameters
    ----------
    window_s : float
        Signal length evaluated [s] (values only once the window is full).
    segment_s : float
        Welch segment [s]; the bin spacing 1 / segment_s [Hz] must be finer than Sperling's
        0.5 Hz bands.
    n_points : int
        Columns (carbody points).

    """

    def __init__(self, window_s, segment_s, n_points=3):
        for name, value in (('window_s', window_s), ('segment_s', segment_s)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} = {value!r} must be a positive finite time [s]')
        if segment_s > window_s:
            raise ValueError(f'segment_s = {segment_s!r} must not exceed window_s = '
                             f'{window_s!r} [s]')
        self.window_s = float(window_s)
        self.segment_s = float(segment_s)
        self.n_points = int(n_points)
        #: Restarts of the window (a step off the grid), counted.
        self.restarts = 0
        self._reset()

    def _reset(self):
        self._chunks = []
        self._count = 0
        self._period_ns = None
        self._last_ns = None

    @property
    def samples(self):
        """Return the samples held."""
        return self._count

    @property
    def period_s(self):
        """Return the step of the samples [s], None before two samples."""
        return None if self._period_ns is None else self._period_ns / NANOSECONDS_PER_SECOND

    def update(self, stamps_ns, accelerations_mps2):
        """Append samples (stamps [ns] shape (n,), accelerations [m/s^2] shape (n, n_points))."""
        stamps = np.asarray(stamps_ns, dtype=np.int64).ravel()
        values = np.asarray(accelerations_mps2, dtype=float).reshape(stamps.size, self.n_points)
        if stamps.size == 0:
            return
        previous = np.concatenate([[self._last_ns if self._last_ns is not None
                                    else stamps[0]], stamps[:-1]])
        steps = stamps - previous
        if self._last_ns is None:
            steps = steps[1:]
            offset = 1
        else:
            offset = 0
        if self._period_ns is None and steps.size:
            self._period_ns = int(steps[0])
        if self._period_ns is not None:
            off_grid = np.flatnonzero((steps <= 0) | (np.abs(steps - self._period_ns)
                                                      > PERIOD_TOLERANCE * self._period_ns))
            if off_grid.size:
                start = int(off_grid[-1]) + offset
                self.restarts += 1
                self._reset()
                self.update(stamps[start:], values[start:])
                return
        self._chunks.append(values)
        self._count += stamps.size
        self._last_ns = int(stamps[-1])
        self._trim()

    def _trim(self):
        if self._period_ns is None:
            return
        keep = int(round(self.window_s * NANOSECONDS_PER_SECOND / self._period_ns))
        excess = self._count - keep
        while excess > 0 and self._chunks:
            first = self._chunks[0]
            if first.shape[0] <= excess:
                self._chunks.pop(0)
                excess -= first.shape[0]
                self._count -= first.shape[0]
            else:
                self._chunks[0] = first[excess:]
                self._count -= excess
                excess = 0

    def signal(self):
        """Return the samples held [m/s^2], shape (n, n_points)."""
        if not self._chunks:
            return np.empty((0, self.n_points))
        return np.concatenate(self._chunks)

    def evaluate(self):
        """Return the :class:`ComfortValues` of the full window, or None while it fills."""
        if self._period_ns is None:
            return None
        rate_hz = NANOSECONDS_PER_SECOND / self._period_ns
        needed = int(round(self.window_s * rate_hz))
        if self._count < needed:
            return None
        signal = self.signal()
        segment = int(round(self.segment_s * rate_hz))
        spectra = [welch_psd(signal[:, k], rate_hz, segment) for k in range(self.n_points)]
        frequency = spectra[0][0]
        psd = np.column_stack([density for _, density in spectra])
        return comfort_from_psd(frequency, psd, self._count / rate_hz)
