"""
Offline processing: a bag of irregularity samples in, the same wheel forces as the live node out.

The samples are fed to :class:`vt_dynamics.engine.StreamingEngine`, the code the live
node runs, so ``vt-dynamics process`` and the node cannot disagree; no rclpy is needed. The
output bag holds the four wheel-force topics and the three carbody acceleration topics (same
types, frame ids and stamps as the node) plus a copy of the input messages, and is written
atomically.
"""

from dataclasses import dataclass, field
from pathlib import Path
import time

import numpy as np

from vt_dynamics import contract
from vt_dynamics.engine import DEFAULT_SUBSTEPS, InputLimits, StreamingEngine
from vt_dynamics.files import atomic_output
from vt_dynamics.io.bags import ACCELERATION_TOPICS, BagError, BagWriter, decode_irregularity
from vt_dynamics.io.bags import FORCE_TOPICS, FORCE_TYPE, IRREGULARITY_TOPIC, IRREGULARITY_TYPE
from vt_dynamics.io.bags import read_raw_topic
from vt_dynamics.io.cdr import encode_accel_stamped_array, encode_wrench_stamped_array

#: Samples per engine push: bounds memory of the intermediate arrays (about 5 kB per sample at
#: 5 substeps) and paces progress; the outputs do not depend on it.
PROCESS_CHUNK_SAMPLES = 4096
#: Output steps encoded per chunk when writing a force bag: bounds the encoded messages held.
ENCODE_CHUNK_STEPS = 65_536


@dataclass(frozen=True)
class EngineSettings:
    """How the streaming engine steps a recorded profile (the node's options of the same names)."""

    #: Output (sample) rate [Hz].
    rate_hz: float = 1000.0
    #: Plausibility limits (None: the node's defaults).
    limits: InputLimits = None
    #: Model steps per output step.
    substeps: int = DEFAULT_SUBSTEPS
    #: The contact law, ``'linear'`` or ``'hertz'`` (the node's ``contact``).
    contact: str = 'linear'


@dataclass(frozen=True)
class OutputSelection:
    """Where the offline outputs go besides the force bag."""

    #: Also write the forces as CSV here.
    csv_path: str = None
    #: Storage plugin of the force bag (``mcap`` or ``sqlite3``).
    storage: str = 'mcap'
    #: Replace existing outputs.
    overwrite: bool = False


@dataclass
class ProcessReport:
    """What :func:`process_bag` did: counts of samples, outputs and rejections by kind."""

    samples: int = 0
    accepted: int = 0
    outputs: int = 0
    rejected: dict = field(default_factory=dict)
    first_stamp_ns: int = None
    last_stamp_ns: int = None
    stepping_s: float = 0.0


def compute_outputs(stamps_ns, chainage_m, z_up_m, params, settings=None, progress=None,
                    events=None):
    """
    Run the streaming engine over a whole recorded profile: forces and carbody accelerations.

    The samples go through :meth:`StreamingEngine.push` in chunks: the engine's one path,
    which gives the live node's outputs bit for bit however the samples are grouped.

    Parameters
    ----------
    stamps_ns, chainage_m, z_up_m : numpy.ndarray
        The samples as the node receives them, shape (n,) each.
    params : VehicleTrackParameters
        The vehicle-track parameters.
    settings : EngineSettings, optional
        Output rate, plausibility limits, substeps and contact law (default: the node's).
    progress : callable, optional
        Called with (samples done, samples total).
    events : list, optional
        If given, ``(sample index, kind)`` of every rejected sample and re-synchronisation is
        appended to it, in order (the summary tables place them by chainage).

    Returns
    -------
    stamps_out_ns : numpy.ndarray
        Output stamps [ns], shape (m,).
    forces_n : numpy.ndarray
        Delta Q_1..4 [N], shape (m, 4).
    accelerations_up_mps2 : numpy.ndarray
        Vertical carbody acceleration above the front pivot, centre, above the rear pivot
        [m/s^2, positive up], shape (m, 3).
    engine : StreamingEngine
        The engine, for its counters.

    """
    settings = settings if settings is not None else EngineSettings()
    engine = StreamingEngine(params, rate_hz=settings.rate_hz,
                             limits=settings.limits if settings.limits is not None
                             else InputLimits(), substeps=settings.substeps,
                             contact=settings.contact)
    out_stamps, out_forces, out_accelerations = [], [], []
    total = len(stamps_ns)
    started = time.perf_counter()
    for start in range(0, total, PROCESS_CHUNK_SAMPLES):
        stop = min(total, start + PROCESS_CHUNK_SAMPLES)
        output = engine.push(stamps_ns[start:stop], chainage_m[start:stop], z_up_m[start:stop])
        out_stamps.append(output.stamps_ns)
        out_forces.append(output.forces_n)
        out_accelerations.append(output.accelerations_up_mps2)
        if events is not None:
            events.extend((start + index, kind) for kind, index, _ in output.events)
        if progress is not None:
            progress(stop, total)
    engine.stepping_s = time.perf_counter() - started
    return (np.concatenate(out_stamps), np.concatenate(out_forces),
            np.concatenate(out_accelerations), engine) if out_stamps else (
        np.empty(0, dtype=np.int64), np.empty((0, 4)), np.empty((0, 3)), engine)


