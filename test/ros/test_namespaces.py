"""
Vehicles side by side: two complete chains in two namespaces, and the launch plan.

The chains are started from :func:`vt_dynamics.ros.launch_plan.chain_plan`, the plan the
launch file
uses, with the package's config files and one parameter file per vehicle keyed ``/**/<node>``.
"""

import math
from pathlib import Path
import time

from diagnostic_msgs.msg import DiagnosticArray
import pytest

from vt_dynamics import contract
from vt_dynamics.model.frequency import sigma_q
from vt_dynamics.model.parameters import VehicleTrackParameters
from vt_dynamics.ros.domain import MATCH_SETTLE_S
from vt_dynamics.ros.launch_plan import chain_plan
import yaml

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / 'config'
LAUNCH_FILE = ROOT / 'launch' / 'vt_dynamics.launch.py'
#: Two vehicles at different speeds [m/s].
SPEEDS_MPS = {'/train_1': 200.0 / 3.6, '/train_2': 300.0 / 3.6}
LENGTH_M = 200.0


def _statuses(diagnostics):
    latest = {}
    for array in diagnostics.messages():
        for status in array.status:
            latest[status.name] = {pair.key: pair.value for pair in status.values}
    return latest


def test_two_vehicles_in_two_namespaces(start_node, ros_probe, tmp_path):
    diagnostics = ros_probe.collect(contract.DIAGNOSTICS_TOPIC, DiagnosticArray, 200)
    sources, plans = {}, {}
    for index, (namespace, speed_mps) in enumerate(SPEEDS_MPS.items()):
        vehicle_file = tmp_path / f'{namespace.strip("/")}.yaml'
        # Lossless end to end (keep_all: a slow reader holds its writer back), so the counts
        # compared below are exact on a busy machine too.
        vehicle_file.write_text(yaml.safe_dump({
            '/**/irregularity_source': {'ros__parameters': {
                'speed_mps': speed_mps, 'length_m': LENGTH_M, 'seed': index,
                'time_scale': 2.0, 'wait_for_subscribers': 1, 'output_history': 'keep_all'}},
            '/**/dynamics_node': {'ros__parameters': {
                'input_history': 'keep_all', 'output_history': 'keep_all'}},
            '/**/force_monitor': {'ros__parameters': {
                'window_s': 2.0, 'input_history': 'keep_all'}}}))
        plans[namespace] = chain_plan(namespace, params_files=[vehicle_file],
                                      config_dir=CONFIG)
    # Monitor and node first; the source once the monitor's batch subscription sees the
    # node's writer, so the monitor has every force from the first one.
    for plan in plans.values():
        for node in plan[:0:-1]:
            start_node(node.executable, node.ros_arguments())
    # Matched in DDS, as the monitor itself reports it (a graph entry is not yet a match: a
    # keep_all writer holds samples only for readers it has matched).

    def monitors_matched():
        latest = _statuses(diagnostics)
        return all(latest.get(f'{namespace[1:]}/force_monitor: stream', {}).get(
            contract.MATCHED_TOPICS) == '1' for namespace in plans)
    assert ros_probe.wait_until(monitors_matched, timeout_s=30), _statuses(diagnostics)
    time.sleep(MATCH_SETTLE_S)
    for namespace, plan in plans.items():
        sources[namespace] = start_node(plan[0].executable, plan[0].ros_arguments())
    for source in sources.values():
        source.wait_for_log('end of profile', timeout_s=60)

    samples = int(LENGTH_M / 0.25)

    def settled():
        latest = _statuses(diagnostics)
        for namespace in SPEEDS_MPS:
            node = latest.get(f'{namespace[1:]}/dynamics_node{contract.NODE_STATUS_SUFFIX}')
            stream = latest.get(f'{namespace[1:]}/force_monitor: stream')
            axle = latest.get(f'{namespace[1:]}/force_monitor: axle 1')
            if not (node and stream and axle) or node[contract.ACCEPTED] != str(samples) \
                    or int(stream[contract.RECEIVED]) != 4 * int(node['published_steps']) \
                    or not math.isfinite(float(axle[contract.PREDICTED_SIGMA])):
                return False
        return True
    keys = (contract.ACCEPTED, 'published_steps', contract.RECEIVED, contract.PREDICTED_SIGMA,
            'input_reliability', contract.MATCHED_TOPICS)
    assert ros_probe.wait_until(settled, timeout_s=60), '\n'.join(
        f'{name}: { {key: values[key] for key in keys if key in values} }'
        for name, values in sorted(_statuses(diagnostics).items())
        if name.endswith(('input stream', 'stream', 'axle 1')))

    latest = _statuses(diagnostics)
    params = VehicleTrackParameters()
    for namespace, speed_mps in SPEEDS_MPS.items():
        prefix = namespace[1:]
        stream = latest[f'{prefix}/force_monitor: stream']
        # Each monitor reads its own vehicle: its own batch topic, one matched writer, its
        # own node's speed (its namespace's vehicle/speed topic).
        assert stream['input_topics'] == contract.absolute(contract.BATCH_TOPIC, namespace)
        assert stream[contract.MATCHED_TOPICS] == '1'
        assert float(stream['speed_mps']) == pytest.approx(speed_mps, rel=1e-6)
        assert stream['speed_source'] == \
            f'{contract.absolute(contract.SPEED_TOPIC, namespace)} topic'
        # The monitor's config file applied in the namespace (its window_s is 2 s here).
        expected = sigma_q(params, float(stream['speed_mps']), track='low')
        for axle in contract.AXLES:
            values = latest[f'{prefix}/force_monitor: axle {axle}']
            assert float(values[contract.PREDICTED_SIGMA]) == pytest.approx(
                expected[axle - 1], rel=1e-9)
    assert not ros_probe.node.get_publishers_info_by_topic(
        contract.absolute(contract.BATCH_TOPIC))
