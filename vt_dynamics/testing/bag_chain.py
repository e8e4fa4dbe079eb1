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


@dataclass(frozen=True)
class ChainSpec:
    """
    One chain run: what is replayed, at which rate, into which nodes, recorded where.

    Attributes
    ----------
    bag, out_bag : pathlib.Path
        Input bag; output bag folder (must not exist).
    log_dir : pathlib.Path
        Folder for the processes' logs.
    rate : float
        ``replay --rate``.
    flow_control : bool
        Keep-all on every hop (replay ``--flow-control``, node input and output, record
        ``--qos-history keep_all``); otherwise the timed, keep-last defaults.
    node_params : dict or None
        Extra dynamics-node parameters.
    record_args : tuple of str
        Extra ``record`` options (given after the chain's own, so they override them).
    monitor_params : dict or None
        Also run a ``force_monitor`` with these parameters; its last axle states are
        returned in ``ChainRun.monitor_values``.
    timeout_s : float
        Longest replay [s].
    record : bool
        Run the recorder (False: the dynamics node alone, its forces going nowhere).
    launch : callable or None
        ``launch(executable, args, params, env, log_path)`` -> started NodeProcess, to run
        another build of the package (the benchmark's baseline); None: the installed one.
    history_options : bool
        Pass the history options (False for a build that predates them).
    topics : tuple of str
        The dynamics node's per-step topics recorded, and awaited complete (default the
        forces; e.g. the carbody accelerations instead).

    """

    bag: Path
    out_bag: Path
    log_dir: Path
    rate: float = 1.0
    flow_control: bool = False
    node_params: dict = None
    record_args: tuple = ()
    monitor_params: dict = None
    timeout_s: float = 600.0
    record: bool = True
    launch: object = None
    history_options: bool = True
    topics: tuple = FORCE_TOPICS

    @property
    def history(self):
        """Return the history of every hop: ``keep_all`` with flow control, else keep_last."""
        return 'keep_all' if self.flow_control else 'keep_last'


def run_chain(probe, ros_env, spec):
    """
    Replay ``spec.bag`` into a dynamics node and record its forces into ``spec.out_bag``.

    Parameters
    ----------
    probe : RosProbe
        On the domain of ``ros_env``; follows the node's and the monitor's state topics.
    ros_env : dict
        Environment of the child processes (:func:`isolated_ros_env`).
    spec : ChainSpec
        The run.

    Returns
    -------
    ChainRun

    """
    chain = _Chain(probe, ros_env, spec)
    try:
        chain.start_nodes()
        return chain.replay_and_settle()
    finally:
        chain.stop()


