"""
The bag chain, run for real: ``replay`` -> ``dynamics_node`` -> ``record`` over DDS.

Used by the lossless / lossy tests and by ``benchmarks/bench_lossless.py``: one bag is
replayed (timed or flow-controlled) into a dynamics node whose forces are recorded, and the
run is summarised with every component's own counts (the replay's and record's summary
lines, the node's and the monitor's last state topics) next to what is in the recorded bag.
"""

from dataclasses import dataclass, field
from pathlib import Path
import re
import time

from vt_dynamics import contract
from vt_dynamics.analysis.measure import latest_state, state_group
from vt_dynamics.ros.processes import NodeProcess
import yaml

#: Topics the chain records (the defaults of ``vt-dynamics record`` less /diagnostics).
FORCE_TOPICS = contract.BAG_FORCE_TOPICS


@dataclass
class ChainRun:
    """What one chain run reported and recorded."""

    replay_log: str
    record_log: str
    node_values: dict
    replay_wall_s: float
    reached_rate: float
    #: From the replay's first publish to every force recorded (or every sample accepted),
    #: observed through 0.5 s state messages and flushes: ``bag span / chain_wall_s`` is a
    #: lower bound of the rate the chain sustained.
    chain_wall_s: float = float('nan')
    record_lost: dict = field(default_factory=dict)
    recorded_counts: dict = field(default_factory=dict)
    published_steps: int = 0
    monitor_values: list = field(default_factory=list)
    monitor_stream: dict = field(default_factory=dict)


def _recorded_counts(bag):
    """Message counts per topic from the recorder's metadata.yaml (rewritten twice a second)."""
    try:
        text = (bag / 'metadata.yaml').read_text(encoding='utf-8')
    except OSError:
        return {}
    info = yaml.safe_load(text)['rosbag2_bagfile_information']
    return {entry['topic_metadata']['name']: entry['message_count']
            for entry in info['topics_with_message_count']}


def parse_record_lost(log_text):
    """Return ``{topic: lost}`` from record's summary line (topics without loss: 0)."""
    line = [line for line in log_text.splitlines()
            if line.startswith(contract.RECORD_SUMMARY_LOG)][-1]
    counts = {}
    for topic, count, lost in re.findall(r'(/[\w/]+): (\d+)(?: \(lost (\d+)\))?', line):
        counts[topic] = int(lost or 0)
    return counts


