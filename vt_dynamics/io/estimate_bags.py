"""
Bags of the track estimator: accelerations and speed in, estimates out (``estimate``).

Input topics (root namespace): ``/sensors/acceleration/<sensor>`` (AccelStamped) for the
sensors present, ``/vehicle/speed`` (TwistStamped). The messages are fed in bag order to the
same :class:`.estimation.stream.EstimatorStream` as the live node; the output bag holds the
``/estimate/...`` topics of :mod:`vt_dynamics.contract`, stamped with the sample stamps.
"""

from dataclasses import dataclass, field

import numpy as np

from vt_dynamics import contract
from vt_dynamics.estimation.stream import EstimatorStream
from vt_dynamics.io.bags import bag_topics, BagError, BagWriter, iter_raw_messages, typestore
from vt_dynamics.io.cdr import (CdrError, decode_accel_linear_z, decode_point_stamped,
                                decode_wrench_force_z, encode_point_stamped,
                                encode_wrench_stamped)

#: Sensor name of each input topic as a bag holds it.
BAG_SENSOR_TOPICS = {contract.absolute(topic): name
                     for topic, name in zip(contract.SENSOR_TOPICS, contract.SENSOR_NAMES)}
BAG_SPEED_TOPIC = contract.absolute(contract.SPEED_TOPIC)


def sensors_in_bag(path):
    """Return the sensor names whose topics the bag holds, in the estimator's order."""
    topics, _ = bag_topics(path)
    return tuple(name for topic, name in BAG_SENSOR_TOPICS.items() if topic in topics)


def read_estimates(path):
    """
    Return ``{topic: rows}`` of a bag of estimates (PointStamped and WrenchStamped topics).

    ``rows`` is an array of (stamp [ns], point.x, point.z) per message; for a WrenchStamped,
    (stamp [ns], NaN, force.z).
    """
    found = {}
    for topic, msgtype, _, data in iter_raw_messages(path):
        if msgtype == contract.FORCE_TYPE:
            stamp, value = decode_wrench_force_z(data)
            x = np.nan
        else:
            stamp, x, _, value = decode_point_stamped(data)
        found.setdefault(topic, []).append((stamp, x, value))
    return {topic: np.array(rows) for topic, rows in found.items()}


@dataclass
class EstimateCollector:
    """The estimates of a run, as columns to write."""

    stamps_ns: list = field(default_factory=list)
    front_m: list = field(default_factory=list)
    z: list = field(default_factory=list)
    z_std: list = field(default_factory=list)
    forces: list = field(default_factory=list)
    forces_std: list = field(default_factory=list)
    profile: list = field(default_factory=list)
    profile_stamps_ns: list = field(default_factory=list)

    def extend(self, steps):
        """Append estimator steps."""
        for step in steps:
            self.stamps_ns.append(step.stamp_ns)
            self.front_m.append(step.front_chainage_m)
            self.z.append(step.irregularity_up_m)
            self.z_std.append(step.irregularity_std_m)
            self.forces.append(step.forces_n)
            self.forces_std.append(step.forces_std_n)
            for row in step.profile:
                self.profile.append(row)
                self.profile_stamps_ns.append(step.stamp_ns)


def run_stream(path, stream):
    """Feed a bag's sensor and speed messages to ``stream``; returns the collector."""
    collected = EstimateCollector()
    topics = [topic for topic, name in BAG_SENSOR_TOPICS.items() if name in stream.sensors]
    store = typestore()
    for topic, msgtype, _, data in iter_raw_messages(path, topics + [BAG_SPEED_TOPIC]):
        try:
            if topic == BAG_SPEED_TOPIC:
                message = store.deserialize_cdr(data, msgtype)
                stamp = contract.stamp_to_ns(message.header.stamp)
                collected.extend(stream.add_speed(stamp, message.twist.linear.x))
            else:
                stamp, value = decode_accel_linear_z(data)
                collected.extend(stream.add_acceleration(BAG_SENSOR_TOPICS[topic], stamp, value))
        except (CdrError, AttributeError) as exc:
            raise BagError(f'{topic}: a message that is not a {msgtype}: {exc}') from None
    return collected


