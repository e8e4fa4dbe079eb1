"""
Recorded bags end to end: source -> record -> replay -> dynamics node, and process, agree.

Every part is a separate process over DDS (or, for ``process``, no DDS at all): the source node,
the dynamics node, two recorders (mcap and sqlite3), then ``vt-dynamics replay`` into a fresh
dynamics node. The live forces, as recorded, are the reference. The dynamics nodes publish every
10th step (``publish_decimation``) so that a Python recorder takes the force topics without loss
at twice real time; ``process`` computes every step and is compared on the published ones.
The carbody accelerations are recorded too: decimated the same way, on the same stamps.
"""

from pathlib import Path

import numpy as np

from vt_dynamics import contract
from vt_dynamics.analysis.measure import latest_status_values
from vt_dynamics.io.bags import read_accelerations, read_forces, read_irregularity
from vt_dynamics.testing.probe import reliable_qos


VEHICLE = Path(__file__).resolve().parents[2] / 'config' / 'vehicle.yaml'
FORCE_TOPICS = [f'/wheel_force/axle_{axle}' for axle in range(1, 5)]
DECIMATION = 10
SOURCE = {'track': 'low', 'seed': 11, 'spacing_m': 0.25, 'length_m': 500.0,
          'speed_mps': 250.0 / 3.6, 'stamp_origin_s': 50.0, 'time_scale': 2.0,
          'exit_when_done': True}


def node_value(diagnostics, key):
    """Return the latest integer ``key`` of the dynamics node's status, -1 before one."""
    values = latest_status_values(diagnostics.messages(), 'dynamics_node: input stream')
    return -1 if values is None else int(values[key])


def record(start_node, path, storage):
    return start_node('vt-dynamics', ['record', str(path), '--storage', storage, '--topics',
                                      '/track/irregularity', '/wheel_force',
                                      *contract.BAG_ACCELERATION_TOPICS])


def test_record_replay_and_process_reproduce_the_live_forces(start_node, ros_probe, tmp_path):
    live_node = start_node('dynamics_node', params={'publish_decimation': DECIMATION},
                           params_file=VEHICLE)
    bags = {storage: tmp_path / f'live_{storage}' for storage in ('mcap', 'sqlite3')}
    recorders = [record(start_node, path, storage) for storage, path in bags.items()]
    diagnostics = ros_probe.collect('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', 100)
    for topic in FORCE_TOPICS + list(contract.BAG_ACCELERATION_TOPICS):
        assert ros_probe.wait_for_subscribers(topic, 2, timeout_s=30), topic
    # Matched by the node's writers, not merely listed in the graph: else a recorder can miss
    # the first forces.
    assert ros_probe.wait_until(
        lambda: node_value(diagnostics, 'output_subscribers') >= 2
        and node_value(diagnostics, 'acceleration_subscribers') >= 2, timeout_s=30), \
        (node_value(diagnostics, 'output_subscribers'), node_value(diagnostics, 'outputs'))
    # A recorder subscribes once it sees a publisher (it records the offered QoS, as rosbag2
    # does), so the source waits for the node and both recorders before its first sample.
    source = start_node('irregularity_source', params=dict(SOURCE, wait_for_subscribers=3))
    assert source.wait(timeout_s=60) == 0, source.log_text()
    for recorder in recorders:
        assert recorder.stop(timeout_s=20) == 0, recorder.log_text()
    live_node.stop()

    live = {storage: read_forces(path) for storage, path in bags.items()}
    stamps, forces = live['mcap']
    assert np.array_equal(stamps, live['sqlite3'][0])
    assert np.array_equal(forces, live['sqlite3'][1])
    samples = read_irregularity(bags['mcap'])
    assert samples[0].size == 2000  # every input sample was recorded
    # Zero loss on the decimated grid, and forces of the physical size.
    steps = np.diff(stamps)
    assert np.all(steps == DECIMATION * 1_000_000)
    expected_outputs = int(np.ceil((samples[0][-4] - stamps[0]) / 1e6 / DECIMATION))
    assert abs(stamps.size - expected_outputs) <= 1
    assert 500.0 < np.sqrt(np.mean(forces[200:] ** 2)) < 5000.0

    # Replay the recorded input into a fresh node: the same forces.
    start_node('dynamics_node', params={'publish_decimation': DECIMATION}, params_file=VEHICLE)
    collectors = [ros_probe.collect(topic, 'geometry_msgs/msg/WrenchStamped', reliable_qos())
                  for topic in FORCE_TOPICS]
    for topic in FORCE_TOPICS:
        assert ros_probe.wait_for_publishers(topic, 1, timeout_s=30)
    replay = start_node('vt-dynamics', ['replay', str(bags['sqlite3']), '--topics',
                                        '/track/irregularity', '--rate', '2',
                                        '--wait-subscribers', '1'])
    assert replay.wait(timeout_s=60) == 0, replay.log_text()
    assert all(c.wait_for(stamps.size, timeout_s=30) for c in collectors)
    for column, collector in enumerate(collectors):
        replayed = np.array([m.wrench.force.z for m in collector.messages()])
        assert np.array_equal(collector.stamps_ns(), stamps)
        assert np.max(np.abs(replayed - forces[:, column])) <= 1e-9 * np.max(np.abs(forces))

    # And offline, with no DDS: the same forces at the published stamps.
    from vt_dynamics.cli.main import main
    assert main(['process', str(bags['mcap']), str(tmp_path / 'offline'), '--params',
                 str(VEHICLE)]) == 0
    offline_stamps, offline_forces = read_forces(tmp_path / 'offline')
    published = np.isin(offline_stamps, stamps)
    assert np.array_equal(offline_stamps[published], stamps)
    assert np.max(np.abs(offline_forces[published] - forces)) <= 1e-9 * np.max(np.abs(forces))
    # The accelerations the live node published: every 10th step too, equal to process.
    acceleration_stamps, accelerations = read_accelerations(bags['mcap'])
    assert np.array_equal(acceleration_stamps, stamps)
    _, offline_accelerations = read_accelerations(tmp_path / 'offline')
    assert np.max(np.abs(offline_accelerations[published] - accelerations)) <= 1e-9 * np.max(
        np.abs(accelerations))