class _Chain:
    """The processes of one chain run and the checks of its state topics."""

    def __init__(self, probe, ros_env, spec):
        self.probe, self.ros_env, self.spec = probe, ros_env, spec
        self.node_state = probe.collect(contract.state_topic(contract.DYNAMICS_NODE_NAME),
                                        contract.STATE_TYPE)
        self.monitor_state = probe.collect(contract.state_topic(contract.MONITOR_NODE_NAME),
                                           contract.STATE_TYPE)
        self.processes = []
        self.recorder = None
        # Every input sample is to be accounted for by the node (accepted, rejected or lost).
        self.n_input = _recorded_counts(Path(spec.bag)).get(contract.BAG_IRREGULARITY_TOPIC)

    def node_now(self):
        """Return the dynamics node's latest state values."""
        return latest_state(self.node_state.messages()) or {}

    def monitor_now(self, group):
        """Return one group of the monitor's latest state values."""
        return state_group(latest_state(self.monitor_state.messages()), group)

    def start(self, name, *args, params=None):
        """Start one process of the chain (logging into the log folder)."""
        spec = self.spec
        log_path = spec.log_dir / f'{name}-{len(self.processes)}.log'
        if spec.launch is not None:
            process = spec.launch(name, list(args), params, self.ros_env, log_path)
        else:
            process = NodeProcess(name, list(args), env=self.ros_env, log_path=log_path,
                                  params=params).start()
        self.processes.append(process)
        return process

    def stop(self):
        """Stop every process of the chain."""
        for process in self.processes:
            process.stop()

    def start_nodes(self):
        """Start the node, the recorder and the monitor; wait until the recorder matched."""
        spec = self.spec
        params = {'diagnostics_period_s': 0.5}
        if spec.history_options:
            params.update(input_history=spec.history, output_history=spec.history)
        params.update(spec.node_params or {})
        node = self.start('dynamics_node', params=params)
        node.wait_for_log(contract.READY_LOG, timeout_s=60.0)
        if spec.record:
            history_args = ['--qos-history', spec.history] if spec.history_options else []
            self.recorder = self.start('vt-dynamics', 'record', str(spec.out_bag), '--topics',
                                       *spec.topics, *history_args, *spec.record_args)
        if spec.monitor_params is not None:
            monitor = self.start('force_monitor', params=dict(spec.monitor_params))
            monitor.wait_for_log(contract.READY_LOG, timeout_s=60.0)
        # The node's writers must have matched the recorder before the replay starts.
        matched_key = ('output_subscribers' if tuple(spec.topics) == tuple(FORCE_TOPICS)
                       else 'acceleration_subscribers')
        if spec.record and not self.probe.wait_until(
                lambda: self.node_now().get(matched_key, 0) >= 1
                and set(spec.topics) <= set(_recorded_counts(spec.out_bag)), timeout_s=60.0):
            raise TimeoutError('recorder did not match the dynamics node: '
                               + self.recorder.log_text()[-500:])

    def settled(self):
        """Tell whether every input sample is accounted for and every output recorded."""
        values = self.node_now()
        steps = values.get(contract.PUBLISHED_STEPS, -1)
        if self.n_input is None:
            return False
        done = values.get(contract.INPUT_RECEIVED, values.get(contract.ACCEPTED, -1)) \
            + values.get(contract.INPUT_LOST, 0) \
            + values.get(contract.INPUT_MISSED_AT_START, 0) >= self.n_input
        if not self.spec.record:
            return done and steps > 0 and self.monitor_settled(steps)
        # ... and every force it published recorded.
        counts = _recorded_counts(self.spec.out_bag)
        return done and steps > 0 \
            and all(counts.get(topic) == steps for topic in self.spec.topics) \
            and self.monitor_settled(steps)

    def monitor_settled(self, steps):
        """Tell whether the monitor (if any) took every step the node published."""
        if self.spec.monitor_params is None:
            return True
        comfort = self.monitor_now('ride_comfort')
        if comfort and comfort.get(contract.ACCELERATIONS_LOST) == 0 \
                and comfort.get(contract.ACCELERATIONS_RECEIVED, -1) < steps:
            return False  # its ride comfort has not taken every acceleration step yet
        stream = self.monitor_now('stream')
        if stream.get('batch_input'):
            taken = stream.get('input_messages', -1)
            return taken + stream.get(contract.INPUT_LOST, 0) == self.node_now().get(
                contract.BATCH_MESSAGES, -2)
        axles = [self.monitor_now(f'axle_{axle}') for axle in contract.AXLES]
        return all(values.get(contract.RECEIVED, -1)
                   + values.get(contract.INPUT_LOST, 0) == steps for values in axles)

    def replay_and_settle(self):
        """Run the replay, wait for the chain to settle, stop the recorder; the ChainRun."""
        spec = self.spec
        replay_args = ['replay', str(spec.bag), '--rate', repr(float(spec.rate)),
                       '--wait-subscribers', '1']
        if spec.flow_control:
            replay_args.append('--flow-control')
        started = time.monotonic()
        replay = self.start('vt-dynamics', *replay_args)
        settled_at = None
        deadline = started + spec.timeout_s
        # Watched while the replay runs too: a flow-controlled chain may finish with it.
        while replay.is_running() and time.monotonic() < deadline:
            if settled_at is None and self.settled():
                settled_at = time.monotonic()
            time.sleep(0.05)
        if replay.wait(timeout_s=10.0) != 0:
            raise RuntimeError('replay failed: ' + replay.log_text()[-500:])
        replay_wall_s = time.monotonic() - started
        first = re.search(r'first publish at monotonic ([0-9.]+) s', replay.log_text())
        first_publish_s = float(first.group(1)) if first else started
        # A state seen during the replay may have been overtaken since: check it again.
        if settled_at is not None and not self.settled():
            settled_at = None
        # Lossless runs must settle exactly; lossy ones stop growing: give them a bound.
        if settled_at is None and self.probe.wait_until(
                self.settled, timeout_s=120.0 if spec.flow_control else 10.0):
            settled_at = time.monotonic()
        time.sleep(1.0)
        if self.recorder is not None and self.recorder.stop(timeout_s=30.0) != 0:
            raise RuntimeError('record failed: ' + self.recorder.log_text()[-500:])
        run = self.chain_run(replay, replay_wall_s)
        run.chain_wall_s = float('nan') if settled_at is None else settled_at - first_publish_s
        return run

    def chain_run(self, replay, replay_wall_s):
        """Return the :class:`ChainRun` of the finished chain."""
        spec, recorder = self.spec, self.recorder
        node_values = self.node_now()
        reached = re.search(r'([0-9.]+)x real time reached', replay.log_text())
        run = ChainRun(replay_log=replay.log_text(),
                       record_log=recorder.log_text() if recorder is not None else '',
                       node_values=node_values, replay_wall_s=replay_wall_s,
                       reached_rate=float(reached.group(1)) if reached else float('nan'))
        if recorder is not None and spec.history_options:
            run.record_lost = parse_record_lost(run.record_log)
        run.recorded_counts = _recorded_counts(spec.out_bag)
        run.published_steps = int(node_values.get(contract.PUBLISHED_STEPS, 0))
        if spec.monitor_params is not None:
            run.monitor_values = [self.monitor_now(f'axle_{axle}') for axle in contract.AXLES]
            run.monitor_stream = self.monitor_now('stream')
        return run
