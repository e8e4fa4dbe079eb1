"""
The irregularity source's profile and stamps, shared by the source node and ``make-profile``.

Kept ROS-free so a profile can be made (and tested) without rclpy; the node and the CLI call
exactly these functions, so a bag written by ``make-profile`` carries the samples the node would
publish with the same parameters.
"""

import math

import numpy as np

from vt_dynamics.contract import NANOSECONDS_PER_SECOND

from vt_dynamics.model.irregularity import (cosine_dip, read_profile_csv, SpeedSchedule,
                                            synthesise_ore_profile)


def build_profile(track='low', wavelength_min_m=3.0, wavelength_max_m=100.0, seed=0,
                  spacing_m=0.25, length_m=20000.0, csv_path='', defect_chainage_m=0.0,
                  defect_length_m=1.0, defect_depth_m=0.0):
    """
    Build the profile that the source publishes (the node's parameters as arguments).

    Returns
    -------
    tuple of numpy.ndarray
        (chainage_m, z_up_m) [m], each shape (n,).

    Raises
    ------
    ValueError
        Naming the parameter and the bad value; OSError for an unreadable CSV file.

    """
    if csv_path:
        chainage, z_up = read_profile_csv(csv_path)
    else:
        if track not in ('low', 'high'):
            raise ValueError(f"track = {track!r} must be 'low' or 'high'")
        for name, value in (('spacing_m', spacing_m), ('length_m', length_m)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} = {value!r} must be a positive finite number [m]')
        if not (math.isfinite(wavelength_min_m) and math.isfinite(wavelength_max_m)
                and 0.0 < wavelength_min_m < wavelength_max_m):
            raise ValueError(
                f'wavelength_min_m = {wavelength_min_m!r}, wavelength_max_m = '
                f'{wavelength_max_m!r} must satisfy 0 < wavelength_min_m < wavelength_max_m '
                '[m]')
        if seed < 0:
            raise ValueError(f'seed = {seed!r} must be >= 0')
        profile = synthesise_ore_profile(length_m, track=track,
                                         wavelength_band_m=(wavelength_min_m,
                                                            wavelength_max_m), seed=seed)
        chainage, z_up = profile.sample_uniform(spacing_m, length_m)
    if not (math.isfinite(defect_depth_m) and defect_depth_m >= 0.0):
        raise ValueError(f'defect_depth_m = {defect_depth_m!r} must be a finite number >= 0 '
                         '[m]')
    if defect_depth_m > 0.0:
        if not (math.isfinite(defect_length_m) and defect_length_m > 0.0):
            raise ValueError(f'defect_length_m = {defect_length_m!r} must be a positive '
                             'finite number [m]')
        if not math.isfinite(defect_chainage_m):
            raise ValueError(f'defect_chainage_m = {defect_chainage_m!r} must be finite [m]')
        z_up = z_up + cosine_dip(chainage, defect_chainage_m, defect_length_m, defect_depth_m)
    return chainage, z_up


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
