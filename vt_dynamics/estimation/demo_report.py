"""
The report of ``vt-dynamics demo --estimate``: the live estimates against the truth.

``estimate_report.png`` shows the smoothed profile against the truth with the +/- 2 sigma
band the estimator states, the D1 (3-25 m) profiles, and the wheel force of axle 1 against
the forward engine's; ``estimate_summary.json`` holds the figures. The run itself is
:func:`vt_dynamics.ros.estimate_demo.run_estimate_demo`.
"""

import io
import json
import os

import numpy as np

from vt_dynamics import contract
from vt_dynamics.files import atomic_write

REPORT_NAME = 'estimate_report.png'
SUMMARY_NAME = 'estimate_summary.json'


def write_estimate_report(out_dir, recorded, truth, speed_kmh, noise):
    """
    Draw the PNG (profile, D1 profile, force of axle 1 with +/- 2 sigma); write the summary.

    ``recorded`` is :func:`vt_dynamics.io.estimate_bags.read_estimates` of the recorded bag,
    ``truth`` the :class:`.truth.TruthRun` the sensors were simulated from, ``noise`` the
    sensors' (white noise RMS, bias) [m/s^2]. Returns the summary (a dict of figures).

    Raises
    ------
    ValueError
        The estimator published too little to report.

    """
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt
    from scipy import signal
    from vt_dynamics.analysis.track_quality import d1_filter_taps
    profile = recorded.get(contract.absolute(contract.ESTIMATE_IRREGULARITY_TOPIC))
    profile_std = recorded.get(contract.absolute(contract.ESTIMATE_IRREGULARITY_STD_TOPIC))
    force = recorded.get(contract.absolute(contract.ESTIMATE_FORCE_TOPICS[0]))
    force_std = recorded.get(contract.absolute(contract.ESTIMATE_FORCE_STD_TOPICS[0]))
    if profile is None or force is None or len(profile) < 100:
        raise ValueError('the estimator published too little to report; see the logs')
    profile, s, profile_unpaired = _paired(profile, profile_std)
    force, fs, force_unpaired = _paired(force, force_std)
    x, z = profile[:, 1], profile[:, 2]
    true_z = truth.profile.evaluate(x)
    figure, axes = plt.subplots(3, 1, figsize=(11, 10))
    axes[0].fill_between(x, (z - 2 * s) * 1e3, (z + 2 * s) * 1e3, color='C0', alpha=0.25,
                         label='estimate +/- 2 sigma (stated)')
    axes[0].plot(x, true_z * 1e3, 'k', lw=0.8, label='truth')
    axes[0].plot(x, z * 1e3, 'C0', lw=0.8, label='estimate (smoothed)')
    axes[0].set(xlabel='chainage [m]', ylabel='irregularity z [mm, up]',
                title=f'track estimator at {speed_kmh:g} km/h, 9 sensors, noise '
                      f'{noise[0]} m/s^2, bias {noise[1]} m/s^2')
    taps = d1_filter_taps(float(np.median(np.diff(x))))
    keep = slice(taps.size // 2, len(x) - taps.size // 2)
    d1_true = signal.oaconvolve(true_z, taps, mode='valid')
    d1_est = signal.oaconvolve(z, taps, mode='valid')
    correlation = float(np.corrcoef(d1_est, d1_true)[0, 1]) if d1_true.size > 10 else np.nan
    axes[1].plot(x[keep], d1_true * 1e3, 'k', lw=0.8, label='truth, D1 (3-25 m)')
    axes[1].plot(x[keep], d1_est * 1e3, 'C0', lw=0.8,
                 label=f'estimate, D1 (corr {correlation:.3f})')
    axes[1].set(xlabel='chainage [m]', ylabel='D1 longitudinal level [mm]')
    t = (force[:, 0] - truth.stamps_ns[0]) / contract.NANOSECONDS_PER_SECOND
    index = np.searchsorted(truth.stamps_ns, force[:, 0].astype(np.int64))
    f_true = truth.forces_n[np.minimum(index, len(truth.forces_n) - 1), 0]
    axes[2].fill_between(t, force[:, 2] - 2 * fs, force[:, 2] + 2 * fs, color='C1', alpha=0.3,
                         label='estimate +/- 2 sigma')
    axes[2].plot(t, f_true, 'k', lw=0.6, label='forward engine')
    axes[2].plot(t, force[:, 2], 'C1', lw=0.6, label='estimate')
    axes[2].set(xlabel='time [s]', ylabel='Delta Q axle 1 [N]')
    for axis in axes:
        axis.legend(loc='upper right', fontsize=8)
        axis.grid(alpha=0.3)
    figure.tight_layout()
    path = os.path.join(out_dir, REPORT_NAME)
    buffer = io.BytesIO()
    figure.savefig(buffer, format='png', dpi=90)
    plt.close(figure)
    atomic_write(path, buffer.getvalue())
    summary = {'speed_kmh': speed_kmh, 'profile_nodes': int(len(x)),
               'profile_error_rms_mm': float(np.std(z - true_z) * 1e3),
               'profile_stated_sigma_mean_mm': float(np.mean(s) * 1e3),
               'profile_within_2_sigma': float(np.mean(np.abs(z - true_z) <= 2 * s)),
               'd1_correlation': correlation,
               'force_axle_1_rms_true_n': float(np.std(f_true)),
               'force_axle_1_rms_estimate_n': float(np.std(force[:, 2])),
               'profile_rows_without_their_std': profile_unpaired,
               'force_rows_without_their_std': force_unpaired}
    atomic_write(os.path.join(out_dir, SUMMARY_NAME), json.dumps(summary, indent=1) + '\n')
    return summary


def _paired(values, stds):
    """
    Return (the value rows that have their std row, those stds, how many rows had none).

    A value and its std are two messages, on two topics: a recorder on a loaded machine can
    keep one and miss the other, so they are paired by stamp and chainage, not by position.
    """
    if stds is None:
        raise ValueError('the estimator published no standard deviations; see the logs')

    def key(row):  # a force row has no chainage (NaN, which equals nothing)
        return int(row[0]), float(row[1]) if np.isfinite(row[1]) else None
    std_of = {key(row): row[2] for row in stds}
    keys = [key(row) for row in values]
    found = np.array([key in std_of for key in keys], dtype=bool)
    if np.count_nonzero(found) < 100:
        raise ValueError('the estimator published too little to report; see the logs')
    paired = values[found]
    sigma = np.array([std_of[key] for key, hit in zip(keys, found) if hit])
    return paired, sigma, int(found.size - np.count_nonzero(found))
