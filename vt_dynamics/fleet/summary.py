"""
The summary of one processed bag: one row for the whole bag and one per kilometre.

Only the package's own analysis is used: :class:`~vt_dynamics.analysis.running.RunRms` for
the RMS and peaks, :func:`~vt_dynamics.analysis.limits.check_wheel_forces` for the limit
levels (the force monitor's checks), :func:`~vt_dynamics.analysis.track_quality.d1_window_std`
for the track level estimate, and the engine's own rejection kinds and counts.

Where a force belongs: axle j's force at output time t acts at that axle's chainage,
x_j(t) = x_front(t) - d_j, the front chainage being the piecewise-linear interpolation of the
accepted (stamp, chainage) samples (what the engine itself does) and d_j the axle's distance
behind the leading axle. A kilometre k holds the chainages [1000 k, 1000 (k + 1)) m; input
samples, rejections and D1 windows (by their centre) are placed the same way.
"""

import math

import numpy as np

from vt_dynamics.analysis.limits import (check_wheel_forces, DEFAULT_WARN_FRACTION,
                                         GMTT0088_SOURCE, GMTT0088_WHEEL_FORCE_LIMIT_N, Limit,
                                         worst)
from vt_dynamics.analysis.running import RunRms
from vt_dynamics.analysis.track_quality import d1_window_std
from vt_dynamics.engine import REJECTION_KINDS, RESYNC_KINDS

#: Length of a summary section [m].
KILOMETRE_M = 1000.0
AXLES = 4

#: Columns of the numbers, in table order (identity columns come first, see ``batch``).
NUMBER_COLUMNS = (
    ('from_m', 'm', 'start of the section (bag: first input chainage)'),
    ('to_m', 'm', 'end of the section (bag: last input chainage)'),
    ('samples', '-', 'input irregularity samples in the section'),
    ('force_samples', '-', 'axle force samples in the section (all four axles)'),
) + tuple((f'rms_axle_{j}_n', 'N', f'RMS of Delta Q of axle {j}') for j in range(1, 5)) + (
    ('max_abs_dq_n', 'N', 'largest |Delta Q| of any axle'),
    ('max_total_force_n', 'N', 'largest Q0 + Delta Q of any axle'),
    ('min_total_force_n', 'N', 'smallest Q0 + Delta Q of any axle'),
    ('limit_level', '-', 'worst limit check: 0 OK, 1 WARN, 2 ERROR (as the force monitor)'),
    ('over_total_limit_samples', '-', 'axle force samples with Q0 + Delta Q above the limit'),
    ('over_dynamic_limit_samples', '-',
     'axle force samples with |Delta Q| above the dynamic limit (empty: no limit set)'),
    ('unloaded_samples', '-', 'axle force samples with Q0 + Delta Q <= 0 (lift-off)'),
) + tuple((f'rejected_{kind}', '-', f'input samples rejected as {kind}')
          for kind in REJECTION_KINDS) + tuple(
    (f'{kind}s', '-', 'gaps in the input (each starts a re-synchronisation)')
    for kind in RESYNC_KINDS) + (
    ('d1_std_max_m', 'm', 'largest D1 longitudinal level std over 200 m windows'),
    ('d1_std_mean_m', 'm', 'mean of the D1 std of those windows'),
    ('d1_windows', '-', 'D1 windows (200 m, step 25 m) whose centre lies in the section'),
)


class SummaryLimits:
    """
    The limits the summary checks: the monitor's total-force limit and an optional |dQ| limit.

    Parameters
    ----------
    total : Limit
        Limit on Q0 + Delta Q (default GM/TT0088, 322 kN).
    dynamic : Limit or None
        Limit on |Delta Q|; None checks none.

    """

    def __init__(self, total, dynamic=None):
        """Keep the limits."""
        self.total = total
        self.dynamic = dynamic


def _km(chainage_m):
    return np.floor(np.asarray(chainage_m, dtype=float) / KILOMETRE_M)


def _accepted_mask(count, events):
    mask = np.ones(count, dtype=bool)
    rejected = [index for index, kind in events if kind in REJECTION_KINDS]
    mask[rejected] = False
    return mask


def _event_chainage(chainage_m, events):
    """Chainage of each event's sample; a non-finite one takes the last finite before it."""
    finite = np.where(np.isfinite(chainage_m), chainage_m, -np.inf)
    carried = np.maximum.accumulate(finite) if finite.size else finite
    return [(float(carried[index]), kind) for index, kind in events]


