"""
Node options: one type, declared the same way by every node.

An :class:`Option` is a ROS parameter of a node that is not a vehicle-track parameter (those
are declared from Table 1 by :mod:`vt_dynamics.nodes.ros_parameters`): its default, what it
does, its SI unit, its accepted range and whether it can change while the node runs.
"""

from dataclasses import dataclass

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor


@dataclass(frozen=True)
class Option:
    """
    One node option.

    Attributes
    ----------
    default : object
        Default value (its type is the parameter's type), or a ``rclpy.Parameter.Type`` for
        an option declared without a default.
    description : str
        What it does, as ``ros2 param describe`` shows it.
    unit : str
        SI unit (``'s'``, ``'Hz'``, ``'m/s'``, ``'N'``; ``''`` for a text or a pure number).
    value_range : tuple or None
        Inclusive (low, high) the parameter server enforces, or None.
    read_only : bool
        Fixed at start (True) or changeable on the running node (False).

    """

    default: object
    description: str
    unit: str = ''
    value_range: tuple = None
    read_only: bool = True

    def descriptor(self, name):
        """Return the ``ParameterDescriptor`` of this option under ``name``."""
        description = self.description
        if self.unit and f'[{self.unit}]' not in description:
            description = f'{description} [{self.unit}]'
        descriptor = ParameterDescriptor(
            name=name, description=description, read_only=self.read_only,
            additional_constraints=f'unit: {self.unit}' if self.unit else '')
        if self.value_range is not None:
            low, high = self.value_range
            if isinstance(self.default, int) and not isinstance(self.default, bool):
                descriptor.integer_range = [IntegerRange(from_value=low, to_value=high,
                                                         step=1)]
            else:
                descriptor.floating_point_range = [FloatingPointRange(
                    from_value=float(low), to_value=float(high), step=0.0)]
        return descriptor


def declare_options(node, options):
    """Declare every option of ``options`` (name -> :class:`Option`) on ``node``."""
    for name, option in options.items():
        node.declare_parameter(name, option.default, option.descriptor(name))
