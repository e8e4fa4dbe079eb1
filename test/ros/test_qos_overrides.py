"""
ROS conventions for QoS: the standard overrides and the one lossless parameters file.

The ``qos_overrides.<topic>.<entity>.<policy>`` parameters, and ``config/lossless.yaml``
(keyed ``/**``) for the whole lossless chain.

Checked where it counts: in the QoS the ROS graph reports for the running node's endpoints.
"""

from pathlib import Path

from rclpy.qos import ReliabilityPolicy
from std_msgs.msg import Float64MultiArray

from vt_dynamics import contract
from vt_dynamics.analysis.measure import latest_state
from vt_dynamics.ros.launch_plan import config_file, LOSSLESS_PARAMS

FORCE_1, FORCE_2 = contract.BAG_FORCE_TOPICS[:2]
INPUT = contract.BAG_IRREGULARITY_TOPIC
CONFIG_DIR = Path(__file__).resolve().parents[2] / 'config'


def _reliability(ros_probe, topic, kind, node_name):
    """Return the reliability the ROS graph reports (discovery carries it, not the history)."""
    def infos():
        found = (ros_probe.node.get_publishers_info_by_topic(topic) if kind == 'pub'
                 else ros_probe.node.get_subscriptions_info_by_topic(topic))
        return {info.node_name: info.qos_profile.reliability for info in found}
    assert ros_probe.wait_until(lambda: node_name in infos(), timeout_s=20), (topic, infos())
    return infos()[node_name]


def _node_state(ros_probe):
    state = ros_probe.collect(contract.state_topic(contract.DYNAMICS_NODE_NAME),
                              Float64MultiArray, 10)
    assert ros_probe.wait_until(lambda: latest_state(state.messages()), timeout_s=20)
    return latest_state(state.messages())


def test_a_standard_override_sets_one_stream(start_node, ros_probe):
    node = start_node('dynamics_node', params={
        f'qos_overrides.{FORCE_1}.publisher.reliability': 'best_effort',
        f'qos_overrides.{INPUT}.subscription.history': 'keep_all',
        'diagnostics_period_s': 0.2})
    node.wait_for_log(contract.READY_LOG, timeout_s=60)
    assert _reliability(ros_probe, FORCE_1, 'pub', 'dynamics_node') \
        == ReliabilityPolicy.BEST_EFFORT
    assert _reliability(ros_probe, FORCE_2, 'pub', 'dynamics_node') == ReliabilityPolicy.RELIABLE
    # The history is not in the graph (DDS discovery does not carry it): the node says it.
    state = _node_state(ros_probe)
    assert state['input_keep_all'] == 1 and state['output_keep_all'] == 0, state


def test_an_invalid_override_is_refused_in_one_line(start_node):
    node = start_node('dynamics_node', params={
        f'qos_overrides.{INPUT}.subscription.history': 'keep_all',
        f'qos_overrides.{INPUT}.subscription.reliability': 'best_effort'})
    assert node.wait(timeout_s=60) == 1
    errors = [line for line in node.log_text().splitlines() if line.startswith('error: ')]
    assert len(errors) == 1 and 'keep_all' in errors[0] and INPUT in errors[0], errors


def test_the_lossless_file_makes_every_stream_keep_all(start_node, ros_probe):
    lossless = config_file(LOSSLESS_PARAMS)
    assert lossless.name == LOSSLESS_PARAMS and lossless.is_file()
    node = start_node('dynamics_node', params_file=lossless,
                      params={'diagnostics_period_s': 0.2})
    monitor = start_node('force_monitor', params_file=lossless)
    source = start_node('irregularity_source', params_file=lossless,
                        params={'wait_for_subscribers': 5})
    for process in (node, monitor):
        process.wait_for_log(contract.READY_LOG, timeout_s=60)
    # (The source waits for 5 readers before it starts: it only has to exist.)
    source.wait_for_log('waiting for', timeout_s=60)
    state = _node_state(ros_probe)
    assert state['input_keep_all'] == 1 and state['output_keep_all'] == 1, state
    # Keep-all needs reliable: every endpoint of the chain is.
    assert _reliability(ros_probe, INPUT, 'pub', 'irregularity_source') \
        == ReliabilityPolicy.RELIABLE
    assert _reliability(ros_probe, contract.BAG_BATCH_TOPIC, 'sub', 'force_monitor') \
        == ReliabilityPolicy.RELIABLE
    # The same file the README's launch argument loads.
    assert (CONFIG_DIR / LOSSLESS_PARAMS).read_text() == lossless.read_text()
