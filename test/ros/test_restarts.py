"""
Processes that die and are started again (as a supervisor or a launch ``respawn`` does).

SIGKILL, mid-run: the dynamics node (the monitor, ``record`` and ``view`` keep running and take
the new node's output), the monitor (the node and the recorder do not notice; the new monitor
counts what it joined late for), and the source (the node re-synchronises on the new writer).

How a restart is told apart from loss: every DDS writer numbers its samples 1, 2, 3 ...; a
restarted process is a new writer, whose numbers start again at 1. A number below every
number seen so far therefore starts a new stream (``input_writers`` / ``N writers``), not a
loss; what a reader missed of a writer before its first sample arrived is
``missed_at_start``; samples missing between two numbers of one writer are ``lost``. The output
steps that a dead node never computed are no transport loss: the monitor counts them from the
stamps (``gaps`` and ``lost_samples``, or a ``restart`` beyond its ``max_gap_s``).
"""

import re
import signal
import time

import numpy as np
from vt_dynamics import contract
from vt_dynamics.analysis.measure import latest_status_values
from vt_dynamics.io.bags import read_raw_topic
from vt_dynamics.io.cdr import decode_force_batch

SPEED_MPS = 250.0 / 3.6
PERIOD_NS = 1_000_000
NODE_STATUS = 'dynamics_node' + contract.NODE_STATUS_SUFFIX
#: The monitor takes a node down-time of a few seconds as a gap it counts (not a restart).
MONITOR = {'max_gap_s': 60.0, 'diagnostics_period_s': 0.5, 'stale_timeout_s': 0.5}
NODE = {'diagnostics_period_s': 0.5}
#: Batches of a SIGKILLed writer that may reach one reader and not another [messages].
DEAD_WRITER_TAIL = 5


def _source(start_node, length_m, **params):
    return start_node('irregularity_source', params={
        'length_m': float(length_m), 'speed_mps': SPEED_MPS, 'wait_for_subscribers': 1,
        **params})


def _values(diagnostics, name):
    return latest_status_values(diagnostics.messages(), name) or {}


def _batch_stamps(bag):
    """Return the step stamps [ns] of the recorded force batches, and the message count."""
    _, messages = read_raw_topic(bag, contract.BAG_BATCH_TOPIC, contract.BATCH_TYPE)
    batches = [decode_force_batch(bytes(data))[0] for data in messages]
    stamps = [stamp for batch in batches for stamp in batch]
    return np.array(stamps, dtype=np.int64), np.array([batch[0] for batch in batches])


def _stop(process):
    process.send_signal(signal.SIGINT)
    return process.wait(timeout_s=20.0)


