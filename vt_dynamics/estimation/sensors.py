"""
The accelerometers an in-service vehicle carries, as outputs of the model's state space.

Each sensor measures the vertical acceleration of one body point, positive up (REP 103):
the axle boxes move with their wheelset, a bogie-frame sensor sits at the bogie centre
(its bounce), the carbody sensors at the three points the dynamics node already names. The
acceleration is the velocity rows of x' = A x + B u, a = S (A[n:] x + B[n:] u) with S the
point's displacement map; the model's coordinates are positive down, so the rows are negated.
The axle-box rows carry a direct feed-through of the irregularity (the contact spring acts
on the wheelset), which is what makes short wavelengths observable from them.
"""

import numpy as np

from vt_dynamics import contract
from vt_dynamics.engine.force_model import output_state_space
from vt_dynamics.model.assembly import dof_names
from vt_dynamics.model.carbody_response import carbody_displacement_map, CARBODY_POINTS
from vt_dynamics.model.state_space import StateSpace

#: Every sensor the estimator knows, in the order of its measurement vector.
AXLE_BOX_SENSORS = tuple(f'axle_box_{axle}' for axle in (1, 2, 3, 4))
BOGIE_SENSORS = ('bogie_1', 'bogie_2')
CARBODY_SENSORS = tuple(f'carbody_{point}' for point in CARBODY_POINTS)
ALL_SENSORS = AXLE_BOX_SENSORS + BOGIE_SENSORS + CARBODY_SENSORS
if ALL_SENSORS != contract.SENSOR_NAMES:
    raise ImportError('the sensor names differ from vt_dynamics.contract.SENSOR_NAMES')
#: Named subsets for the validation and the command line.
SENSOR_SUBSETS = {
    'all': ALL_SENSORS,
    'axle_boxes': AXLE_BOX_SENSORS,
    'bogies': BOGIE_SENSORS,
    'carbody': CARBODY_SENSORS,
    'bogies_carbody': BOGIE_SENSORS + CARBODY_SENSORS,
}


def sensor_subset(spec):
    """
    Return the sensors of a comma-separated list of subset names and sensor names.

    Raises
    ------
    ValueError
        For an unknown name or an empty or repeated selection.

    """
    parts = spec.split(',') if isinstance(spec, str) else list(spec)
    names = ()
    for part in (part.strip() for part in parts if part.strip()):
        names += SENSOR_SUBSETS.get(part, (part,))
    unknown = [name for name in names if name not in ALL_SENSORS]
    if unknown or not names or len(set(names)) != len(names):
        raise ValueError(f'sensors {spec!r}: expected one of {sorted(SENSOR_SUBSETS)} or a '
                         f'comma-separated list of distinct names from {ALL_SENSORS}')
    return tuple(name for name in ALL_SENSORS if name in names)


def sensor_displacement_map(params, sensors=ALL_SENSORS):
    """Return S (n_sensors, n_dof): each sensor point's displacement [m, positive down]."""
    names = dof_names(params.carbody_bending_modes)
    index = {name: i for i, name in enumerate(names)}
    carbody = carbody_displacement_map(params, CARBODY_POINTS)
    rows = []
    for sensor in sensor_subset(sensors):
        row = np.zeros(len(names))
        if sensor.startswith('axle_box_'):
            row[index['wheelset_' + sensor[-1]]] = 1.0
        elif sensor.startswith('bogie_'):
            row[index[sensor + '_bounce']] = 1.0
        else:
            row = carbody[CARBODY_SENSORS.index(sensor)].copy()
        rows.append(row)
    return np.array(rows)


def sensor_state_space(params, sensors=ALL_SENSORS):
    """
    Continuous state space with the four force rows, then one acceleration row per sensor.

    The same A, B as the forward engine (:func:`.force_model.output_state_space`); the
    acceleration rows are positive up [m/s^2]; the input is eta [m, positive down].

    Returns
    -------
    StateSpace

    """
    forward = output_state_space(params)
    n = forward.n_states // 2
    up = -sensor_displacement_map(params, sensors)
    return StateSpace(forward.a, forward.b, np.vstack([forward.c[:4], up @ forward.a[n:]]),
                      np.vstack([forward.d[:4], up @ forward.b[n:]]))
