"""
Nothing lost, or exactly what was lost said: the bag chain replay -> dynamics_node -> record.

Flow-controlled (keep-all on every hop) the recorded forces equal ``vt-dynamics process`` of
the same bag bit for bit at any requested rate; timed with shallow queues at a rate the
machine cannot sustain, every component's loss count equals what is actually missing, and
the forces after each loss equal a fresh engine started on the first sample received.
"""

from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from vt_dynamics.engine import StreamingEngine
from vt_dynamics.io.bags import read_forces, read_irregularity
from vt_dynamics.model.parameters import VehicleTrackParameters
from vt_dynamics.testing.bag_chain import ChainSpec, FORCE_TOPICS, run_chain


VT_DYNAMICS = str(Path(sys.executable).parent / 'vt-dynamics')
PERIOD_NS = 1_000_000


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    """Make a 2 km ORE-low bag at 250 km/h and its offline forces (``vt-dynamics process``)."""
    folder = tmp_path_factory.mktemp('lossless')
    subprocess.run([VT_DYNAMICS, 'make-profile', str(folder / 'in'), '--length-km', '2',
                    '--stamp-origin-s', '1000'], check=True, capture_output=True)
    subprocess.run([VT_DYNAMICS, 'process', str(folder / 'in'), str(folder / 'reference')],
                   check=True, capture_output=True)
    return folder / 'in', folder / 'reference'


def test_flow_controlled_chain_is_lossless_and_bit_exact(ros_probe, ros_env, tmp_path, bags):
    in_bag, reference_bag = bags
    # 16x requested: more than the chain sustains with record running on 2 cores.
    run = run_chain(ros_probe, ros_env, ChainSpec(in_bag, tmp_path / 'out', tmp_path, rate=16.0,
                                                  flow_control=True))
    print(run.replay_log.splitlines()[-1])
    print(run.record_log.splitlines()[-1])
    n_samples = read_irregularity(in_bag)[0].size
    assert f'/track/irregularity: {n_samples}' in run.replay_log
    assert int(run.node_values['input_received']) == n_samples, run.node_values
    assert run.node_values['input_lost'] == 0, run.node_values
    assert run.node_values['accepted'] == n_samples, run.node_values
    assert run.record_lost == dict.fromkeys(FORCE_TOPICS, 0), run.record_log
    reference_stamps, reference_forces = read_forces(reference_bag)
    stamps, forces = read_forces(tmp_path / 'out')
    np.testing.assert_array_equal(stamps, reference_stamps)
    # Bit for bit: the same engine calls in the same order, so the same floating-point result.
    assert np.array_equal(forces, reference_forces)
    assert run.reached_rate > 1.0


def _segments(stamps_ns):
    """Split output stamps into runs on a contiguous 1 ms grid; (start, stop) indices."""
    breaks = np.flatnonzero(np.diff(stamps_ns) != PERIOD_NS) + 1
    bounds = np.concatenate([[0], breaks, [stamps_ns.size]])
    return list(zip(bounds[:-1].tolist(), bounds[1:].tolist()))


def _fresh_engine_forces(samples, start, count):
    """Return the forces of a fresh engine fed samples[start:] until ``count`` steps."""
    engine = StreamingEngine(VehicleTrackParameters())
    stamps, forces = [], []
    produced = 0
    for sample in zip(*(column[start:].tolist() for column in samples)):
        output = engine.push_sample(*sample)
        if output.stamps_ns.size:
            stamps.append(output.stamps_ns)
            forces.append(output.forces_n)
            produced += output.stamps_ns.size
            if produced >= count:
                break
    if not stamps:
        return np.empty(0, np.int64), np.empty((0, 4))
    return np.concatenate(stamps)[:count], np.concatenate(forces)[:count]


