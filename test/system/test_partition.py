"""
A partition between two hosts: the link down for 5 s mid-run, then up again.

The kit's two-host setup (:class:`vt_dynamics.testing.netns.TwoHostNetwork`): the source and
a force monitor in namespace a, the dynamics node and ``record`` in namespace b; the source's
samples cross the link to the node, the node's forces cross it back to the monitor. While the
link is down the reliable writers keep their last 1,000 samples; 5 s of input (1,389 samples)
and of force batches overflow that, so both directions lose samples for good. Every consumer
must recover by itself, count exactly what it lost (DDS sequence numbers), and the node's
forces after the partition must equal those of a fresh engine started on the first sample it
received afterwards, bit for bit (what the node does after any input loss).
"""

import subprocess
import time

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from vt_dynamics import contract
from vt_dynamics.engine import StreamingEngine
from vt_dynamics.io.bags import read_raw_topic, typestore
from vt_dynamics.io.cdr import decode_force_batch
from vt_dynamics.model.parameters import VehicleTrackParameters
from vt_dynamics.model.profile_source import build_profile, build_schedule, relative_stamps_ns
from vt_dynamics.ros.domain import isolated_ros_env
from vt_dynamics.ros.processes import console_script, NodeProcess, ros_args
from vt_dynamics.testing.netns import namespace_support, TwoHostNetwork

SOURCE = {'track': 'low', 'seed': 22, 'spacing_m': 0.25, 'length_m': 1500.0,
          'speed_mps': 250.0 / 3.6, 'stamp_origin_s': 100.0, 'time_scale': 1.0,
          'wait_for_subscribers': 1}
PARTITION_S = 5.0
PERIOD_NS = 1_000_000
NODE_STATUS = 'dynamics_node' + contract.NODE_STATUS_SUFFIX


@pytest.fixture
def network():
    supported, reason = namespace_support()
    if not supported:
        pytest.skip(f'cannot create network namespaces: {reason}')
    net = TwoHostNetwork(subnet='10.222.22.0').create()
    yield net
    net.delete()


def expected_input():
    """Return (stamps_ns, chainage_m, z_up_m) exactly as the source publishes them."""
    chainage, z_up = build_profile(**{key: SOURCE[key] for key in
                                      ('track', 'seed', 'spacing_m', 'length_m')})
    schedule = build_schedule(SOURCE['speed_mps'], None, float(chainage[0]))
    stamps = int(SOURCE['stamp_origin_s'] * 1e9) + relative_stamps_ns(schedule, chainage)
    return stamps, chainage, z_up


def _fresh(samples, start, count):
    """Return (stamps, forces) of a fresh engine fed ``samples`` from index ``start``."""
    engine = StreamingEngine(VehicleTrackParameters())
    output = engine.push(*(column[start:start + count + 2000] for column in samples))
    return output.stamps_ns[:count], output.forces_n[:count]


def _set_link(network, up):
    for side in 'ab':
        namespace, device = network.namespaces[side], network.devices[side]
        subprocess.run([network.ip, '-n', namespace, 'link', 'set', device,
                        'up' if up else 'down'], check=True, timeout=10)
        if up:  # a link brought down loses its routes: the multicast one comes back by hand
            subprocess.run([network.ip, '-n', namespace, 'route', 'replace', '224.0.0.0/4',
                            'dev', device], check=True, timeout=10)


