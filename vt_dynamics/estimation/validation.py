"""
Validation of the estimator on data whose truth is known.

The forward engine runs over a profile (:mod:`.truth`), the sensors' accelerations get white
noise and a bias, the estimator runs on them, and its outputs are compared with the truth:

- D1 (3-25 m) standard deviation per 200 m window of the smoothed profile against the truth's
  (the largest relative deviation over the windows), and the correlation of the D1-filtered
  profiles;
- the RMS of the estimated wheel forces against the engine's (the largest relative deviation
  over the axles);
- consistency: the normalised error squared e^2 / sigma^2 of the smoothed profile nodes, of
  the filtered irregularity under the axles and of the forces, averaged over the run. Errors
  are correlated from sample to sample, so the average is taken over samples decimated to
  the error's correlation length (the first lag where its autocorrelation falls below
  :data:`DECORRELATION_LEVEL`) and compared with the two-sided 95 % band of chi^2(N)/N for
  that N. A mean below the band means the stated sigma is too large (conservative), above it
  too small.

Two kinds of truth: ``'ore'``, the project's ORE profiles (3-100 m, the band the paper and
the irregularity source use), and ``'prior'``, a profile drawn from the estimator's own
declared prior (:mod:`.prior`) over 1-1000 m, on which a correct filter must be consistent:
it separates the filter's own consistency from the prior's mismatch with the ORE profiles;
and ``'prior_ore_band'``, the prior's PSD over the ORE profiles' band only (3-100 m): the same
truth with the long and short wavelengths the ORE profiles lack removed, which shows how much
of the ORE rows' low NEES that lack explains.
"""

from dataclasses import dataclass
import math

import numpy as np
from scipy import signal, stats

from vt_dynamics.analysis.track_quality import d1_filter_taps, d1_window_std
from vt_dynamics.model.irregularity import OreProfile
from vt_dynamics.model.ore import DEFAULT_WAVELENGTH_BAND_M

from .kalman import EstimatorConfig, TrackEstimator
from .prior import ore_prior
from .sensors import sensor_subset
from .truth import measured, simulate_truth

#: Estimates closer than this to the start are left out (the filter's start transient) [m].
BURN_IN_M = 150.0
#: The error's autocorrelation below this level counts as decorrelated [-].
DECORRELATION_LEVEL = 0.05
#: Band of the prior-drawn truth profile [m].
PRIOR_TRUTH_BAND_M = (1.0, 1000.0)


@dataclass(frozen=True)
class Case:
    """One validation case: speed, sensor noise and bias, sensors, length, seed, truth."""

    speed_kmh: float
    noise_mps2: float
    sensors: str = 'all'
    bias_mps2: float = 0.05
    length_m: float = 1500.0
    seed: int = 1
    truth: str = 'ore'


def prior_profile(length_m, prior, seed=0, band_m=PRIOR_TRUTH_BAND_M):
    """Return a random-phase profile with the prior's PSD (amplitudes sqrt(2 S dOmega / pi))."""
    step = 2.0 * math.pi / float(length_m)
    k = np.arange(max(1, math.ceil(2 * math.pi / band_m[1] / step)),
                  math.floor(2 * math.pi / band_m[0] / step) + 1)
    wavenumbers = k * step
    amplitudes = np.sqrt(2.0 * prior.psd(wavenumbers) * step / math.pi)
    phases = np.random.default_rng(seed).uniform(0.0, 2.0 * math.pi, k.size)
    return OreProfile(float(length_m), k, wavenumbers, amplitudes, phases)


def run_estimator(params, config, stamps_ns, accelerations, speed_mps, start_m):
    """
    Run the estimator over samples; returns the outputs stacked.

    Returns
    -------
    dict
        ``front_m`` (n,), ``z``/``z_std`` (n, 4), ``force``/``force_std`` (n, 4), ``profile``
        (k, 3) rows (chainage, z, std).

    """
    estimator = TrackEstimator(params, config, start_m)
    n = len(stamps_ns)
    out = {name: np.empty((n, 4)) for name in ('z', 'z_std', 'force', 'force_std')}
    out['front_m'] = np.empty(n)
    profile = []
    for k in range(n):
        step = estimator.step(stamps_ns[k], accelerations[k], speed_mps)
        out['front_m'][k] = step.front_chainage_m
        out['z'][k], out['z_std'][k] = step.irregularity_up_m, step.irregularity_std_m
        out['force'][k], out['force_std'][k] = step.forces_n, step.forces_std_n
        profile.append(step.profile)
    out['profile'] = np.vstack(profile)
    return out


