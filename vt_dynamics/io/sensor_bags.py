"""
Bags of simulated sensors with known truth: what ``simulate-sensors`` writes for ``estimate``.

The forward engine's sensor accelerations (:mod:`.estimation.truth`) plus white noise and a
bias, on ``/sensors/acceleration/<sensor>``; the speed on ``/vehicle/speed`` every
:data:`SPEED_PERIOD_SAMPLES` samples (starting with the first); and the truth: the profile
samples the engine took (``/track/irregularity``) and its forces (``/wheel_force/axle_N``).
"""

import numpy as np

from vt_dynamics import contract
from vt_dynamics.estimation.truth import measured, PROFILE_SPACING_M, simulate_truth
from vt_dynamics.io.bags import (BagWriter, FORCE_TOPICS, typestore, write_forces,
                                 write_irregularity)
from vt_dynamics.io.cdr import encode_accel_stamped
from vt_dynamics.io.estimate_bags import BAG_SPEED_TOPIC

#: One speed message per this many acceleration samples.
SPEED_PERIOD_SAMPLES = 10


def speed_message(stamp_ns, speed_mps):
    """Return a serialised ``geometry_msgs/TwistStamped`` with twist.linear.x = speed."""
    store = typestore()
    types = store.types
    sec, nanosec = contract.ns_to_sec_nanosec(stamp_ns)
    header = types['std_msgs/msg/Header'](
        stamp=types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec),
        frame_id=contract.VEHICLE_FRAME)
    vector = types['geometry_msgs/msg/Vector3']
    twist = types['geometry_msgs/msg/Twist'](linear=vector(x=float(speed_mps), y=0.0, z=0.0),
                                             angular=vector(x=0.0, y=0.0, z=0.0))
    message = types[contract.SPEED_TYPE](header=header, twist=twist)
    return bytes(store.serialize_cdr(message, contract.SPEED_TYPE))


def write_sensor_bag(out_bag, params, run, noise, overwrite=False):
    """
    Simulate and write one sensor bag.

    Parameters
    ----------
    out_bag : str or pathlib.Path
        Output bag folder.
    params : VehicleTrackParameters
        The vehicle.
    run : tuple
        (speed [m/s], length [m], seed, sensors).
    noise : tuple
        (white noise std [m/s^2], bias [m/s^2]).
    overwrite : bool
        Replace an existing bag.

    Returns
    -------
    TruthRun

    """
    speed, length, seed, sensors = run
    truth = simulate_truth(params, speed, length, seed)
    readings = measured(truth, sensors, noise[0], noise[1], seed)
    topic_of = dict(zip(contract.SENSOR_NAMES, contract.SENSOR_TOPICS))
    with BagWriter(out_bag, overwrite=overwrite) as bag:
        topics = [contract.absolute(topic_of[name]) for name in sensors]
        for topic in topics:
            bag.add_topic(topic, contract.ACCELERATION_TYPE)
        columns = [np.frombuffer(b''.join(encode_accel_stamped(truth.stamps_ns, readings[:, i],
                                                               name)), dtype=np.uint8)
                   .reshape(truth.stamps_ns.size, -1) for i, name in enumerate(sensors)]
        bag.write_columns(topics, truth.stamps_ns, columns)
        bag.add_topic(BAG_SPEED_TOPIC, contract.SPEED_TYPE)
        for stamp in truth.stamps_ns[::SPEED_PERIOD_SAMPLES]:
            bag.write_raw(BAG_SPEED_TOPIC, stamp, speed_message(stamp, speed))
        chainage, z_up = truth.profile.sample_uniform(PROFILE_SPACING_M, length)
        stamps = np.round(chainage / speed * contract.NANOSECONDS_PER_SECOND).astype(np.int64)
        write_irregularity(bag, stamps, chainage, z_up)
        write_forces(bag, truth.stamps_ns, truth.forces_n, FORCE_TOPICS)
    return truth
