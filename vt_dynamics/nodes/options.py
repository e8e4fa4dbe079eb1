"""
Node options: one type, declared the same way by every node.

An :class:`Option` is a ROS parameter of a node that is not a vehicle-track parameter (those
are declared from Table 1 by :mod:`vt_dynamics.nodes.ros_parameters`): its default, what it
does, its SI unit, its accepted range and whether it can change while the node runs.

Every node module holds its options in one table ``OPTIONS`` (name -> Option), declares it
with :func:`declare_options` and reads a value with :meth:`OptionReader.option`, which applies
the option's range check: the closed ``value_range`` is the parameter server's (refused when
set), ``check`` what a ROS range cannot state (an open bound, finiteness), refused when the
node reads the value while building (a managed node: its configure transition fails).
"""

from dataclasses import dataclass

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterUninitializedException

from vt_dynamics.checks import require_finite, require_int, require_positive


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
    check : str or None
        The check :meth:`checked` applies when the node reads the value: ``'positive'`` (a
        finite number > 0), ``'finite'`` (a finite number), ``'count'`` (an integer >= 0),
        or None.

    """

    default: object
    description: str
    unit: str = ''
    value_range: tuple = None
    read_only: bool = True
    check: str = None

    def checked(self, name, value):
        """Return ``value`` if it passes :attr:`check`, else raise ValueError naming ``name``."""
        if self.check is None:
            return value
        CHECKS[self.check](name, value, self.unit)
        return value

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


#: The checks an Option can name, each ``check(name, value, unit)`` raising ValueError.
CHECKS = {
    'positive': require_positive,
    'finite': require_finite,
    'count': lambda name, value, unit: require_int(name, value, 0),
}


def declare_options(node, options):
    """Declare every option of ``options`` (name -> :class:`Option`) on ``node``."""
    declared = node.__dict__.setdefault('_declared_options', {})
    for name, option in options.items():
        node.declare_parameter(name, option.default, option.descriptor(name))
        declared[name] = option


class OptionReader:
    """The one way a node reads its options: ``self.option(name)`` (a mixin of rclpy nodes)."""

    def option(self, name):
        """
        Return the value of option ``name``, checked by its :class:`Option`.

        None for an option declared by type and not set (no default).

        Raises
        ------
        ValueError
            The value fails the option's check (the message names the option).

        """
        try:
            value = self.get_parameter(name).value
        except ParameterUninitializedException:
            return None
        option = self.__dict__.get('_declared_options', {}).get(name)
        return value if option is None else option.checked(name, value)

    def check_options(self):
        """Read every declared option that has a check (first thing a node's build does)."""
        for name, option in self.__dict__.get('_declared_options', {}).items():
            if option.check is not None:
                self.option(name)
