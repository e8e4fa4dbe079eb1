"""
A long flow-controlled run of the live chain: source -> dynamics_node -> force_monitor -> record.

Every hop is reliable keep-all (lossless: a slow reader holds its writer back), the source paced
at ``time_scale`` times real time. While it runs, the RSS and CPU time of each process are
sampled (:class:`vt_dynamics.testing.hil_meter.ProcessMeter`) and the newest status of every
name on ``/diagnostics`` is kept (only the newest: a day-long run must not grow the kit's own
memory). At the end the source is stopped, the chain drained, and :class:`SoakResult` holds
what each component counted: loss, the simulated time covered, the RMS of the run against the
monitor's prediction sigma_Q, and the RSS growth of each process after the warm-up.

Used by ``test/system/test_soak.py`` (short, in the suite) and ``benchmarks/bench_soak.py``
(the measured 30-minute run).
"""

from dataclasses import dataclass, field
import time

from vt_dynamics import contract
from vt_dynamics.ros.background import InProcessNode
from vt_dynamics.ros.processes import NodeProcess
from vt_dynamics.testing.bag_chain import _recorded_counts, parse_record_lost
from vt_dynamics.testing.hil_meter import ProcessMeter

#: Vehicle speed of the soak profile [m/s] (250 km/h, the source default).
SPEED_MPS = 250.0 / 3.6
NODE_STATUS = 'dynamics_node' + contract.NODE_STATUS_SUFFIX
#: Components of the chain, in start order (the source last: it waits for the node).
COMPONENTS = ('dynamics_node', 'force_monitor', 'record', 'irregularity_source')
#: Time for a new subscription to be matched on the writer's side too [s].
MATCH_SETTLE_S = 3.0


@dataclass
class SoakConfig:
    """What to run: wall time, pace, where logs and the bag go, how often to measure."""

    wall_s: float
    time_scale: float
    log_dir: object
    out_bag: object
    meter_period_s: float = 5.0
    #: The first part of the run, left out of the RSS growth (imports, pools, histories) [s].
    warm_up_s: float = 60.0
    #: Longest wait for the chain to drain once the source has stopped [s].
    drain_s: float = 120.0


@dataclass
class SoakResult:
    """What a soak measured."""

    wall_s: float
    simulated_s: float
    node: dict
    monitor_axles: list
    monitor_stream: dict
    record_lost: dict
    record_log: str
    recorded_batches: int = -1
    rss: dict = field(default_factory=dict)
    cpu_s: dict = field(default_factory=dict)

    @property
    def reached_rate(self):
        """Return the simulated seconds per wall second over the run."""
        return self.simulated_s / self.wall_s if self.wall_s > 0 else float('nan')

    def rms_ratios(self):
        """Return the run RMS of dQ over the predicted sigma_Q, per axle (1..4)."""
        return [float(values.get(contract.RMS_RUN, 'nan'))
                / float(values.get(contract.PREDICTED_SIGMA, 'nan'))
                for values in self.monitor_axles]

    def losses(self):
        """Return every loss count of the chain by name (all 0 for a lossless run)."""
        node, stream = self.node, self.monitor_stream
        counts = {'node input_lost': int(node.get(contract.INPUT_LOST, -1)),
                  'node input_missed_at_start': int(node.get(contract.INPUT_MISSED_AT_START, -1)),
                  'monitor input_lost': int(stream.get(contract.INPUT_LOST, -1)),
                  'monitor lost_samples': int(stream.get('lost_samples', -1))}
        counts.update({f'record lost {topic}': lost for topic, lost in self.record_lost.items()})
        steps = int(node.get(contract.PUBLISHED_STEPS, -1))
        received = [int(values.get(contract.RECEIVED, -1)) for values in self.monitor_axles]
        counts['monitor steps missing'] = max(steps - value for value in received)
        counts['batches not recorded'] = int(node.get(contract.BATCH_MESSAGES, -1)) \
            - self.recorded_batches
        return counts

    def rss_growth(self, warm_up_s):
        """Return per process (RSS at the end - RSS at ``warm_up_s``) / RSS at ``warm_up_s``."""
        growth = {}
        for name, rows in self.rss.items():
            start = rows[0][0]
            after = [rss for t_s, rss in rows if t_s - start >= warm_up_s]
            if len(after) >= 2:
                growth[name] = (max(after) - after[0]) / after[0]
        return growth


