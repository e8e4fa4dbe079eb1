"""
Managed (lifecycle) variants of the dynamics node and the force monitor.

HIL orchestrators and launch systems that drive nodes through the ROS 2 lifecycle
(``ros2 lifecycle set /dynamics_node configure``, ``launch_ros`` ``LifecycleNode``) get the
same nodes with the standard transitions (``rclpy.lifecycle``):

- *configure*: build the model, the streams and the topics from the parameters (an invalid
  parameter fails the transition with its reason in the log; the node stays unconfigured);
- *activate*: take input and publish outputs;
- *deactivate*: stop taking input (it waits in the readers' history, whose overflow is counted
  as ``input_lost`` on activation) and publishing data; statuses continue;
- *cleanup*: destroy what configure built (back to unconfigured; parameters kept);
- *shutdown*: as cleanup, from any state.

Run them as ``managed_dynamics_node`` and ``managed_force_monitor``.
"""

import sys

from rclpy.exceptions import ParameterException
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.qos_overriding_options import InvalidQosOverridesError

from vt_dynamics.model.parameters import ParameterError
from vt_dynamics.nodes.dynamics_node import DynamicsNode
from vt_dynamics.nodes.force_monitor import ForceMonitor
from vt_dynamics.nodes.runner import run_node

#: What a bad parameter raises while building: a failed transition, not a crash.
_BUILD_ERRORS = (ValueError, ParameterError, ParameterException, InvalidQosOverridesError)
#: rclpy's entity kinds and how each is destroyed.
_ENTITY_KINDS = (('publishers', 'destroy_publisher'), ('subscriptions', 'destroy_subscription'),
                 ('services', 'destroy_service'), ('clients', 'destroy_client'),
                 ('timers', 'destroy_timer'))


class ManagedMixin:
    """The lifecycle transitions over a node class with ``build()`` and ``destroy_streams()``."""

    build_at_init = False

    def _entities(self):
        return {kind: list(getattr(self, kind)) for kind, _ in _ENTITY_KINDS}

    def on_configure(self, state):
        """Build from the parameters; FAILURE (with the reason logged) if one is invalid."""
        before = self._entities()
        callbacks_before = list(self._on_set_parameters_callbacks)
        try:
            self.build()
        except _BUILD_ERRORS as exc:
            self._built_entities = self._created_since(before, callbacks_before)
            self._destroy_built()
            self.get_logger().error(f'configure failed: {exc}')
            return TransitionCallbackReturn.FAILURE
        self._built_entities = self._created_since(before, callbacks_before)
        return TransitionCallbackReturn.SUCCESS

    def _created_since(self, before, callbacks_before):
        after = self._entities()
        created = {kind: [entity for entity in after[kind] if entity not in before[kind]]
                   for kind, _ in _ENTITY_KINDS}
        created['parameter_callbacks'] = [
            callback for callback in self._on_set_parameters_callbacks
            if callback not in callbacks_before]
        return created

    def on_activate(self, state):
        """Start taking input and publishing."""
        self.active = True
        return super().on_activate(state)

    def on_deactivate(self, state):
        """Stop taking input and publishing data."""
        self.active = False
        return super().on_deactivate(state)

    def on_cleanup(self, state):
        """Destroy what configure built."""
        self._destroy_built()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state):
        """Stop and destroy what configure built, from any state."""
        self.active = False
        self._destroy_built()
        return TransitionCallbackReturn.SUCCESS

    def _destroy_built(self):
        self.active = False
        self.destroy_streams()
        built = getattr(self, '_built_entities', None) or {}
        for kind, destroy in _ENTITY_KINDS:
            for entity in built.get(kind, ()):
                getattr(self, destroy)(entity)
        for callback in built.get('parameter_callbacks', ()):
            self.remove_on_set_parameters_callback(callback)
        self._built_entities = None


class ManagedDynamicsNode(ManagedMixin, DynamicsNode, LifecycleNode):
    """The dynamics node with the lifecycle: configure builds, activate publishes."""


class ManagedForceMonitor(ManagedMixin, ForceMonitor, LifecycleNode):
    """The force monitor with the lifecycle: configure builds, activate publishes."""


def main_dynamics(args=None):
    """Run the managed dynamics node until Ctrl-C (unconfigured at start)."""
    return run_node(ManagedDynamicsNode, args)


def main_monitor(args=None):
    """Run the managed force monitor until Ctrl-C (unconfigured at start)."""
    return run_node(ManagedForceMonitor, args)


if __name__ == '__main__':
    sys.exit(main_dynamics())
