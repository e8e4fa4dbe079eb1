"""
The managed (lifecycle) nodes, driven through the standard lifecycle services.

As an HIL orchestrator drives them: configure builds, activate publishes, deactivate stops,
cleanup destroys, and the same node configures again.
"""

from geometry_msgs.msg import PointStamped, WrenchStamped
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
import pytest

from vt_dynamics import contract

NS = 1_000_000_000
SPEED_MPS = 250.0 / 3.6


def _state(ros_probe, node):
    return ros_probe.call_service(f'/{node}/get_state', GetState, GetState.Request(),
                                  timeout_s=20).current_state.id


def _change(ros_probe, node, transition):
    request = ChangeState.Request(transition=Transition(id=transition))
    return ros_probe.call_service(f'/{node}/change_state', ChangeState, request,
                                  timeout_s=30).success


def _feed(publisher, start, count):
    message = PointStamped()
    message.header.frame_id = contract.TRACK_FRAME
    for index in range(start, start + count):
        stamp_ns = 10 * NS + index * NS // 1000
        message.header.stamp.sec, message.header.stamp.nanosec = divmod(stamp_ns, NS)
        message.point.x = index * SPEED_MPS / 1000.0
        publisher.publish(message)


def test_the_managed_dynamics_node_through_its_transitions(start_node, ros_probe):
    node = start_node('managed_dynamics_node')
    name = contract.DYNAMICS_NODE_NAME
    assert ros_probe.wait_until(lambda: ros_probe.node.count_publishers(
        f'/{name}/transition_event') >= 1, timeout_s=30)
    assert _state(ros_probe, name) == State.PRIMARY_STATE_UNCONFIGURED
    # Unconfigured: no data topics yet.
    assert ros_probe.node.count_publishers(contract.BAG_FORCE_TOPICS[0]) == 0

    assert _change(ros_probe, name, Transition.TRANSITION_CONFIGURE)
    assert _state(ros_probe, name) == State.PRIMARY_STATE_INACTIVE
    forces = ros_probe.collect(contract.BAG_FORCE_TOPICS[0], WrenchStamped, 10000)
    source = ros_probe.publisher(contract.BAG_IRREGULARITY_TOPIC, PointStamped, 10000)
    assert ros_probe.wait_for_matched(source, 1, timeout_s=20)
    assert ros_probe.wait_until(lambda: forces.subscription.get_publisher_count() >= 1,
                                timeout_s=20)
    _feed(source, 0, 200)
    # Inactive: nothing is taken or published.
    assert not forces.wait_for(1, timeout_s=2.0)

    assert _change(ros_probe, name, Transition.TRANSITION_ACTIVATE)
    assert _state(ros_probe, name) == State.PRIMARY_STATE_ACTIVE
    # Active: the samples that waited in the reader, then new ones, are processed.
    _feed(source, 200, 400)
    assert forces.wait_for(100, timeout_s=30), len(forces.messages())

    assert _change(ros_probe, name, Transition.TRANSITION_DEACTIVATE)
    assert _state(ros_probe, name) == State.PRIMARY_STATE_INACTIVE
    assert _change(ros_probe, name, Transition.TRANSITION_CLEANUP)
    assert _state(ros_probe, name) == State.PRIMARY_STATE_UNCONFIGURED
    assert ros_probe.wait_until(lambda: ros_probe.node.count_publishers(
        contract.BAG_FORCE_TOPICS[0]) == 0, timeout_s=20)
    # The same process configures again (parameters kept), then shuts down cleanly.
    assert _change(ros_probe, name, Transition.TRANSITION_CONFIGURE)
    assert _state(ros_probe, name) == State.PRIMARY_STATE_INACTIVE
    assert _change(ros_probe, name, Transition.TRANSITION_INACTIVE_SHUTDOWN)
    assert _state(ros_probe, name) == State.PRIMARY_STATE_FINALIZED
    assert node.is_running()


def test_an_invalid_parameter_fails_configure_and_the_node_stays(start_node, ros_probe):
    node = start_node('managed_force_monitor', params={'publish_hz': -1.0})
    name = contract.MONITOR_NODE_NAME
    assert ros_probe.wait_until(lambda: ros_probe.node.count_publishers(
        f'/{name}/transition_event') >= 1, timeout_s=30)
    assert not _change(ros_probe, name, Transition.TRANSITION_CONFIGURE)
    assert _state(ros_probe, name) == State.PRIMARY_STATE_UNCONFIGURED
    assert node.is_running()
    assert 'configure failed: publish_hz' in node.log_text()


@pytest.mark.parametrize('executable', ['managed_force_monitor'])
def test_the_managed_monitor_activates(start_node, ros_probe, executable):
    start_node(executable)
    name = contract.MONITOR_NODE_NAME
    assert ros_probe.wait_until(lambda: ros_probe.node.count_publishers(
        f'/{name}/transition_event') >= 1, timeout_s=30)
    for transition in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE):
        assert _change(ros_probe, name, transition)
    assert _state(ros_probe, name) == State.PRIMARY_STATE_ACTIVE
    assert ros_probe.wait_until(lambda: ros_probe.node.count_subscribers(
        contract.BAG_BATCH_TOPIC) >= 1, timeout_s=20)
