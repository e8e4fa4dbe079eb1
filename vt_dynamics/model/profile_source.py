"""
The irregularity source's profile and stamps, shared by the source node and ``make-profile``.

Kept ROS-free so a profile can be made (and tested) without rclpy; the node and the CLI call
exactly these functions, so a bag written by ``make-profile`` carries the samples the node would
publish with the same parameters.
"""

from dataclasses import dataclass
import math

import numpy as np

from vt_dynamics.contract import NANOSECONDS_PER_SECOND

from vt_dynamics.model.irregularity import (cosine_dip, read_profile_csv, SpeedSchedule,
                                            synthesise_ore_profile)


@dataclass(frozen=True)
class ProfileSpec:
    """The profile the source publishes: the source node's profile parameters, same names."""

    #: ORE level of the synthetic profile, ``'low'`` or ``'high'``.
    track: str = 'low'
    #: Shortest wavelength of the synthetic profile [m].
    wavelength_min_m: float = 3.0
    #: Longest wavelength of the synthetic profile [m].
    wavelength_max_m: float = 100.0
    #: Random seed of the synthetic profile (>= 0).
    seed: int = 0
    #: Sample spacing of the synthetic profile [m].
    spacing_m: float = 0.25
    #: Length of the synthetic profile [m].
    length_m: float = 20000.0
    #: Read the profile from this CSV instead (empty: synthesise it).
    csv_path: str = ''
    #: Chainage of a cosine dip added to the profile [m].
    defect_chainage_m: float = 0.0
    #: Length of the dip [m].
    defect_length_m: float = 1.0
    #: Depth of the dip [m] (0: none).
    defect_depth_m: float = 0.0


def build_profile(spec=None, **parameters):
    """
    Build the profile that the source publishes.

    Parameters
    ----------
    spec : ProfileSpec, optional
        The profile; without it, ``parameters`` are its fields by name (the node's
        parameter names, so the node and ``make-profile`` pass theirs as they are).

    Returns
    -------
    tuple of numpy.ndarray
        (chainage_m, z_up_m) [m], each shape (n,).

    Raises
    ------
    ValueError
        Naming the parameter and the bad value; OSError for an unreadable CSV file.

    """
    spec = spec if spec is not None else ProfileSpec(**parameters)
    if spec.csv_path:
        chainage, z_up = read_profile_csv(spec.csv_path)
    else:
        chainage, z_up = _synthetic_profile(spec)
    depth_m, length_m = spec.defect_depth_m, spec.defect_length_m
    if not (math.isfinite(depth_m) and depth_m >= 0.0):
        raise ValueError(f'defect_depth_m = {depth_m!r} must be a finite number >= 0 [m]')
    if depth_m > 0.0:
        if not (math.isfinite(length_m) and length_m > 0.0):
            raise ValueError(f'defect_length_m = {length_m!r} must be a positive '
                             'finite number [m]')
        if not math.isfinite(spec.defect_chainage_m):
            raise ValueError(f'defect_chainage_m = {spec.defect_chainage_m!r} must be finite '
                             '[m]')
        z_up = z_up + cosine_dip(chainage, spec.defect_chainage_m, length_m, depth_m)
    return chainage, z_up


def _synthetic_profile(spec):
    """Return (chainage_m, z_up_m) of the synthetic ORE profile of ``spec``."""
    if spec.track not in ('low', 'high'):
        raise ValueError(f"track = {spec.track!r} must be 'low' or 'high'")
    for name in ('spacing_m', 'length_m'):
        value = getattr(spec, name)
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f'{name} = {value!r} must be a positive finite number [m]')
    low, high = spec.wavelength_min_m, spec.wavelength_max_m
    if not (math.isfinite(low) and math.isfinite(high) and 0.0 < low < high):
        raise ValueError(
            f'wavelength_min_m = {low!r}, wavelength_max_m = {high!r} must satisfy '
            '0 < wavelength_min_m < wavelength_max_m [m]')
    if spec.seed < 0:
        raise ValueError(f'seed = {spec.seed!r} must be >= 0')
    profile = synthesise_ore_profile(spec.length_m, track=spec.track,
                                     wavelength_band_m=(low, high), seed=spec.seed)
    return profile.sample_uniform(spec.spacing_m, spec.length_m)


def build_schedule(speed_mps, speed_profile, start_chainage_m):
    """
    Return the :class:`SpeedSchedule` (t = 0 at ``start_chainage_m``) of the parameters.

    Raises
    ------
    ValueError
        Naming ``speed_mps`` or ``speed_profile``.

    """
    if speed_profile:
        values = list(speed_profile)
        if len(values) < 2 or len(values) % 2:
            raise ValueError(f'speed_profile = {values!r} must be [x0, v0, x1, v1, ...] '
                             '(an even number of values, chainage [m] and speed [m/s])')
        points = list(zip(values[0::2], values[1::2]))
        try:
            return SpeedSchedule(points, start_chainage_m=start_chainage_m)
        except ValueError as exc:
            raise ValueError(f'speed_profile: {exc}') from None
    if not (math.isfinite(speed_mps) and speed_mps > 0.0):
        raise ValueError(f'speed_mps = {speed_mps!r} must be a positive finite speed [m/s]')
    return SpeedSchedule(speed_mps, start_chainage_m=start_chainage_m)


def relative_stamps_ns(schedule, chainage_m):
    """Return the passing times relative to the first sample [ns], int64, shape (n,)."""
    return np.round(schedule.time_at(chainage_m) * NANOSECONDS_PER_SECOND).astype(np.int64)


def profile_stamps_ns(chainage_m, speed_mps, speed_profile, origin_s):
    """
    Return the stamps [ns] of a profile passed at a speed, the first at ``origin_s`` [s].

    The speed is ``speed_mps`` [m/s] or the schedule ``speed_profile`` ([x0, v0, x1, v1, ...],
    as :func:`build_schedule`): the stamps ``make-profile`` writes.
    """
    schedule = build_schedule(speed_mps, speed_profile, float(chainage_m[0]))
    origin_ns = int(round(origin_s * NANOSECONDS_PER_SECOND))
    return origin_ns + relative_stamps_ns(schedule, chainage_m)