def run_chain(probe, ros_env, bag, out_bag, rate, flow_control, log_dir, node_params=None,
              record_args=(), monitor_params=None, timeout_s=600.0, record=True,
              launch=None, history_options=True, topics=FORCE_TOPICS):
    """
    Replay ``bag`` into a dynamics node and record its forces into ``out_bag``.

    Parameters
    ----------
    probe : RosProbe
        On the domain of ``ros_env``; follows the node's and the monitor's state topics.
    ros_env : dict
        Environment of the child processes (:func:`isolated_ros_env`).
    bag, out_bag : pathlib.Path
        Input bag; output bag folder (must not exist).
    rate : float
        ``replay --rate``.
    log_dir : pathlib.Path
        Folder for the processes' logs.
    timeout_s : float
        Longest replay [s].
    flow_control : bool
        Keep-all on every hop (replay ``--flow-control``, node input and output, record
        ``--qos-history keep_all``); otherwise the timed, keep-last defaults.
    node_params : dict, optional
        Extra dynamics-node parameters.
    record_args : sequence of str
        Extra ``record`` options (given after the chain's own, so they override them).
    monitor_params : dict, optional
        Also run a ``force_monitor`` with these parameters; its last axle statuses are
        returned in ``ChainRun.monitor_values``.
    record : bool
        Run the recorder (False: the dynamics node alone, its forces going nowhere).
    launch : callable, optional
        ``launch(executable, args, params, env, log_path)`` -> started NodeProcess, to run
        another build of the package (the benchmark's baseline); default the installed one.
    history_options : bool
        Pass the history options (False for a build that predates them).
    topics : sequence of str
        The dynamics node's per-step topics recorded, and awaited complete (default the
        forces; e.g. the carbody accelerations instead).

    Returns
    -------
    ChainRun

    """
    history = 'keep_all' if flow_control else 'keep_last'
    params = {'diagnostics_period_s': 0.5}
    if history_options:
        params.update(input_history=history, output_history=history)
    params.update(node_params or {})
    node_state = probe.collect(contract.state_topic(contract.DYNAMICS_NODE_NAME),
                               contract.STATE_TYPE)
    monitor_state = probe.collect(contract.state_topic(contract.MONITOR_NODE_NAME),
                                  contract.STATE_TYPE)

    def node_now():
        return latest_state(node_state.messages()) or {}

    def monitor_now(group):
        return state_group(latest_state(monitor_state.messages()), group)
    processes = []

    def start(name, *args, params=None):
        log_path = log_dir / f'{name}-{len(processes)}.log'
        if launch is not None:
            process = launch(name, list(args), params, ros_env, log_path)
        else:
            process = NodeProcess(name, list(args), env=ros_env, log_path=log_path,
                                  params=params).start()
        processes.append(process)
        return process

    try:
        node = start('dynamics_node', params=params)
        node.wait_for_log(contract.READY_LOG, timeout_s=60.0)
        recorder = None
        if record:
            history_args = ['--qos-history', history] if history_options else []
            recorder = start('vt-dynamics', 'record', str(out_bag), '--topics', *topics,
                             *history_args, *record_args)
        if monitor_params is not None:
            monitor = start('force_monitor', params=dict(monitor_params))
            monitor.wait_for_log(contract.READY_LOG, timeout_s=60.0)
        # The node's writers must have matched the recorder before the replay starts.
        matched_key = ('output_subscribers' if tuple(topics) == tuple(FORCE_TOPICS)
                       else 'acceleration_subscribers')
        if record and not probe.wait_until(
                lambda: node_now().get(matched_key, 0) >= 1
                and set(topics) <= set(_recorded_counts(out_bag)), timeout_s=60.0):
            raise TimeoutError('recorder did not match the dynamics node: '
                               + recorder.log_text()[-500:])
        replay_args = ['replay', str(bag), '--rate', repr(float(rate)),
                       '--wait-subscribers', '1']
        if flow_control:
            replay_args.append('--flow-control')
        # Every input sample accounted for by the node (accepted, rejected or lost) ...
        n_input = _recorded_counts(Path(bag)).get(contract.BAG_IRREGULARITY_TOPIC)

        def settled():
            values = node_now()
            steps = values.get(contract.PUBLISHED_STEPS, -1)
            if n_input is None:
                return False
            done = values.get(contract.INPUT_RECEIVED, values.get(contract.ACCEPTED, -1)) \
                + values.get(contract.INPUT_LOST, 0) \
                + values.get(contract.INPUT_MISSED_AT_START, 0) >= n_input
            if not record:
                return done and steps > 0 and monitor_settled(steps)
            # ... and every force it published recorded.
            counts = _recorded_counts(out_bag)
            return done and steps > 0 \
                and all(counts.get(topic) == steps for topic in topics) \
                and monitor_settled(steps)

        def monitor_settled(steps):
            if monitor_params is None:
                return True
            comfort = monitor_now('ride_comfort')
            if comfort and comfort.get(contract.ACCELERATIONS_LOST) == 0 \
                    and comfort.get(contract.ACCELERATIONS_RECEIVED, -1) < steps:
                return False  # its ride comfort has not taken every acceleration step yet
            stream = monitor_now('stream')
            if stream.get('batch_input'):
                taken = stream.get('input_messages', -1)
                return taken + stream.get(contract.INPUT_LOST, 0) == node_now().get(
                    contract.BATCH_MESSAGES, -2)
            axles = [monitor_now(f'axle_{axle}') for axle in contract.AXLES]
            return all(values.get(contract.RECEIVED, -1)
                       + values.get(contract.INPUT_LOST, 0) == steps for values in axles)

        started = time.monotonic()
        replay = start('vt-dynamics', *replay_args)
        settled_at = None
        deadline = started + timeout_s
        # Watched while the replay runs too: a flow-controlled chain may finish with it.
        while replay.is_running() and time.monotonic() < deadline:
            if settled_at is None and settled():
                settled_at = time.monotonic()
            time.sleep(0.05)
        if replay.wait(timeout_s=10.0) != 0:
            raise RuntimeError('replay failed: ' + replay.log_text()[-500:])
        replay_wall_s = time.monotonic() - started
        first = re.search(r'first publish at monotonic ([0-9.]+) s', replay.log_text())
        first_publish_s = float(first.group(1)) if first else started

        # A status seen during the replay may have been overtaken since: check it again.
        if settled_at is not None and not settled():
            settled_at = None
        # Lossless runs must settle exactly; lossy ones stop growing: give them a bound.
        if settled_at is None and probe.wait_until(
                settled, timeout_s=120.0 if flow_control else 10.0):
            settled_at = time.monotonic()
        chain_wall_s = float('nan') if settled_at is None else settled_at - first_publish_s
        time.sleep(1.0)
        if recorder is not None and recorder.stop(timeout_s=30.0) != 0:
            raise RuntimeError('record failed: ' + recorder.log_text()[-500:])
        node_values = node_now()
        reached = re.search(r'([0-9.]+)x real time reached', replay.log_text())
        run = ChainRun(replay_log=replay.log_text(),
                       record_log=recorder.log_text() if recorder is not None else '',
                       node_values=node_values, replay_wall_s=replay_wall_s,
                       reached_rate=float(reached.group(1)) if reached else float('nan'))
        if recorder is not None and history_options:
            run.record_lost = parse_record_lost(run.record_log)
        run.recorded_counts = _recorded_counts(out_bag)
        run.chain_wall_s = chain_wall_s
        run.published_steps = int(node_values.get(contract.PUBLISHED_STEPS, 0))
        if monitor_params is not None:
            run.monitor_values = [monitor_now(f'axle_{axle}') for axle in contract.AXLES]
            run.monitor_stream = monitor_now('stream')
        return run
    finally:
        for process in processes:
            process.stop()