def _decorrelation_lag(e):
    """First lag [samples] where the autocorrelation of ``e`` falls below the level."""
    centred = e - e.mean()
    spectrum = np.fft.rfft(centred, 2 * e.size)
    acf = np.fft.irfft(np.abs(spectrum) ** 2)[:e.size]
    below = np.flatnonzero(acf < DECORRELATION_LEVEL * acf[0])
    return int(below[0]) if below.size else e.size


def nees(errors, std):
    """
    Mean normalised error squared over decorrelated samples, with its 95 % chi-square band.

    ``errors`` and ``std`` are (n,) or (n, c): each column is decimated at its own lag and
    the picked samples are pooled.

    Returns
    -------
    tuple
        (mean, low, high, n_independent).

    """
    e = np.asarray(errors, dtype=float).reshape(len(errors), -1)
    s = np.asarray(std, dtype=float).reshape(e.shape)
    picked = np.concatenate([
        (e[:, c] / s[:, c])[::max(1, _decorrelation_lag(e[:, c]))] for c in range(e.shape[1])])
    n = picked.size
    low, high = stats.chi2.ppf([0.025, 0.975], n) / n
    return float(np.mean(picked ** 2)), float(low), float(high), int(n)


def _d1_metrics(profile_rows, truth_profile, start_m):
    keep = profile_rows[:, 0] >= start_m
    chainage, estimate, std = profile_rows[keep].T
    true = truth_profile.evaluate(chainage)
    est_windows = d1_window_std(chainage, estimate)
    true_windows = d1_window_std(chainage, true)
    ratios = np.array([e.std_m / t.std_m for e, t in zip(est_windows, true_windows)])
    taps = d1_filter_taps(float(np.median(np.diff(chainage))))
    filtered_est = signal.oaconvolve(estimate, taps, mode='valid')
    filtered_true = signal.oaconvolve(true, taps, mode='valid')
    return {
        'd1_windows': int(ratios.size),
        'd1_std_true_mm': float(np.mean([t.std_m for t in true_windows]) * 1e3),
        'd1_std_error_pct': float(np.max(np.abs(ratios - 1.0)) * 100.0),
        'd1_correlation': float(np.corrcoef(filtered_est, filtered_true)[0, 1]),
        'profile_error_mm': float(np.std(estimate - true) * 1e3),
        'profile_nees': nees(estimate - true, std),
    }


def validate(params, case, config=None):
    """
    Run one case end to end; returns its figures (see the module docstring).

    ``config`` overrides the estimator's configuration; by default the estimator is told
    the case's sensors and noise level (bias and prior: its own defaults).
    """
    speed = case.speed_kmh / 3.6
    sensors = sensor_subset(case.sensors)
    if config is None:
        config = EstimatorConfig(sensors=sensors, noise_mps2=case.noise_mps2)
    profile = None
    bands = {'prior': PRIOR_TRUTH_BAND_M, 'prior_ore_band': DEFAULT_WAVELENGTH_BAND_M}
    if case.truth in bands:
        profile = prior_profile(case.length_m, ore_prior(config.track,
                                                         config.longest_wavelength_m),
                                case.seed, bands[case.truth])
    elif case.truth != 'ore':
        raise ValueError(f"truth = {case.truth!r} must be 'ore', 'prior' or 'prior_ore_band'")
    truth = simulate_truth(params, speed, case.length_m, case.seed, profile=profile)
    readings = measured(truth, sensors, case.noise_mps2, case.bias_mps2, case.seed)
    start = float(truth.front_chainage_m[0])
    out = run_estimator(params, config, truth.stamps_ns, readings, speed, start)
    keep = out['front_m'] >= start + BURN_IN_M + params.axle_distances_behind_front_m[-1]
    true_z = truth.profile.evaluate(
        out['front_m'][keep, None] - np.asarray(params.axle_distances_behind_front_m)[None])
    force_true = truth.forces_n[keep].std(axis=0)
    force_est = out['force'][keep].std(axis=0)
    figures = {
        'speed_kmh': case.speed_kmh, 'noise_mps2': case.noise_mps2, 'sensors': case.sensors,
        'truth': case.truth, 'length_m': case.length_m,
        'force_rms_true_n': force_true.tolist(),
        'force_rms_error_pct': float(np.max(np.abs(force_est / force_true - 1.0)) * 100.0),
        'force_nees': nees(out['force'][keep] - truth.forces_n[keep], out['force_std'][keep]),
        'axle_nees': nees(out['z'][keep] - true_z, out['z_std'][keep]),
    }
    figures.update(_d1_metrics(out['profile'], truth.profile,
                               start + BURN_IN_M - params.axle_distances_behind_front_m[-1]))
    return figures