def test_partition_of_five_seconds(network, tmp_path):
    base = isolated_ros_env()
    env = {'a': network.ros_env(base, 'a'), 'b': network.ros_env(base, 'b')}
    started = []

    def start(side, name, arguments):
        node = NodeProcess(network.ip, network.command(side, arguments)[1:], env=env[side],
                           log_path=tmp_path / f'{name}.log')
        started.append(node)
        return node.start()

    bag = tmp_path / 'bag'
    try:
        node = start('b', 'dynamics_node', [console_script('dynamics_node'),
                                            *ros_args({'diagnostics_period_s': 0.5})])
        record = start('b', 'record', [console_script('vt-dynamics'), 'record', bag,
                                       '--topics', contract.BAG_BATCH_TOPIC, '/diagnostics'])
        monitor = start('a', 'force_monitor', [console_script('force_monitor'), *ros_args(
            {'diagnostics_period_s': 0.5, 'max_gap_s': 60.0})])
        for process in (node, monitor):
            process.wait_for_log('ready: ', timeout_s=60.0)
        record.wait_for_log(f'recording {contract.BAG_BATCH_TOPIC}', timeout_s=60.0)
        source = start('a', 'irregularity_source',
                       [console_script('irregularity_source'), *ros_args(SOURCE)])
        source.wait_for_log('publishing', timeout_s=60.0)
        time.sleep(6.0)
        _set_link(network, up=False)
        time.sleep(PARTITION_S)
        _set_link(network, up=True)
        source.wait_for_log('end of profile', timeout_s=60.0)
        time.sleep(8.0)  # retransmissions, and two more statuses of each node
        assert node.is_running() and monitor.is_running() and record.is_running()
        record.stop()
    finally:
        for process in started:
            process.stop()
    _check(bag)


def _latest(bag):
    """Return the newest values of every status recorded on /diagnostics, by name."""
    found = {}
    with AnyReader([bag], default_typestore=typestore()) as reader:
        connections = [c for c in reader.connections if c.topic == '/diagnostics']
        for connection, _, data in reader.messages(connections=connections):
            for status in reader.deserialize(data, connection.msgtype).status:
                found[status.name] = {pair.key: pair.value for pair in status.values}
    return found


def _check(bag):
    samples = expected_input()
    n_samples = samples[0].size
    statuses = _latest(bag)
    node = statuses[NODE_STATUS]
    axle = statuses.get('force_monitor: axle 1', {})
    stream = statuses.get('force_monitor: stream', {})
    print({key: node[key] for key in ('input_received', 'input_lost', 'input_loss_events',
                                      'input_missed_at_start', 'batch_messages')})
    print({key: stream.get(key) for key in ('input_messages', 'input_lost', 'input_writers')},
          axle.get(contract.INPUT_MISSED_AT_START))
    # The node: every sample either received or counted lost, none missed at its start.
    received, lost = int(node['input_received']), int(node['input_lost'])
    assert lost > 0, 'the partition lost nothing: it did not partition'
    assert received + lost == n_samples and node['input_missed_at_start'] == '0', node
    # The monitor, across the link the other way: taken + lost = what the node published.
    assert int(stream['input_messages']) + int(stream['input_lost']) == int(
        node['batch_messages']), (stream, node['batch_messages'])
    # The node's forces: from the start, and after the loss, a fresh engine's bit for bit.
    _, messages = read_raw_topic(bag, contract.BAG_BATCH_TOPIC, contract.BATCH_TYPE)
    decoded = [decode_force_batch(bytes(data)) for data in messages]
    stamps = np.array([s for d in decoded for s in d[0]], dtype=np.int64)
    forces = np.array([f for d in decoded for f in d[1]], dtype=float)
    breaks = np.flatnonzero(np.diff(stamps) != PERIOD_NS) + 1
    bounds = [0, *breaks.tolist(), stamps.size]
    assert len(bounds) - 1 == int(node['input_loss_events']) + 1, bounds
    for start, stop in zip(bounds[:-1], bounds[1:]):
        first_ns = int(stamps[start])
        candidates = np.flatnonzero((samples[0] <= first_ns)
                                    & ((first_ns - samples[0]) % PERIOD_NS == 0))
        matches = [c for c in candidates[::-1].tolist()[:50]
                   if _fresh(samples, c, 1)[0][:1].tolist() == [first_ns]]
        assert matches, f'segment from {first_ns} ns matches no fresh start'
        fresh_stamps, fresh_forces = _fresh(samples, matches[0], stop - start)
        np.testing.assert_array_equal(fresh_stamps, stamps[start:stop])
        assert np.array_equal(fresh_forces, forces[start:stop]), (start, stop)
