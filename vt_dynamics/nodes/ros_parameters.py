"""
Mapping between :class:`VehicleTrackParameters` and ROS parameters (with descriptors).

Every Table 1 field becomes a read-only ROS parameter of the same name, except the two damping
coefficients, which are replaced by the dynamic damping ratios (35) ``primary_damping_ratio``
and ``secondary_damping_ratio``: the paper's sweeps vary the ratios with the stiffness fixed,
and a live change of a ratio rebuilds the model without a jump in the forces. Descriptions
name the paper symbol and the SI unit; finite ranges of the field metadata become
``FloatingPointRange``/``IntegerRange`` (rclpy enforces those, and treats range ends as
inclusive, so exclusive lower bounds are checked by :meth:`VehicleTrackParameters.from_dict`,
whose :class:`ParameterError` text is the rejection reason). Used by the dynamics node and the
force monitor.
"""

import math

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rcl_interfaces.msg import ParameterType

from vt_dynamics.model.parameters import DAMPING_RATIO_KEYS, field_metadata, field_names
from vt_dynamics.model.parameters import ParameterError, VehicleTrackParameters

#: Default damping ratios (35) of the paper (Table 1 coefficients give 0.22 and 0.12).
# Exactly Table 1's coefficients (52.21 kNs/m and 68.88 kNs/m), i.e. the paper's 0.22 and 0.12:
# the node without a parameters file then equals VehicleTrackParameters() and the offline tools.
DEFAULT_DAMPING_RATIOS = {
    'primary_damping_ratio': VehicleTrackParameters().primary_damping_ratio,
    'secondary_damping_ratio': VehicleTrackParameters().secondary_damping_ratio,
}
#: Symbols and descriptions of the ratio parameters.
_RATIO_TEXT = {
    'primary_damping_ratio': (
        'zeta_b', 'primary damping ratio (35), 4c_zb / (2 sqrt(4k_zb m_b)); '
        'sets primary_damping_bogie_ns_per_m with the stiffness kept'),
    'secondary_damping_ratio': (
        'zeta_c', 'secondary damping ratio (35), 4c_zc / (2 sqrt(4k_zc m_c)); '
        'sets secondary_damping_vehicle_ns_per_m with the stiffness kept'),
}
#: Valid ratio interval, as checked by the parameter set (open at both ends).
RATIO_RANGE_TEXT = '(0, 5)'


def vehicle_parameter_names():
    """Names of the ROS parameters that make up the model, in declaration order."""
    coefficients = set(DAMPING_RATIO_KEYS.values())
    return [name for name in field_names() if name not in coefficients] + list(
        DAMPING_RATIO_KEYS)


def _range_text(meta):
    low = '[' if meta['minimum_inclusive'] else '('
    high = 'inf)' if math.isinf(meta['maximum']) else f'{meta["maximum"]!r}]'
    return f'{low}{meta["minimum"]!r}, {high}'


def field_descriptor(name, read_only=True):
    """
    Return the ParameterDescriptor of one Table 1 field: symbol, SI unit, range, read-only.

    Parameters
    ----------
    name : str
        A :class:`VehicleTrackParameters` field name.
    read_only : bool
        Whether the parameter can only be set at start-up.

    """
    meta = field_metadata(name)
    integer = meta['integer']
    descriptor = ParameterDescriptor(
        name=name,
        type=ParameterType.PARAMETER_INTEGER if integer else ParameterType.PARAMETER_DOUBLE,
        description=f'{meta["symbol"]} [{meta["unit"]}]: {meta["description"]} (Table 1)',
        additional_constraints=f'range {_range_text(meta)} [{meta["unit"]}]',
        read_only=read_only)
    low, high = meta['minimum'], meta['maximum']
    if math.isfinite(low) and math.isfinite(high):
        if integer:
            descriptor.integer_range = [IntegerRange(
                from_value=int(low), to_value=int(high), step=1)]
        else:
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(low), to_value=float(high), step=0.0)]
    return descriptor


def ratio_descriptor(name, read_only=False):
    """Return the descriptor of a damping ratio (35); dynamic by default, model-validated."""
    symbol, text = _RATIO_TEXT[name]
    return ParameterDescriptor(
        name=name, type=ParameterType.PARAMETER_DOUBLE,
        description=f'{symbol} [1]: {text}',
        additional_constraints=f'range {RATIO_RANGE_TEXT} [1]', read_only=read_only)


def declare_vehicle_parameters(node, dynamic_ratios=True):
    """
    Declare the model's ROS parameters on ``node`` and return the validated parameter set.

    Parameters
    ----------
    node : rclpy.node.Node
        The node; overrides (``-p``, ``--params-file``) are taken into account.
    dynamic_ratios : bool
        Whether the two damping ratios may be changed while running.

    Returns
    -------
    VehicleTrackParameters

    Raises
    ------
    ParameterError
        If the values form no valid parameter set (the message names field, value and range).

    """
    coefficients = set(DAMPING_RATIO_KEYS.values())
    for name in field_names():
        if name in coefficients:
            continue
        default = field_metadata(name)['default']
        node.declare_parameter(name, default, field_descriptor(name))
    for name, default in DEFAULT_DAMPING_RATIOS.items():
        node.declare_parameter(name, default, ratio_descriptor(name, not dynamic_ratios))
    return vehicle_parameters_from_node(node)


def vehicle_parameters_from_node(node, changes=()):
    """
    Build the parameter set from the node's current values with some parameters changed.

    Returns the :class:`VehicleTrackParameters`, or raises :class:`ParameterError` for an
    invalid combination, as :func:`declare_vehicle_parameters`.

    Parameters
    ----------
    node : rclpy.node.Node
        A node on which :func:`declare_vehicle_parameters` was called.
    changes : iterable of rclpy.parameter.Parameter
        New values (e.g. those of an on-set-parameters callback); others are ignored.

    """
    names = vehicle_parameter_names()
    values = {name: node.get_parameter(name).value for name in names}
    for parameter in changes:
        if parameter.name in values:
            values[parameter.name] = parameter.value
    return VehicleTrackParameters.from_dict(values, source='ROS parameters')


def touches_vehicle_parameters(parameters):
    """Tell whether any of ``parameters`` (rclpy Parameters) belongs to the model."""
    names = set(vehicle_parameter_names())
    return any(parameter.name in names for parameter in parameters)


__all__ = ['DEFAULT_DAMPING_RATIOS', 'declare_vehicle_parameters', 'field_descriptor',
           'ParameterError', 'ratio_descriptor', 'touches_vehicle_parameters',
           'vehicle_parameter_names', 'vehicle_parameters_from_node']
