"""
The force monitor's prediction: sigma_Q, the force PSD and the best damping, off the caller.

The frequency-domain integrals take from tens of milliseconds to seconds, so they run on one
worker thread; the caller (a ROS timer) asks again every period and reads what is ready.
sigma_Q is recomputed when the speed moves by more than ``SIGMA_SPEED_TOLERANCE``; so is the
predicted force PSD on the frequency grid the caller sets (the monitor's Welch bins,
:meth:`PredictionCache.set_frequency_grid`), in its own job right after sigma_Q's; the best
damping is cached per speed band. A change of the model (:meth:`PredictionCache.reset`) drops
what was cached and ignores the jobs still running for the old model.
"""

from concurrent.futures import ThreadPoolExecutor
import math
import threading

import numpy as np

from vt_dynamics.model.frequency import best_primary_damping, force_psd, sigma_q

#: The field the primary damping ratio sets (the only one the best damping does not depend on).
PRIMARY_DAMPING_FIELD = 'primary_damping_bogie_ns_per_m'
#: Relative speed change that triggers a new sigma_Q prediction [-].
SIGMA_SPEED_TOLERANCE = 1e-3
#: The axle whose sigma_Q the best damping minimises: the rear axle, the most loaded (paper).
ADVISED_AXLE = 4