def _force_stats(q0, forces, limits):
    """Return the force columns of one section: forces is a list of 4 arrays (one per axle)."""
    stats = {}
    all_forces = np.concatenate(forces)
    for j, values in enumerate(forces, 1):
        run = RunRms()
        run.update(values)
        stats[f'rms_axle_{j}_n'] = run.value if run.count else None
    stats['force_samples'] = int(all_forces.size)
    if not all_forces.size:
        stats.update(max_abs_dq_n=None, max_total_force_n=None, min_total_force_n=None,
                     limit_level=None, over_total_limit_samples=0,
                     over_dynamic_limit_samples=None if limits.dynamic is None else 0,
                     unloaded_samples=0)
        return stats
    results = check_wheel_forces(q0, all_forces, limits.total, limits.dynamic)
    stats['max_abs_dq_n'] = float(np.max(np.abs(all_forces)))
    stats['max_total_force_n'] = q0 + float(np.max(all_forces))
    stats['min_total_force_n'] = q0 + float(np.min(all_forces))
    stats['limit_level'] = int(worst(results)[0])
    stats['over_total_limit_samples'] = int(np.count_nonzero(q0 + all_forces
                                                             > limits.total.value))
    stats['over_dynamic_limit_samples'] = None if limits.dynamic is None else int(
        np.count_nonzero(np.abs(all_forces) > limits.dynamic.value))
    # No contact: negative under the linear law, exactly zero under the Hertz law.
    stats['unloaded_samples'] = int(np.count_nonzero(q0 + all_forces <= 0.0))
    return stats


def _track_stats(windows):
    if not windows:
        return {'d1_std_max_m': None, 'd1_std_mean_m': None, 'd1_windows': 0}
    values = [window.std_m for window in windows]
    return {'d1_std_max_m': max(values), 'd1_std_mean_m': math.fsum(values) / len(values),
            'd1_windows': len(values)}


def _event_counts(placed):
    counts = {f'rejected_{kind}': 0 for kind in REJECTION_KINDS}
    counts.update({f'{kind}s': 0 for kind in RESYNC_KINDS})
    for _, kind in placed:
        if kind in REJECTION_KINDS:
            counts[f'rejected_{kind}'] += 1
        elif kind in RESYNC_KINDS:
            counts[f'{kind}s'] += 1
    return counts


def summarise(result, params, limits):
    """
    Summarise one :class:`~vt_dynamics.io.processing.BagResult`: (bag numbers, km rows).

    Parameters
    ----------
    result : BagResult
        What :func:`~vt_dynamics.io.processing.run_bag` returned.
    params : VehicleTrackParameters
        The parameters used (axle distances, static wheel load Q0).
    limits : SummaryLimits
        The limits to check.

    Returns
    -------
    bag : dict
        The numbers of the whole bag (:data:`NUMBER_COLUMNS`).
    kilometres : list of dict
        One dict per kilometre with data, ``km`` (the index k) first, in chainage order.

    """
    q0 = float(params.static_wheel_load_n)
    chainage = result.chainage_m
    mask = _accepted_mask(chainage.size, result.events)
    accepted_stamps, accepted_chainage = result.stamps_ns[mask], chainage[mask]
    if result.force_stamps_ns.size:
        front = np.interp(result.force_stamps_ns.astype(float),
                          accepted_stamps.astype(float), accepted_chainage)
    else:
        front = np.empty(0)
    axle_km = [_km(front - distance) for distance in params.axle_distances_behind_front_m]
    placed = _event_chainage(chainage, result.events)
    windows = d1_window_std(accepted_chainage, result.z_up_m[mask]) if mask.any() else []
    window_km = [_km(0.5 * (window.window_start_m + window.window_end_m)) for window in windows]
    finite = chainage[np.isfinite(chainage)]
    bag = {'from_m': float(finite.min()) if finite.size else None,
           'to_m': float(finite.max()) if finite.size else None,
           'samples': int(chainage.size)}
    bag.update(_force_stats(q0, [result.forces_n[:, j] for j in range(AXLES)], limits))
    bag.update(_event_counts(placed))
    bag.update(_track_stats(windows))
    sample_km = _km(np.where(np.isfinite(chainage), chainage, np.nan))
    kilometres = set(np.unique(sample_km[np.isfinite(sample_km)]).tolist())
    for km in axle_km:
        kilometres.update(np.unique(km).tolist())
    rows = []
    for k in sorted(kilometres):
        row = {'km': int(k), 'from_m': k * KILOMETRE_M, 'to_m': (k + 1) * KILOMETRE_M,
               'samples': int(np.count_nonzero(sample_km == k))}
        row.update(_force_stats(q0, [result.forces_n[axle_km[j] == k, j] for j in range(AXLES)],
                                limits))
        row.update(_event_counts([item for item in placed
                                  if math.floor(item[0] / KILOMETRE_M) == k]))
        row.update(_track_stats([window for window, km in zip(windows, window_km) if km == k]))
        rows.append(row)
    return bag, rows


def default_limits(total_force_limit_n=None, dynamic_force_limit_n=None, warn_fraction=None):
    """Return :class:`SummaryLimits` as the force monitor builds them from its parameters."""
    fraction = DEFAULT_WARN_FRACTION if warn_fraction is None else warn_fraction
    total_n = GMTT0088_WHEEL_FORCE_LIMIT_N if total_force_limit_n is None else total_force_limit_n
    total = Limit('total vertical wheel force Q0 + dQ', total_n, 'N',
                  GMTT0088_SOURCE if total_n == GMTT0088_WHEEL_FORCE_LIMIT_N
                  else 'configured total_force_limit_n', fraction)
    dynamic = None
    if dynamic_force_limit_n:
        dynamic = Limit('dynamic wheel force |dQ|', dynamic_force_limit_n, 'N',
                        'configured dynamic_force_limit_n', fraction)
    return SummaryLimits(total, dynamic)