def compute_forces(stamps_ns, chainage_m, z_up_m, params, settings=None, progress=None,
                   events=None):
    """
    Run the streaming engine over a whole recorded profile: :func:`compute_outputs`, forces only.

    Returns
    -------
    (stamps_out_ns, forces_n, engine), as :func:`compute_outputs` without the accelerations.

    """
    stamps, forces, _, engine = compute_outputs(stamps_ns, chainage_m, z_up_m, params, settings,
                                                progress, events)
    return stamps, forces, engine


@dataclass
class BagResult:
    """Everything :func:`run_bag` computed: the report, the input samples and the forces."""

    report: ProcessReport
    stamps_ns: np.ndarray
    chainage_m: np.ndarray
    z_up_m: np.ndarray
    force_stamps_ns: np.ndarray
    forces_n: np.ndarray
    #: Vertical carbody accelerations [m/s^2, positive up], shape (m, 3), at the force stamps.
    accelerations_up_mps2: np.ndarray
    #: ``(input sample index, kind)`` of every rejected sample and re-synchronisation.
    events: list


def run_bag(in_bag, out_bag, params, settings=None, outputs=None, topic=IRREGULARITY_TOPIC,
            progress=None):
    """
    Do what :func:`process_bag` does and return the arrays too; ``out_bag=None`` writes no bag.

    The many-bag path (:mod:`vt_dynamics.fleet`) calls this, so its forces are the single-bag
    command's, and it summarises the returned arrays without reading the force bag back.

    Returns
    -------
    BagResult

    """
    outputs = outputs if outputs is not None else OutputSelection()
    for output in (out_bag, outputs.csv_path):
        if output is not None and Path(output).exists() and not outputs.overwrite:
            raise BagError(f'output {str(output)!r} exists (use --overwrite)')
    # Read once: the samples for the engine and the raw messages for the output's copy.
    raw_input = read_raw_topic(in_bag, topic, IRREGULARITY_TYPE)
    stamps, chainage, z_up = decode_irregularity(in_bag, topic, raw_input[1])
    events = []
    forces_stamps, forces, accelerations, engine = compute_outputs(
        stamps, chainage, z_up, params, settings, progress, events)
    if out_bag is not None:
        write_force_bag(raw_input, out_bag, forces_stamps, forces, accelerations, topic, outputs)
    if outputs.csv_path is not None:
        write_forces_csv(outputs.csv_path, forces_stamps, forces)
    report = ProcessReport(samples=len(stamps), accepted=engine.accepted_count,
                           outputs=len(forces_stamps),
                           rejected={kind: count for kind, count in engine.counts.items()
                                     if count},
                           first_stamp_ns=int(forces_stamps[0]) if len(forces_stamps) else None,
                           last_stamp_ns=int(forces_stamps[-1]) if len(forces_stamps) else None,
                           stepping_s=engine.stepping_s)
    return BagResult(report, stamps, chainage, z_up, forces_stamps, forces, accelerations,
                     events)


def process_bag(in_bag, out_bag, params, settings=None, outputs=None, topic=IRREGULARITY_TOPIC,
                progress=None):
    """
    Read irregularity samples from ``in_bag``, compute forces, write ``out_bag`` (and a CSV).

    Parameters
    ----------
    in_bag, out_bag : str or pathlib.Path
        Input bag (``topic`` of irregularity samples) and output force bag folder.
    params : VehicleTrackParameters
        The vehicle-track parameters.
    settings : EngineSettings, optional
        How the engine steps (default: the node's defaults).
    outputs : OutputSelection, optional
        CSV, storage plugin and overwrite (default: no CSV, mcap, no overwrite).
    topic : str
        Input topic.
    progress : callable, optional
        Called with (samples done, samples total).

    Raises
    ------
    BagError
        Unreadable input, missing topic, wrong type, stamps going backwards, existing output.

    Returns
    -------
    ProcessReport

    """
    return run_bag(in_bag, Path(out_bag), params, settings, outputs, topic, progress).report