class PredictionCache:
    """
    sigma_Q1..4 and the force PSD at the current speed, and zeta_b minimising sigma_Q4 per band.

    Parameters
    ----------
    params : VehicleTrackParameters
        The model predicted for.
    speed_band_mps : float
        Width of the speed bands that cache the best damping [m/s].

    """

    def __init__(self, params, speed_band_mps):
        if not (math.isfinite(speed_band_mps) and speed_band_mps > 0.0):
            raise ValueError(f'speed_band_mps = {speed_band_mps!r} must be a positive finite '
                             'speed [m/s]')
        self.speed_band_mps = float(speed_band_mps)
        # Written by the worker's done-callbacks, read by the caller's timers.
        self._lock = threading.Lock()
        self._params = params
        self._generation = 0
        self._sigma_n = None
        self._sigma_speed_mps = math.nan
        self._sigma_pending = False
        self._best_by_band = {}
        self._best_pending = set()
        # The PSD's grid, and a counter of grid changes that voids jobs for an older grid.
        self._grid_hz = None
        self._grid_version = 0
        self._psd = None
        self._psd_speed_mps = math.nan
        self._psd_pending = False
        #: The latest failure of a prediction job, in words ('' if none).
        self.error = ''
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix='prediction')

    @property
    def params(self):
        """Return the model predicted for."""
        return self._params

    def reset(self, params):
        """
        Predict for ``params`` from now on; forget what was computed for the old model.

        The best damping is kept when only the primary damping ratio changed: it is the
        minimum of sigma_Q4 over that ratio, so the current value does not enter it (applying
        the advice does not move the advice).
        """
        with self._lock:
            old, new = self._params.to_dict(), params.to_dict()
            old.pop(PRIMARY_DAMPING_FIELD)
            new.pop(PRIMARY_DAMPING_FIELD)
            keep_best = old == new
            self._params = params
            self._generation += 1
            self._sigma_n = None
            self._sigma_speed_mps = math.nan
            if not keep_best:
                self._best_by_band = {}
            self._psd = None
            self._psd_speed_mps = math.nan

    def set_frequency_grid(self, frequency_hz):
        """
        Predict the force PSD on these frequencies from the next :meth:`update` on.

        Parameters
        ----------
        frequency_hz : array_like or None
            Frequencies [Hz], shape (n,), finite and >= 0 (the monitor's Welch bins,
            ``k * df``); None stops predicting the PSD. Setting the grid already in use
            changes nothing; another grid drops the PSD computed on the old one.

        """
        if frequency_hz is None:
            grid = None
        else:
            grid = np.array(frequency_hz, dtype=float).ravel()
            if not np.all(np.isfinite(grid)) or np.any(grid < 0.0):
                raise ValueError('frequency_hz must be finite and >= 0 [Hz]')
            grid.flags.writeable = False
        with self._lock:
            same = (grid is None and self._grid_hz is None) or (
                grid is not None and self._grid_hz is not None
                and np.array_equal(grid, self._grid_hz))
            if same:
                return
            self._grid_hz = grid
            self._grid_version += 1
            self._psd = None
            self._psd_speed_mps = math.nan
            self._psd_pending = False

    def _band_key(self, speed_mps):
        return int(round(speed_mps / self.speed_band_mps))

    def update(self, speed_mps, track, wavelength_band_m):
        """
        Start the jobs that ``speed_mps`` needs and that are neither cached nor running.

        sigma_Q and (with a grid set) the force PSD are recomputed when the speed has moved by
        more than ``SIGMA_SPEED_TOLERANCE`` since they were computed; a change of ``track`` or
        ``wavelength_band_m`` alone does not recompute them (call :meth:`reset` for that).

        Parameters
        ----------
        speed_mps : float
            Vehicle speed [m/s]; not positive or NaN: nothing to do.
        track : str
            ORE track level ('low' or 'high').
        wavelength_band_m : tuple of float
            (shortest, longest) irregularity wavelength [m].

        """
        if not (math.isfinite(speed_mps) and speed_mps > 0.0):
            return
        with self._lock:
            params, generation = self._params, self._generation
            stale = (self._sigma_n is None or abs(speed_mps - self._sigma_speed_mps)
                     > SIGMA_SPEED_TOLERANCE * speed_mps)
            submit_sigma = stale and not self._sigma_pending
            if submit_sigma:
                self._sigma_pending = True
            key = self._band_key(speed_mps)
            submit_best = key not in self._best_by_band and key not in self._best_pending
            if submit_best:
                self._best_pending.add(key)
            grid, grid_version = self._grid_hz, self._grid_version
            submit_psd = grid is not None and not self._psd_pending and (
                self._psd is None or abs(speed_mps - self._psd_speed_mps)
                > SIGMA_SPEED_TOLERANCE * speed_mps)
            if submit_psd:
                self._psd_pending = True
        if submit_sigma:
            self._submit(generation, self._store_sigma(speed_mps), sigma_q, params, speed_mps,
                         track, wavelength_band_m)
        if submit_psd:
            self._submit(generation, self._store_psd(speed_mps, grid, grid_version), force_psd,
                         params, speed_mps, grid, track, wavelength_band_m)
        if submit_best:
            band_speed = max(key, 1) * self.speed_band_mps
            self._submit(generation, self._store_best(key), best_primary_damping, params,
                         band_speed, ADVISED_AXLE, track, wavelength_band_m)

    def _submit(self, generation, store, function, *args):
        """
        Run ``function(*args)`` on the worker; then ``store(result)`` under the lock.

        ``result`` is None when the job failed (``error`` says why) or was for an older model.
        """
        def done(future):
            with self._lock:
                current = generation == self._generation and not future.cancelled()
                error = future.exception() if current else None
                if error is not None:
                    self.error = f'{function.__name__} failed: {error}'
                store(future.result() if current and error is None else None)
        self._worker.submit(function, *args).add_done_callback(done)

    def _store_sigma(self, speed_mps):
        def store(result):
            self._sigma_pending = False
            if result is not None:
                self._sigma_n = np.asarray(result, dtype=float)
                self._sigma_speed_mps = speed_mps
        return store

    def _store_psd(self, speed_mps, grid, grid_version):
        def store(result):
            if grid_version != self._grid_version:
                return
            self._psd_pending = False
            if result is not None:
                result = np.asarray(result, dtype=float)
                result.flags.writeable = False
                self._psd = (grid, result, speed_mps)
                self._psd_speed_mps = speed_mps
        return store

    def _store_best(self, key):
        def store(result):
            self._best_pending.discard(key)
            if result is not None:
                self._best_by_band[key] = result
        return store

    def predicted_sigma_n(self):
        """sigma_Q1..4 [N], shape (4,), at the latest predicted speed; NaNs until known."""
        sigma = self._sigma_n
        return np.full(4, math.nan) if sigma is None else sigma

    def predicted_psd(self):
        """
        Return the predicted force PSD at the latest predicted speed, or None until ready.

        Returns
        -------
        tuple of numpy.ndarray or None
            (frequency_hz, psd): the grid of :meth:`set_frequency_grid` [Hz], shape (n,), and
            the one-sided PSD of Delta Q1..4 [N^2/Hz], shape (n, 4) (zero outside the
            wavelength band), both read-only; None before the first PSD job for the current
            model and grid is done (or if it failed: see ``error``).

        """
        psd = self._psd
        return None if psd is None else psd[:2]

    def predicted_psd_speed_mps(self):
        """Return the speed [m/s] the predicted PSD is for, NaN when there is none."""
        psd = self._psd
        return math.nan if psd is None else psd[2]

    def best_primary_damping_ratio(self, speed_mps):
        """Return the cached zeta_b minimising sigma_Q4 in the speed band, NaN if not ready."""
        if not math.isfinite(speed_mps):
            return math.nan
        best = self._best_by_band.get(self._band_key(speed_mps))
        return math.nan if best is None else best.primary_damping_ratio

    def wait_idle(self, timeout_s=None):
        """Block until the jobs submitted so far are done (for tests and tools)."""
        self._worker.submit(lambda: None).result(timeout=timeout_s)

    def close(self):
        """Stop the worker without waiting for a running job."""
        self._worker.shutdown(wait=False, cancel_futures=True)
