"""
Data with known truth: the forward engine's accelerations at every sensor, plus noise and bias.

The forward engine (:class:`.engine.StreamingEngine`, its profile spline, substeps and start)
runs unchanged; only its model carries the sensors' acceleration rows besides the forces
(:class:`SensorForceModel`), so the accelerations are what the engine computes, on the same
state, at the same instants as its forces.
"""

from dataclasses import dataclass

import numpy as np

from vt_dynamics.contract import NANOSECONDS_PER_SECOND
from vt_dynamics.engine import StreamingEngine
from vt_dynamics.engine.force_model import DiscreteForceModel
from vt_dynamics.model.irregularity import synthesise_ore_profile
from vt_dynamics.model.ore import DEFAULT_WAVELENGTH_BAND_M

from .sensors import ALL_SENSORS, sensor_state_space

#: Spacing of the synthesised profile's samples, as the irregularity source publishes [m].
PROFILE_SPACING_M = 0.25


class SensorForceModel(DiscreteForceModel):
    """The engine's discrete model with every sensor's acceleration row after the forces."""

    def _output_space(self, params):
        return sensor_state_space(params, ALL_SENSORS)


@dataclass
class TruthRun:
    """
    One forward run and its sensors.

    Attributes
    ----------
    stamps_ns : numpy.ndarray
        Output stamps [ns], shape (n,).
    front_chainage_m : numpy.ndarray
        Leading axle's chainage at each stamp [m], shape (n,).
    forces_n : numpy.ndarray
        Delta Q_1..4 [N], shape (n, 4).
    accelerations_mps2 : numpy.ndarray
        Noise-free accelerations of :data:`.sensors.ALL_SENSORS` [m/s^2, up], shape (n, 9).
    profile : OreProfile
        The truth profile (z up [m] = ``profile.evaluate(chainage)``).
    speed_mps : float

    """

    stamps_ns: np.ndarray
    front_chainage_m: np.ndarray
    forces_n: np.ndarray
    accelerations_mps2: np.ndarray
    profile: object
    speed_mps: float


def simulate_truth(params, speed_mps, length_m, seed=0, track='low', rate_hz=1000.0,
                   profile=None):
    """
    Run the forward engine over an ORE profile (3-100 m, or ``profile``) at a constant speed.

    Returns
    -------
    TruthRun

    """
    if profile is None:
        profile = synthesise_ore_profile(length_m, track=track,
                                         wavelength_band_m=DEFAULT_WAVELENGTH_BAND_M, seed=seed)
    chainage, z_up = profile.sample_uniform(PROFILE_SPACING_M, length_m)
    stamps = np.round(chainage / speed_mps * NANOSECONDS_PER_SECOND).astype(np.int64)
    engine = StreamingEngine(params, rate_hz)
    engine.model = SensorForceModel(params, engine.period_ns / NANOSECONDS_PER_SECOND,
                                    engine.model.block_length, engine.substeps)
    out = engine.push(stamps, chainage, z_up)
    front = chainage[0] + (out.stamps_ns - stamps[0]) * (speed_mps / NANOSECONDS_PER_SECOND)
    return TruthRun(out.stamps_ns, front, out.forces_n.copy(),
                    out.accelerations_up_mps2.copy(), profile, float(speed_mps))


def measured(truth, sensors, noise_mps2, bias_mps2, seed=0):
    """
    Return the sensors' readings: truth + white noise (std ``noise_mps2``) + a constant bias.

    ``bias_mps2`` is a number (every sensor) or one value per sensor [m/s^2].

    Returns
    -------
    numpy.ndarray
        Shape (n, len(sensors)).

    """
    columns = [ALL_SENSORS.index(name) for name in sensors]
    clean = truth.accelerations_mps2[:, columns]
    rng = np.random.default_rng(seed + 7919)
    return clean + np.asarray(bias_mps2, dtype=float) + noise_mps2 * rng.standard_normal(
        clean.shape)