def write_force_bag(in_bag, out_bag, forces_stamps, forces, accelerations,
                    topic=IRREGULARITY_TOPIC, outputs=None):
    """
    Write the input's ``topic`` messages, the force and the acceleration topics.

    The input messages come first, at their bag times; then per output step the four force
    and the three acceleration messages, in that order. Messages are handed to the writer as
    numpy arrays (:meth:`BagWriter.write_columns`), which builds the mcap chunks without a
    Python call per message; the file is the one per-message writes give.

    Parameters
    ----------
    in_bag : str or pathlib.Path or tuple
        Input bag, or its ``topic`` already read: (bag times [ns], messages) as
        :func:`~vt_dynamics.io.bags.read_raw_topic` returns them.
    out_bag : str or pathlib.Path
        Output bag folder (written atomically).
    forces_stamps : numpy.ndarray
        Output stamps [ns], shape (m,).
    forces, accelerations : numpy.ndarray
        Delta Q_1..4 [N], shape (m, 4); carbody accelerations [m/s^2, up], shape (m, 3).
    topic : str
        Input topic copied.
    outputs : OutputSelection, optional
        Its ``storage`` (``'mcap'``, or ``'sqlite3'``: the per-message path) and ``overwrite``
        (replace an existing ``out_bag``); its ``csv_path`` is not used here.

    """
    outputs = outputs if outputs is not None else OutputSelection()
    with BagWriter(out_bag, storage=outputs.storage, overwrite=outputs.overwrite) as bag:
        bag.add_topic(topic, IRREGULARITY_TYPE)
        _copy_messages(bag, in_bag, topic)
        topics = FORCE_TOPICS + ACCELERATION_TOPICS
        for force_topic in FORCE_TOPICS:
            bag.add_topic(force_topic, FORCE_TYPE)
        for acceleration_topic in ACCELERATION_TOPICS:
            bag.add_topic(acceleration_topic, contract.ACCELERATION_TYPE)
        # A chunk of steps at a time: the encoded records of a whole 100 km route would take
        # about 0.9 GB; the bag's bytes and order are the same either way.
        for start in range(0, len(forces_stamps), ENCODE_CHUNK_STEPS):
            stamps = forces_stamps[start:start + ENCODE_CHUNK_STEPS]
            rows = slice(start, start + stamps.size)
            columns = [encode_wrench_stamped_array(stamps, forces[rows, axle], frame)
                       for axle, frame in enumerate(contract.AXLE_FRAMES)]
            columns += [encode_accel_stamped_array(stamps, accelerations[rows, point], frame)
                        for point, frame in enumerate(contract.CARBODY_FRAMES)]
            bag.write_columns(topics, stamps, columns)


def _copy_messages(bag, in_bag, topic):
    """Copy ``topic``'s messages of ``in_bag`` at their bag times, in one batch if same-size."""
    times, messages = in_bag if isinstance(in_bag, tuple) else read_raw_topic(
        in_bag, topic, IRREGULARITY_TYPE)
    if isinstance(messages, np.ndarray):
        bag.write_columns([topic], times, [messages])
        return
    if messages and all(len(data) == len(messages[0]) for data in messages):
        column = np.frombuffer(b''.join(messages), dtype=np.uint8).reshape(len(messages), -1)
        bag.write_columns([topic], times, [column])
        return
    for bag_time_ns, data in zip(times.tolist(), messages):
        bag.write_raw(topic, bag_time_ns, data)


def write_forces_csv(path, stamps_ns, forces_n):
    """Write ``stamp_ns,force_axle_1_n,...`` rows atomically (temp file, then rename)."""
    with atomic_output(path) as stream:
        stream.write('stamp_ns,force_axle_1_n,force_axle_2_n,force_axle_3_n,force_axle_4_n\n')
        table = np.column_stack([np.asarray(stamps_ns, dtype=np.int64).astype(object),
                                 forces_n.astype(object)])
        stream.writelines(
            f'{row[0]},{row[1]!r},{row[2]!r},{row[3]!r},{row[4]!r}\n' for row in table)
