"""
The inputs and the reference of a HIL run: profiles, the in-process reference engine run.

A :class:`ReferenceRun` is what the dynamics node must publish for a :class:`Profile`: the
same engine, fed the same samples one by one, with the first output each push completes.
"""

from collections import namedtuple
from dataclasses import dataclass, field
import math

import numpy as np

from vt_dynamics import contract
from vt_dynamics.engine import DEFAULT_SUBSTEPS, InputLimits, StreamingEngine
from vt_dynamics.model.irregularity import SpeedSchedule, synthesise_ore_profile
from vt_dynamics.model.parameters import VehicleTrackParameters

INPUT_TOPIC = contract.BAG_IRREGULARITY_TOPIC
FORCE_TOPICS = contract.BAG_FORCE_TOPICS
BATCH_TOPIC = contract.BAG_BATCH_TOPIC
#: Stamp of the first sample of :func:`ore_profile` [ns] (any fixed value: time follows stamps).
DEFAULT_ORIGIN_NS = 1000 * contract.NANOSECONDS_PER_SECOND
DEFAULT_SPEED_MPS = 250.0 / 3.6
#: Samples per flow-controlled chunk: 200 samples at 250 km/h, 0.25 m give 720 output steps,
#: below the depth (1000) of every queue in between.
CHUNK_SAMPLES = 200
#: Node options that are input limits of the engine.
_LIMIT_NAMES = ('max_irregularity_m', 'max_speed_mps', 'max_gap_m', 'max_gap_s')

Profile = namedtuple('Profile', 'stamps_ns chainage_m z_up_m')
Profile.__doc__ = """
Irregularity samples: stamps [ns] (int64), chainage [m], z positive up [m], each shape (n,)."""


def ore_profile(duration_s=5.0, speed_mps=DEFAULT_SPEED_MPS, spacing_m=0.25, seed=0,
                origin_ns=DEFAULT_ORIGIN_NS, track='low'):
    """
    Return an ORE profile sampled every ``spacing_m`` and stamped at constant speed.

    Parameters
    ----------
    duration_s : float
        Travel time covered [s] (the vehicle needs ~0.3 s at 250 km/h before forces start).
    speed_mps : float
        Constant speed [m/s].
    spacing_m : float
        Sample spacing [m].
    seed : int
        Seed of the random phases.
    origin_ns : int
        Stamp of the first sample [ns].
    track : str
        ORE level, ``'low'`` or ``'high'``.

    Returns
    -------
    Profile

    """
    if not (math.isfinite(duration_s) and duration_s > 0.0):
        raise ValueError(f'duration_s = {duration_s!r} must be a positive finite time [s]')
    length_m = duration_s * speed_mps
    chainage, z_up = synthesise_ore_profile(max(length_m, 200.0), track=track,
                                            seed=seed).sample_uniform(spacing_m, length_m)
    relative_s = SpeedSchedule(speed_mps).time_at(chainage)
    stamps = int(origin_ns) + np.round(
        relative_s * contract.NANOSECONDS_PER_SECOND).astype(np.int64)
    return Profile(stamps, chainage, z_up)


def concatenate_profiles(*profiles):
    """Return the samples of ``profiles`` one after another (a :class:`Profile`)."""
    return Profile(*(np.concatenate([np.asarray(p[i]) for p in profiles]) for i in range(3)))


def default_vehicle():
    """Return the parameter set the nodes build from their defaults."""
    from vt_dynamics.nodes.ros_parameters import DEFAULT_DAMPING_RATIOS
    return VehicleTrackParameters.from_dict(DEFAULT_DAMPING_RATIOS)


def limits_from_node_params(node_params=None):
    """Return the engine's :class:`InputLimits` for dynamics-node parameters ``node_params``."""
    values = {name: float(value) for name, value in (node_params or {}).items()
              if name in _LIMIT_NAMES}
    return InputLimits(**values)


@dataclass
class ReferenceRun:
    """
    What the in-process engine outputs for a sample sequence fed one sample per push.

    Attributes
    ----------
    stamps_ns : numpy.ndarray
        Output stamps [ns], int64, shape (m,).
    forces_n : numpy.ndarray
        Delta Q_1..4 [N], shape (m, 4).
    source_index : numpy.ndarray
        For each output, the index of the input sample after whose push it appeared, shape (m,).
    counts : dict
        Rejection and re-synchronisation counts of the engine (kind -> count).
    outputs_after : numpy.ndarray
        Outputs produced once input i has been pushed, shape (n,).

    """

    stamps_ns: np.ndarray
    forces_n: np.ndarray
    source_index: np.ndarray
    counts: dict = field(default_factory=dict)
    outputs_after: np.ndarray = None

    @property
    def count(self):
        """Return the number of output steps."""
        return int(self.stamps_ns.size)


def reference_run(profile, params=None, rate_hz=1000.0, limits=None, engine=None,
                  substeps=DEFAULT_SUBSTEPS):
    """
    Feed ``profile`` sample by sample to a :class:`StreamingEngine` (as the node is fed).

    Parameters
    ----------
    profile : Profile or tuple
        (stamps_ns, chainage_m, z_up_m), each shape (n,).
    params : VehicleTrackParameters, optional
        Default :func:`default_vehicle`.
    rate_hz : float
        Step rate [Hz].
    limits : InputLimits, optional
        Input limits (see :func:`limits_from_node_params`).
    engine : StreamingEngine, optional
        Continue this engine instead of a new one (``params``, ``rate_hz``, ``limits``,
        ``substeps`` unused).
    substeps : int
        Model steps per output step (the node's ``substeps`` option).

    Returns
    -------
    ReferenceRun

    """
    if engine is None:
        engine = StreamingEngine(params or default_vehicle(), rate_hz=rate_hz,
                                 limits=limits or InputLimits(), substeps=substeps)
    stamps_in, chainage, z_up = (np.asarray(a) for a in profile)
    stamps, forces, source = [], [], []
    outputs_after = np.zeros(stamps_in.size, dtype=np.int64)
    produced = 0
    for index, (stamp, x, z) in enumerate(zip(stamps_in.tolist(), chainage.tolist(),
                                              z_up.tolist())):
        output = engine.push([stamp], [x], [z])
        n = output.stamps_ns.size
        if n:
            stamps.append(output.stamps_ns)
            forces.append(output.forces_n)
            source.append(np.full(n, index, dtype=np.int64))
            produced += n
        outputs_after[index] = produced
    if stamps:
        return ReferenceRun(np.concatenate(stamps), np.concatenate(forces),
                            np.concatenate(source), dict(engine.counts), outputs_after)
    return ReferenceRun(np.empty(0, np.int64), np.empty((0, 4)), np.empty(0, np.int64),
                        dict(engine.counts), outputs_after)