def _point_column(stamps, x, z, frame_id):
    raw = b''.join(encode_point_stamped(s, xi, 0.0, zi, frame_id)
                   for s, xi, zi in zip(stamps, x, z))
    return np.frombuffer(raw, dtype=np.uint8).reshape(len(stamps), -1)


def _wrench_column(stamps, values, frame_id):
    return np.frombuffer(b''.join(encode_wrench_stamped(stamps, values, frame_id)),
                         dtype=np.uint8).reshape(len(stamps), -1)


def write_estimate_bag(out_bag, collected, distances_m, storage='mcap', overwrite=False):
    """Write the estimates to a new bag (atomically, see :class:`.bags.BagWriter`)."""
    stamps = np.asarray(collected.stamps_ns, dtype=np.int64)
    z, z_std = np.array(collected.z).reshape(-1, 4), np.array(collected.z_std).reshape(-1, 4)
    forces = np.array(collected.forces).reshape(-1, 4)
    forces_std = np.array(collected.forces_std).reshape(-1, 4)
    axle_x = np.asarray(collected.front_m)[:, None] - np.asarray(distances_m)[None, :]
    names, columns = [], []
    frame = contract.TRACK_FRAME
    for j in range(4):
        for topic, values, msgtype in (
                (contract.ESTIMATE_AXLE_IRREGULARITY_TOPICS[j], z[:, j], 'point'),
                (contract.ESTIMATE_AXLE_IRREGULARITY_STD_TOPICS[j], z_std[:, j], 'point'),
                (contract.ESTIMATE_FORCE_TOPICS[j], forces[:, j], 'wrench'),
                (contract.ESTIMATE_FORCE_STD_TOPICS[j], forces_std[:, j], 'wrench')):
            names.append((contract.absolute(topic), msgtype))
            columns.append(_point_column(stamps, axle_x[:, j], values, frame)
                           if msgtype == 'point'
                           else _wrench_column(stamps, values, contract.AXLE_FRAMES[j]))
    profile = np.array(collected.profile).reshape(-1, 3)
    profile_stamps = np.asarray(collected.profile_stamps_ns, dtype=np.int64)
    types = {'point': contract.IRREGULARITY_TYPE, 'wrench': contract.FORCE_TYPE}
    with BagWriter(out_bag, storage, overwrite) as bag:
        for topic, msgtype in names:
            bag.add_topic(topic, types[msgtype])
        if stamps.size:
            bag.write_columns([topic for topic, _ in names], stamps, columns)
        for topic, values in ((contract.ESTIMATE_IRREGULARITY_TOPIC, profile[:, 1]),
                              (contract.ESTIMATE_IRREGULARITY_STD_TOPIC, profile[:, 2])):
            topic = contract.absolute(topic)
            bag.add_topic(topic, contract.IRREGULARITY_TYPE)
            for stamp, x, value in zip(profile_stamps, profile[:, 0], values):
                bag.write_raw(topic, stamp, encode_point_stamped(stamp, x, 0.0, value, frame))
    return stamps.size, profile.shape[0]


def estimate_bag(in_bag, out_bag, params, config, start_chainage_m=0.0, storage='mcap',
                 overwrite=False):
    """
    Run the estimator over a bag of accelerations and speed; write its estimates.

    Returns
    -------
    tuple
        (samples estimated, profile nodes written, the stream's counts).

    """
    if not sensors_in_bag(in_bag):
        raise BagError(f'bag {str(in_bag)!r} holds none of the sensor topics '
                       f'{contract.SENSOR_TOPIC_FAMILY}')
    stream = EstimatorStream(params, config, start_chainage_m)
    collected = run_stream(in_bag, stream)
    if not collected.stamps_ns:
        raise BagError(f'bag {str(in_bag)!r}: no sample could be estimated (no speed on '
                       f'{BAG_SPEED_TOPIC} at or before the accelerations?)')
    samples, nodes = write_estimate_bag(out_bag, collected, params.axle_distances_behind_front_m,
                                        storage, overwrite)
    return samples, nodes, dict(stream.counts)