class _Statuses(InProcessNode):
    """Keep the newest key/value pairs of every status name on /diagnostics."""

    def create_entities(self, node):
        from diagnostic_msgs.msg import DiagnosticArray
        self.latest = {}
        node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS_TOPIC, self._on, 100)

    def _on(self, message):
        for status in message.status:
            self.latest[status.name] = {pair.key: pair.value for pair in status.values}

    def values(self, name):
        """Return the newest values of status ``name`` (an empty dict before one)."""
        return dict(self.latest.get(name, {}))


def _start_chain(env, config, profile_length_m):
    """Start the four processes (lossless on every hop); return {name: NodeProcess}."""
    keep_all = {'input_history': 'keep_all', 'output_history': 'keep_all'}
    specs = {
        'dynamics_node': ('dynamics_node', [], dict(keep_all, diagnostics_period_s=1.0)),
        'force_monitor': ('force_monitor', [], {'input_history': 'keep_all'}),
        'record': ('vt-dynamics', ['record', str(config.out_bag), '--topics',
                                   contract.BAG_BATCH_TOPIC, '--qos-history', 'keep_all'],
                   None),
        'irregularity_source': ('irregularity_source', [], {
            'length_m': float(profile_length_m), 'time_scale': float(config.time_scale),
            'output_history': 'keep_all', 'wait_for_subscribers': 1,
            'exit_when_done': True, 'stamp_origin_s': 1000.0}),
    }
    processes = {}
    for name in COMPONENTS:
        executable, args, params = specs[name]
        processes[name] = NodeProcess(executable, args, env=env, params=params,
                                      log_path=config.log_dir / f'{name}.log').start()
        if name in ('dynamics_node', 'force_monitor'):
            processes[name].wait_for_log(contract.READY_LOG, timeout_s=60.0)
        if name == 'record':
            # The recorder and the monitor must have matched the node's batch writer before
            # samples flow (the source waits for the node only); the match follows the
            # recorder's subscription within discovery's settle time.
            processes[name].wait_for_log(contract.BAG_BATCH_TOPIC, timeout_s=60.0)
            time.sleep(MATCH_SETTLE_S)
    return processes


def _drained(statuses, before):
    """Tell whether the node's and the monitor's counts stopped changing."""
    now = (statuses.values(NODE_STATUS).get(contract.PUBLISHED_STEPS),
           statuses.values('force_monitor: stream').get(contract.RECEIVED))
    settled = now == before[0] and now[0] is not None
    before[0] = now
    return settled


def run_soak(env, config):
    """
    Run the chain for ``config.wall_s`` (or until the profile ends) and measure it.

    Parameters
    ----------
    env : dict
        Environment of the processes (:func:`vt_dynamics.ros.domain.isolated_ros_env`).
    config : SoakConfig
        Wall time, pace, folders and measuring periods.

    Returns
    -------
    SoakResult

    """
    profile_length_m = SPEED_MPS * config.wall_s * config.time_scale + 50.0
    statuses = _Statuses(int(env['ROS_DOMAIN_ID']), 'vt_soak_probe')
    meter = ProcessMeter(config.meter_period_s)
    processes = {}
    try:
        processes = _start_chain(env, config, profile_length_m)
        for name, process in processes.items():
            meter.watch(name, process.pid)
        meter.start()
        processes['irregularity_source'].wait_for_log('publishing', timeout_s=60.0)
        started = time.monotonic()
        source = processes['irregularity_source']
        while source.is_running() and time.monotonic() - started < config.wall_s:
            time.sleep(1.0)
        source.stop(timeout_s=10.0)
        wall_s = time.monotonic() - started
        before = [None]
        deadline = time.monotonic() + config.drain_s
        while time.monotonic() < deadline and not _drained(statuses, before):
            time.sleep(3.0)
        meter.stop()
        processes['record'].stop(timeout_s=60.0)
        node = statuses.values(NODE_STATUS)
        result = SoakResult(
            wall_s=wall_s,
            simulated_s=int(node.get(contract.PUBLISHED_STEPS, 0)) / 1000.0,
            node=node,
            monitor_axles=[statuses.values(f'force_monitor: axle {axle}')
                           for axle in range(1, 5)],
            monitor_stream=statuses.values('force_monitor: stream'),
            record_lost=parse_record_lost(processes['record'].log_text()),
            record_log=processes['record'].log_text()[-2000:],
            recorded_batches=_recorded_counts(config.out_bag).get(contract.BAG_BATCH_TOPIC, 0))
        for name, rows in meter.series.items():
            result.rss[name] = [(row[0], row[3]) for row in rows]
            result.cpu_s[name] = rows[-1][2] - rows[0][2] if rows else float('nan')
        return result
    finally:
        meter.stop()
        for process in processes.values():
            process.stop()
        statuses.close()