def test_timed_overload_counts_exactly_what_is_missing(ros_probe, ros_env, tmp_path, bags):
    in_bag, _ = bags
    # Shallow keep-last input and 30x real time: the node cannot keep up and loses input.
    # Its output and the recorder keep all, so the recorded forces are everything the node
    # published, and each break in them is one of the node's re-synchronisations.
    run = run_chain(ros_probe, ros_env, ChainSpec(
        in_bag, tmp_path / 'out', tmp_path, rate=30.0, flow_control=False,
        node_params={'input_depth': 100, 'output_history': 'keep_all'},
        record_args=('--qos-history', 'keep_all')))
    print(run.replay_log.splitlines()[-1])
    print(run.record_log.splitlines()[-1])
    print({key: run.node_values[key] for key in
           ('input_received', 'input_lost', 'input_loss_events', 'published_steps')})
    samples = read_irregularity(in_bag)
    n_samples = samples[0].size
    received = int(run.node_values['input_received'])
    lost = int(run.node_values['input_lost']) + int(run.node_values['input_missed_at_start'])
    # The count is exact: what the replay published and the node did not receive.
    assert f'/track/irregularity: {n_samples}' in run.replay_log
    assert lost == n_samples - received, run.node_values
    assert lost > 0, 'the overload did not overload: raise the rate'
    assert int(run.node_values['input_loss_events']) >= 1
    assert int(run.node_values['gap']) == 0, 'a transport loss must not be called a gap'
    assert run.record_lost == dict.fromkeys(FORCE_TOPICS, 0), run.record_log

    # After every loss the node restarted: each later segment equals a fresh engine that
    # starts on one received sample (stamps on its grid, forces bit for bit).
    stamps, forces = read_forces(tmp_path / 'out')
    segments = _segments(stamps)
    assert len(segments) >= 2, 'no re-synchronisation seen in the forces'
    input_stamps = samples[0]
    for start, stop in segments[1:]:
        first_ns = int(stamps[start])
        candidates = np.flatnonzero((input_stamps <= first_ns)
                                    & ((first_ns - input_stamps) % PERIOD_NS == 0))
        matched = False
        for candidate in candidates[::-1].tolist():
            fresh_stamps, fresh_forces = _fresh_engine_forces(samples, candidate, stop - start)
            if fresh_stamps.size and fresh_stamps[0] == first_ns:
                np.testing.assert_array_equal(fresh_stamps, stamps[start:stop])
                assert np.array_equal(fresh_forces, forces[start:stop]), (start, stop)
                matched = True
                break
        assert matched, f'segment from stamp {first_ns} ns matches no fresh start'


@pytest.mark.parametrize('monitor_input', ['per_axle', 'batch'])
def test_timed_overload_record_and_monitor_count_their_losses(ros_probe, ros_env, tmp_path,
                                                              bags, monitor_input):
    in_bag, _ = bags
    # The node keeps up (keep-all input, held back by nobody: its output is keep-last), while
    # the recorder and the monitor, with shallow keep-last queues, fall behind 16 kHz of
    # force messages per topic group and lose some.
    run = run_chain(ros_probe, ros_env, ChainSpec(
        in_bag, tmp_path / 'out', tmp_path, rate=40.0, flow_control=False,
        node_params={'input_history': 'keep_all', 'output_depth': 10},
        record_args=('--qos-depth', '10'),
        monitor_params={'input_depth': 10, 'speed_mps': 250.0 / 3.6,
                        'input_topics': monitor_input}))
    print(run.record_log.splitlines()[-1])
    steps = run.published_steps
    assert steps > 0
    for topic in FORCE_TOPICS:
        # Exact: what the node published and the recorder did not write.
        assert run.record_lost[topic] == steps - run.recorded_counts[topic], (
            topic, run.record_lost, steps, run.recorded_counts)
    stream = run.monitor_stream
    if monitor_input == 'per_axle':
        monitor_lost = sum(int(values['input_lost']) + int(values['input_missed_at_start'])
                           for values in run.monitor_values)
        for values in run.monitor_values:
            assert int(values['input_lost']) + int(values['input_missed_at_start']) == \
                steps - int(values['received']), (values, steps)
    else:
        # Batch messages: one per input sample that produced steps.
        batches = int(run.node_values['batch_messages'])
        monitor_lost = int(stream['input_lost']) + int(run.monitor_values[0][
            'input_missed_at_start'])
        assert monitor_lost == batches - int(stream['input_messages']), (stream, batches)
    print('monitor lost', monitor_lost, stream.get('input_messages'))
    assert sum(run.record_lost.values()) + monitor_lost > 0, \
        'nobody lost anything: the overload did not overload'