def test_dynamics_node_killed_and_restarted(start_node, ros_probe, tmp_path):
    diagnostics = ros_probe.collect(contract.DIAGNOSTICS_TOPIC, contract.DIAGNOSTICS_TYPE)
    monitor = start_node('force_monitor', params=MONITOR)
    monitor.wait_for_log('ready', 30)
    # The batch topic: always published (a per-axle topic only while a reader is matched,
    # which a restarted node's writers each become at their own moment).
    recorder = start_node('vt-dynamics', ['record', str(tmp_path / 'bag'), '--topics',
                                          contract.BAG_BATCH_TOPIC])
    view = start_node('vt-dynamics', ['view', '--port', '0'])
    view.wait_for_log('ws://', 30)
    first = start_node('dynamics_node', params=NODE)
    first.wait_for_log('ready', 30)
    recorder.wait_for_log(f'recording {contract.BAG_BATCH_TOPIC}', 30)
    # 25 s of track at real time: the node is killed after about 5 s of forces.
    source = _source(start_node, 25 * SPEED_MPS)
    assert ros_probe.wait_until(lambda: int(_values(diagnostics, NODE_STATUS).get(
        contract.PUBLISHED_STEPS, 0)) > 5000, timeout_s=30)
    first.send_signal(signal.SIGKILL)
    assert first.wait(timeout_s=10) == -signal.SIGKILL
    time.sleep(1.0)
    second = start_node('dynamics_node', params=NODE)
    second.wait_for_log('ready', 30)
    assert ros_probe.wait_until(lambda: 'synchronised' in second.log_text() or int(
        _values(diagnostics, NODE_STATUS).get(contract.PUBLISHED_STEPS, 0)) > 1000, 30)

    received = []

    def settled():
        # The monitor's count no longer grows (over two of its 0.5 s statuses).
        received.append(_values(diagnostics, 'force_monitor: axle 1').get(contract.RECEIVED))
        time.sleep(0.6)
        return len(received) > 2 and received[-1] == received[-3]
    # The source's 25 s run out; then everything the second node published has arrived.
    assert ros_probe.wait_until(lambda: 'end of profile' in source.log_text(), timeout_s=60)
    time.sleep(2.0)
    assert ros_probe.wait_until(settled, timeout_s=30), _values(diagnostics, NODE_STATUS)
    # None of the consumers restarted: the same processes, still running.
    assert monitor.is_running() and recorder.is_running() and view.is_running()
    node = _values(diagnostics, NODE_STATUS)
    axle = _values(diagnostics, 'force_monitor: axle 1')
    stream = _values(diagnostics, 'force_monitor: stream')
    assert _stop(recorder) == 0 and _stop(view) == 0
    stamps, firsts = _batch_stamps(tmp_path / 'bag')
    n_messages = firsts.size
    jumps = np.flatnonzero(np.diff(stamps) != PERIOD_NS)
    # One hole in the output grid: the steps the dead node never computed.
    assert jumps.size == 1, stamps[jumps]
    missed_steps = int((stamps[jumps[0] + 1] - stamps[jumps[0]]) // PERIOD_NS) - 1
    print(f'recorder hole: {missed_steps} output steps; second node: '
          f'{node[contract.PUBLISHED_STEPS]} steps, input_missed_at_start '
          f'{node[contract.INPUT_MISSED_AT_START]}')
    assert (stamps[jumps[0] + 1] - stamps[jumps[0]]) % PERIOD_NS != 0 or missed_steps > 0
    # The second node published exactly what was recorded after the hole.
    # record: two writers; what it lost of them (the new node's first batches, published
    # before it matched the new writer) and what it recorded make the second node's output.
    summary = [line for line in recorder.log_text().splitlines()
               if line.startswith(contract.RECORD_SUMMARY_LOG)][-1]
    counted = re.search(rf'{contract.BAG_BATCH_TOPIC}: (\d+)(?: \(lost (\d+)\))? '
                        r'\(2 writers\)', summary)
    assert counted, summary
    record_lost = int(counted.group(2) or 0)
    after = int(np.count_nonzero(firsts >= stamps[jumps[0] + 1]))
    assert after + record_lost == int(node[contract.BATCH_MESSAGES]), (summary, after, node)
    # The monitor: every recorded step received, the hole counted as one gap of those steps.
    # Exact per message: what it took plus what it missed of each writer before its first
    # sample (it may match the new node's writer later than the recorder did) is what the
    # recorder got.
    # Up to the killed writer's last samples: one that reached one reader and was never
    # resent to the other is missing after the last number that reader saw, which no
    # sequence number can show (the writer is gone).
    monitor_total = int(stream['input_messages']) + int(axle[contract.INPUT_MISSED_AT_START])
    assert abs(monitor_total - (n_messages + record_lost)) <= DEAD_WRITER_TAIL, (
        stream['input_messages'], axle[contract.INPUT_MISSED_AT_START], n_messages)
    assert axle[contract.INPUT_LOST] == '0' and stream['input_writers'] == '2', stream
    # The second node joined the source's stream late: what it missed is said, not lost.
    assert int(node[contract.INPUT_MISSED_AT_START]) > 0 and node[contract.INPUT_LOST] == '0'
    # view: the same counts, two writers.
    line = [line for line in view.log_text().splitlines()
            if line.startswith(contract.VIEW_SUMMARY_LOG)][-1]
    topic = contract.BAG_BATCH_TOPIC
    forwarded = re.search(rf'{topic}: (\d+)(?: \(lost (\d+)\))?(?: \(missed at start '
                          r'(\d+)\))? \(2 writers\)', line)
    assert forwarded, line
    view_total = sum(int(forwarded.group(group) or 0) for group in (1, 2, 3))
    assert abs(view_total - (n_messages + record_lost)) <= DEAD_WRITER_TAIL, (
        forwarded.group(0), n_messages, record_lost)
    # Last, the steps the dead node never computed, from the monitor's own stamps: one gap
    # (onto the new node's grid), whose missing steps with those received fill the grid from
    # the first step to the last (the monitor may have missed the new node's first batches,
    # so its hole can be longer than the recorder's).
    counted = {key: axle[key] for key in ('gaps', 'restarts', 'lost_samples')}
    print(f'monitor: {counted}, stream period_changes {stream["period_changes"]}')
    assert (counted['gaps'], counted['restarts'], stream['period_changes']) == ('1', '0', '0')
    span = int((stamps[-1] - stamps[0]) // PERIOD_NS) + 1
    assert int(axle[contract.RECEIVED]) + int(counted['lost_samples']) == span, (
        axle[contract.RECEIVED], counted, span)
    # The recorder's hole holds, besides the steps never computed, the steps of the new
    # node's first batches that it lost before it matched the new writer (many with a core
    # busy): the second node's published steps less those recorded after the hole.
    recorded_after = int(np.count_nonzero(stamps >= stamps[jumps[0] + 1]))
    never_computed = missed_steps - (int(node[contract.PUBLISHED_STEPS]) - recorded_after)
    assert 0 < never_computed <= missed_steps, (never_computed, missed_steps, node)
    print(f'node down: {never_computed} output steps never computed')
    assert int(counted['lost_samples']) >= never_computed - 1, (counted, never_computed)


def test_monitor_killed_and_restarted(start_node, ros_probe):
    diagnostics = ros_probe.collect(contract.DIAGNOSTICS_TOPIC, contract.DIAGNOSTICS_TYPE)
    first = start_node('force_monitor', params=MONITOR)
    first.wait_for_log('ready', 30)
    node = start_node('dynamics_node', params=NODE)
    node.wait_for_log('ready', 30)
    source = _source(start_node, 20 * SPEED_MPS)
    assert ros_probe.wait_until(lambda: int(_values(diagnostics, 'force_monitor: stream').get(
        contract.RECEIVED, 0)) > 2000, timeout_s=30)
    first.send_signal(signal.SIGKILL)
    assert first.wait(timeout_s=10) == -signal.SIGKILL
    time.sleep(1.0)
    second = start_node('force_monitor', params=MONITOR)
    second.wait_for_log('ready', 30)
    assert ros_probe.wait_until(lambda: 'end of profile' in source.log_text(), timeout_s=60)

    def settled():
        stream = _values(diagnostics, 'force_monitor: stream')
        axle = _values(diagnostics, 'force_monitor: axle 1')
        values = _values(diagnostics, NODE_STATUS)
        return int(stream.get('input_messages', -1)) + int(
            axle.get(contract.INPUT_MISSED_AT_START, 0)) == int(
            values.get(contract.BATCH_MESSAGES, -2))
    assert ros_probe.wait_until(settled, timeout_s=30), (
        {key: value for key, value in _values(diagnostics, 'force_monitor: stream').items()
         if 'input' in key}, _values(diagnostics, NODE_STATUS).get(contract.BATCH_MESSAGES))
    stream = _values(diagnostics, 'force_monitor: stream')
    axle = _values(diagnostics, 'force_monitor: axle 1')
    values = _values(diagnostics, NODE_STATUS)
    taken, missed = stream['input_messages'], axle[contract.INPUT_MISSED_AT_START]
    print(f'new monitor: {taken} batch messages taken, {missed} missed at start, node '
          f'published {values[contract.BATCH_MESSAGES]}')
    # The node never noticed: one run, no loss, no state fault; it kept publishing.
    assert node.is_running() and values[contract.INPUT_LOST] == '0'
    assert values[contract.STATE_FAULTS] == '0' and values['input_writers'] == '1'
    # The new monitor joined late: it says how much it missed, and lost nothing after.
    assert int(axle[contract.INPUT_MISSED_AT_START]) > 0
    assert stream[contract.INPUT_LOST] == '0' and stream['input_writers'] == '1', stream


def test_source_killed_and_restarted(start_node, ros_probe):
    diagnostics = ros_probe.collect(contract.DIAGNOSTICS_TOPIC, contract.DIAGNOSTICS_TYPE)
    node = start_node('dynamics_node', params=NODE)
    node.wait_for_log('ready', 30)
    first = _source(start_node, 30 * SPEED_MPS)
    assert ros_probe.wait_until(lambda: int(_values(diagnostics, NODE_STATUS).get(
        contract.PUBLISHED_STEPS, 0)) > 2000, timeout_s=30)
    first.send_signal(signal.SIGKILL)
    assert first.wait(timeout_s=10) == -signal.SIGKILL
    before = int(_values(diagnostics, NODE_STATUS)[contract.ACCEPTED])
    # The same profile again from its start: chainage runs back, the stamps jump ahead.
    second = _source(start_node, 4 * SPEED_MPS)
    assert ros_probe.wait_until(lambda: 'end of profile' in second.log_text(), timeout_s=60)
    n_second = int(re.search(r'published (\d+) samples', second.log_text()).group(1))

    def settled():
        values = _values(diagnostics, NODE_STATUS)
        return values.get('input_writers') == '2' and int(values[contract.ACCEPTED]) >= \
            before + n_second - 10
    assert ros_probe.wait_until(settled, timeout_s=30), _values(diagnostics, NODE_STATUS)
    values = _values(diagnostics, NODE_STATUS)
    print({key: values[key] for key in ('accepted', 'chainage_backwards', 'stamp_backwards',
                                        'input_writers', contract.INPUT_LOST)})
    assert 'a new writer on' in node.log_text(), node.log_text()[-1000:]
    # Every sample of the new writer taken as a new segment: none rejected as running back.
    assert values['chainage_backwards'] == '0' and values['stamp_backwards'] == '0', values
    assert values[contract.INPUT_LOST] == '0' and values[contract.STATE_FAULTS] == '0'
    assert values['synchronised'] == 'True'
