"""
Hardware-in-the-loop runs: the project's nodes as processes, a paced profile in, forces out.

A :class:`HilRun` starts the dynamics node (and optionally the force monitor) on an isolated
ROS domain, waits until the probe's publisher and subscriptions have matched, feeds
irregularity samples from the probe at a chosen pace (recording each send time), records the
four force topics with their stamps and receive times, and stops everything on exit, also
when the test fails. :meth:`HilRun.report` measures the run against the in-process
:class:`~vt_dynamics.model.engine.StreamingEngine` fed the same samples one by one
(:func:`reference_run`): loss on the stamp grid, latency from the input sample an output
depends on (the push after which its stamp first appears) to the output's reception, output
period jitter, real-time factor, and CPU and RSS of every process.

Example::

    from vt_dynamics.testing.hil import HilRun, ore_profile, reference_run

    def test_real_time():
        profile = ore_profile(duration_s=10.0)
        with HilRun(monitor=True) as run:
            run.feed(profile, pace=1.0)
            run.wait_for_outputs(reference_run(profile).count)
            report = run.report(reference_run(profile))
        assert report.lost == 0 and abs(report.rtf - 1.0) < 0.01
"""

from array import array
from collections import namedtuple
from dataclasses import dataclass, field
import math
import os
from pathlib import Path
import sys
import tempfile
import threading
import time

import numpy as np
import psutil

from vt_dynamics.model.engine import InputLimits, rate_to_period_ns, StreamingEngine
from vt_dynamics.model.irregularity import SpeedSchedule, synthesise_ore_profile
from vt_dynamics.model.parameters import VehicleTrackParameters
from vt_dynamics.testing.measure import (count_loss, LatencyStats, latest_status_values,
                                         period_jitter, real_time_factor)
from vt_dynamics.testing.node_process import NodeProcess
from vt_dynamics.testing.ros_env import (isolated_ros_env, MATCH_SETTLE_S,
                                         use_localhost_discovery)

INPUT_TOPIC = '/track/irregularity'
FORCE_TOPICS = tuple(f'/wheel_force/axle_{axle}' for axle in range(1, 5))
BATCH_TOPIC = '/wheel_force/batch'
#: Stamp of the first sample of :func:`ore_profile` [ns] (any fixed value: time follows stamps).
DEFAULT_ORIGIN_NS = 1_000_000_000_000
DEFAULT_SPEED_MPS = 250.0 / 3.6
#: Samples per flow-controlled chunk: 200 samples at 250 km/h, 0.25 m give 720 output steps,
#: below the depth (1000) of every queue in between.
CHUNK_SAMPLES = 200
#: Node options that are input limits of the engine.
_LIMIT_NAMES = ('max_irregularity_m', 'max_speed_mps', 'max_gap_m', 'max_gap_s')

Profile = namedtuple('Profile', 'stamps_ns chainage_m z_up_m')
Profile.__doc__ = """
Irregularity samples: stamps [ns] (int64), chainage [m], z positive up [m], each shape (n,)."""


def ore_profile(duration_s=5.0, speed_mps=DEFAULT_SPEED_MPS, spacing_m=0.25, seed=0,
                origin_ns=DEFAULT_ORIGIN_NS, track='low'):
    """
    Return an ORE profile sampled every ``spacing_m`` and stamped at constant speed.

    Parameters
    ----------
    duration_s : float
        Travel time covered [s] (the vehicle needs ~0.3 s at 250 km/h before forces start).
    speed_mps : float
        Constant speed [m/s].
    spacing_m : float
        Sample spacing [m].
    seed : int
        Seed of the random phases.
    origin_ns : int
        Stamp of the first sample [ns].
    track : str
        ORE level, ``'low'`` or ``'high'``.

    Returns
    -------
    Profile

    """
    if not (math.isfinite(duration_s) and duration_s > 0.0):
        raise ValueError(f'duration_s = {duration_s!r} must be a positive finite time [s]')
    length_m = duration_s * speed_mps
    chainage, z_up = synthesise_ore_profile(max(length_m, 200.0), track=track,
                                            seed=seed).sample_uniform(spacing_m, length_m)
    relative_s = SpeedSchedule(speed_mps).time_at(chainage)
    stamps = int(origin_ns) + np.round(relative_s * 1e9).astype(np.int64)
    return Profile(stamps, chainage, z_up)


def concatenate_profiles(*profiles):
    """Return the samples of ``profiles`` one after another (a :class:`Profile`)."""
    return Profile(*(np.concatenate([np.asarray(p[i]) for p in profiles]) for i in range(3)))


def default_vehicle():
    """Return the parameter set the nodes build from their defaults."""
    from vt_dynamics.nodes.ros_parameters import DEFAULT_DAMPING_RATIOS
    return VehicleTrackParameters.from_dict(DEFAULT_DAMPING_RATIOS)


def limits_from_node_params(node_params=None):
    """Return the engine's :class:`InputLimits` for dynamics-node parameters ``node_params``."""
    values = {name: float(value) for name, value in (node_params or {}).items()
              if name in _LIMIT_NAMES}
    return InputLimits(**values)


@dataclass
class ReferenceRun:
    """
    What the in-process engine outputs for a sample sequence fed one sample per push.

    Attributes
    ----------
    stamps_ns : numpy.ndarray
        Output stamps [ns], int64, shape (m,).
    forces_n : numpy.ndarray
        Delta Q_1..4 [N], shape (m, 4).
    source_index : numpy.ndarray
        For each output, the index of the input sample after whose push it appeared, shape (m,).
    counts : dict
        Rejection and re-synchronisation counts of the engine (kind -> count).
    outputs_after : numpy.ndarray
        Outputs produced once input i has been pushed, shape (n,).

    """

    stamps_ns: np.ndarray
    forces_n: np.ndarray
    source_index: np.ndarray
    counts: dict = field(default_factory=dict)
    outputs_after: np.ndarray = None

    @property
    def count(self):
        """Return the number of output steps."""
        return int(self.stamps_ns.size)


def reference_run(profile, params=None, rate_hz=1000.0, limits=None, engine=None):
    """
    Feed ``profile`` sample by sample to a :class:`StreamingEngine` (as the node is fed).

    Parameters
    ----------
    profile : Profile or tuple
        (stamps_ns, chainage_m, z_up_m), each shape (n,).
    params : VehicleTrackParameters, optional
        Default :func:`default_vehicle`.
    rate_hz : float
        Step rate [Hz].
    limits : InputLimits, optional
        Input limits (see :func:`limits_from_node_params`).
    engine : StreamingEngine, optional
        Continue this engine instead of a new one (``params``, ``rate_hz``, ``limits`` unused).

    Returns
    -------
    ReferenceRun

    """
    if engine is None:
        engine = StreamingEngine(params or default_vehicle(), rate_hz=rate_hz,
                                 limits=limits or InputLimits())
    stamps_in, chainage, z_up = (np.asarray(a) for a in profile)
    stamps, forces, source = [], [], []
    outputs_after = np.zeros(stamps_in.size, dtype=np.int64)
    produced = 0
    for index, (stamp, x, z) in enumerate(zip(stamps_in.tolist(), chainage.tolist(),
                                              z_up.tolist())):
        output = engine.push([stamp], [x], [z])
        n = output.stamps_ns.size
        if n:
            stamps.append(output.stamps_ns)
            forces.append(output.forces_n)
            source.append(np.full(n, index, dtype=np.int64))
            produced += n
        outputs_after[index] = produced
    if stamps:
        return ReferenceRun(np.concatenate(stamps), np.concatenate(forces),
                            np.concatenate(source), dict(engine.counts), outputs_after)
    return ReferenceRun(np.empty(0, np.int64), np.empty((0, 4)), np.empty(0, np.int64),
                        dict(engine.counts), outputs_after)


class ForceRecorder:
    """
    Compact record of one force topic: stamp [ns], force z [N], receive time [ns] per message.

    Uses typed arrays instead of message objects, so a 30-minute run at 1 kHz fits in memory.
    """

    def __init__(self, probe, topic, qos_depth=10000):
        from geometry_msgs.msg import WrenchStamped
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        self.topic = topic
        self._lock = threading.Lock()
        self._stamps = array('q')
        self._forces = array('d')
        self._receive = array('q')
        qos = QoSProfile(depth=qos_depth, reliability=ReliabilityPolicy.RELIABLE)
        self.subscription = probe.node.create_subscription(WrenchStamped, topic,
                                                           self._on_message, qos)

    def _on_message(self, message):
        receive_ns = time.monotonic_ns()
        stamp = message.header.stamp
        with self._lock:
            self._stamps.append(stamp.sec * 1_000_000_000 + stamp.nanosec)
            self._forces.append(message.wrench.force.z)
            self._receive.append(receive_ns)

    def __len__(self):
        with self._lock:
            return len(self._stamps)

    def arrays(self):
        """Return (stamps_ns int64, force_n float, receive_ns int64), each shape (n,)."""
        with self._lock:
            return (np.array(self._stamps, dtype=np.int64), np.array(self._forces),
                    np.array(self._receive, dtype=np.int64))


class HilProbe:
    """
    The in-test node of a HIL run: input publisher, four force recorders, optional diagnostics.

    Every entity is created before its ``EventsExecutor`` starts spinning in a background
    thread: creating one while that executor spins can deadlock in rclpy 7.1 (Jazzy)
    (``Node._wake_executor`` blocks against the spinning thread).

    Parameters
    ----------
    domain_id : int
        ROS domain.
    diagnostics : bool
        Also record ``/diagnostics`` in ``self.diagnostics`` (a probe ``Collector``).
    localhost : bool
        Restrict discovery of this process to localhost (as :func:`isolated_ros_env` does for
        the children).

    """

    def __init__(self, domain_id, diagnostics=False, localhost=True):
        import rclpy
        from geometry_msgs.msg import PointStamped
        from rclpy.experimental import EventsExecutor
        from vt_dynamics.testing.probe import Collector, message_class, reliable_qos
        if localhost:
            use_localhost_discovery()
        self.domain_id = int(domain_id)
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=self.domain_id)
        self._closed = False
        self.diagnostics = None
        try:
            self.node = rclpy.create_node('vt_hil_probe', context=self.context)
            self.publisher = self.node.create_publisher(PointStamped, INPUT_TOPIC,
                                                        reliable_qos())
            self.message = PointStamped()
            self.message.header.frame_id = 'track'
            self.recorders = [ForceRecorder(self, topic) for topic in FORCE_TOPICS]
            if diagnostics:
                self.diagnostics = Collector('/diagnostics')
                self.diagnostics.subscription = self.node.create_subscription(
                    message_class('diagnostic_msgs/msg/DiagnosticArray'), '/diagnostics',
                    self.diagnostics._on_message, reliable_qos(100))
            self.executor = EventsExecutor(context=self.context)
            self.executor.add_node(self.node)
            self._thread = threading.Thread(target=self._spin, name='vt_hil_probe_spin',
                                            daemon=True)
            self._thread.start()
        except BaseException:
            self.context.try_shutdown()
            raise

    def _spin(self):
        # spin_once in a loop that the thread itself leaves: shutting the EventsExecutor down
        # (or waking it) from another thread while it spins can deadlock in rclpy 7.1.
        spin_once = self.executor.spin_once
        try:
            while not self._closed:
                spin_once(timeout_sec=0.05)
        except Exception:  # noqa: B902 - shutdown while spinning raises various rclpy errors
            if not self._closed:
                raise

    def wait_until(self, predicate, timeout_s=10.0, period_s=0.02):
        """Poll ``predicate()`` until true; return whether it became true in time."""
        deadline = time.monotonic() + timeout_s
        while not predicate():
            if time.monotonic() > deadline:
                return False
            time.sleep(period_s)
        return True

    def close(self):
        """Stop spinning, destroy the node and shut the context down (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._thread.join(timeout=5.0)
        try:
            self.executor.shutdown(timeout_sec=2.0)
        finally:
            try:
                self.node.destroy_node()
            finally:
                self.context.try_shutdown()


class ProcessMeter:
    """
    Sample CPU time and RSS of named processes every ``period_s`` in a background thread.

    ``series[name]`` is a list of (monotonic time [s], pid, cpu time user+system [s],
    rss [bytes]); a restarted process shows as a new pid.
    """

    def __init__(self, period_s=1.0):
        self.period_s = float(period_s)
        self.targets = {}
        self.series = {}
        self._stop = threading.Event()
        self._thread = None

    def watch(self, name, pid):
        """Measure process ``pid`` under ``name`` (replaces an earlier pid of that name)."""
        self.targets[name] = psutil.Process(pid)
        self.series.setdefault(name, [])
        self.sample_once()

    def sample_once(self):
        """Take one sample of every watched process."""
        now_s = time.monotonic()
        for name, process in list(self.targets.items()):
            try:
                with process.oneshot():
                    times = process.cpu_times()
                    rss = process.memory_info().rss
            except psutil.Error:
                continue
            self.series[name].append((now_s, process.pid, times.user + times.system, rss))

    def start(self):
        """Start sampling; returns self."""
        self._thread = threading.Thread(target=self._loop, name='process_meter', daemon=True)
        self._thread.start()
        return self

    def _loop(self):
        while not self._stop.wait(self.period_s):
            self.sample_once()

    def stop(self):
        """Take a last sample and stop."""
        self.sample_once()
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)

    def usage(self, name, since_s=None, until_s=None):
        """
        CPU and memory of ``name`` over a window (samples of its last pid only).

        Returns
        -------
        ProcessUsage

        """
        rows = [row for row in self.series.get(name, ())
                if (since_s is None or row[0] >= since_s)
                and (until_s is None or row[0] <= until_s)]
        if rows:
            rows = [row for row in rows if row[1] == rows[-1][1]]
        if len(rows) < 2:
            nan = float('nan')
            return ProcessUsage(nan, nan, nan, nan, len(rows))
        times = np.array([row[0] for row in rows])
        cpu = np.array([row[2] for row in rows])
        rss = np.array([row[3] for row in rows], dtype=float)
        cpu_percent = 100.0 * (cpu[-1] - cpu[0]) / (times[-1] - times[0])
        return ProcessUsage(cpu_percent=float(cpu_percent), rss_bytes=float(rss[-1]),
                            rss_max_bytes=float(rss.max()),
                            rss_slope_bytes_per_s=rss_slope(times, rss), samples=len(rows))


ProcessUsage = namedtuple('ProcessUsage',
                          'cpu_percent rss_bytes rss_max_bytes rss_slope_bytes_per_s samples')
ProcessUsage.__doc__ = """
CPU use over a window [%] (100 = one core), last and largest RSS [bytes], the least-squares
slope of RSS over time [bytes/s] and the number of samples."""


def rss_slope(times_s, rss_bytes, warm_up_s=0.0):
    """
    Least-squares slope of RSS over time [bytes/s], ignoring the first ``warm_up_s`` seconds.

    Parameters
    ----------
    times_s : array_like
        Sample times [s], shape (n,).
    rss_bytes : array_like
        Resident set sizes [bytes], shape (n,).
    warm_up_s : float
        Samples earlier than ``times_s[0] + warm_up_s`` are left out [s].

    Returns
    -------
    float
        NaN with fewer than 3 samples after the warm-up.

    """
    times_s = np.asarray(times_s, dtype=float)
    rss_bytes = np.asarray(rss_bytes, dtype=float)
    if times_s.size == 0:
        return float('nan')
    keep = times_s >= times_s[0] + warm_up_s
    if np.count_nonzero(keep) < 3:
        return float('nan')
    return float(np.polyfit(times_s[keep] - times_s[keep][0], rss_bytes[keep], 1)[0])


@dataclass
class HilReport:
    """
    Measurements of one HIL run (times in seconds unless named otherwise).

    Attributes
    ----------
    expected : int
        Output steps the reference engine produced (per axle).
    received : list of int
        Messages received per axle, shape (4,).
    lost : int
        Grid points missing, summed over the four axles (stamps t0 + k dt of each segment).
    duplicates, unexpected : int
        Stamps received more than once; stamps the reference never produced (all axles).
    latency : LatencyStats
        Reception of the last of the four messages of a step minus the send time of the input
        sample it depends on [s].
    jitter : JitterStats
        Receive intervals of axle 1 against the nominal period dt / pace [s].
    rtf : float
        Simulated time span of the outputs / wall time span of their reception.
    max_force_error_n : float
        Largest |received - reference| force over the matched steps [N].
    force_scale_n : float
        Largest |reference force| [N].
    usage : dict
        Process name -> :class:`ProcessUsage` over the feeding window.
    wall_s : float
        Wall time from the first send to the last reception [s].

    """

    expected: int
    received: list
    lost: int
    duplicates: int
    unexpected: int
    latency: LatencyStats
    jitter: object
    rtf: float
    max_force_error_n: float
    force_scale_n: float
    usage: dict
    wall_s: float
    pace: float = None

    def table_rows(self):
        """Return (label, value) rows of the timing table."""
        lat = self.latency
        rows = [
            ('outputs expected per axle', f'{self.expected}'),
            ('lost (stamp grid, 4 axles)', f'{self.lost}'),
            ('latency p50 / p99 / max [ms]',
             f'{lat.p50_s * 1e3:.2f} / {lat.p99_s * 1e3:.2f} / {lat.max_s * 1e3:.2f}'),
        ]
        if self.jitter is not None:
            rows.append(('output period mean / std / max dev [ms]',
                         f'{self.jitter.mean_period_s * 1e3:.3f} / '
                         f'{self.jitter.std_s * 1e3:.3f} / '
                         f'{self.jitter.max_deviation_s * 1e3:.3f}'))
        rows.append(('real-time factor', f'{self.rtf:.5f}'))
        for name, usage in self.usage.items():
            rows.append((f'{name} CPU [%] / RSS [MiB]',
                         f'{usage.cpu_percent:.1f} / {usage.rss_bytes / 2**20:.1f}'))
        return rows

    def format_table(self):
        """Return the timing table as aligned text."""
        rows = self.table_rows()
        width = max(len(label) for label, _ in rows)
        return '\n'.join(f'{label:<{width}}  {value}' for label, value in rows)


class HilRun:
    """
    The project's nodes as separate processes on an isolated domain, driven from a probe.

    Parameters
    ----------
    env : dict, optional
        Child environment (default :func:`isolated_ros_env`: a fresh domain, localhost).
    node_params : dict, optional
        ``-p`` parameters of the dynamics node (input limits go into :meth:`limits`).
    monitor : bool
        Also start the force monitor.
    monitor_params : dict, optional
        ``-p`` parameters of the force monitor.
    log_dir : path, optional
        Folder of the node logs (default a new temporary folder).
    diagnostics : bool
        Also record ``/diagnostics`` (``self.diagnostics``, a probe Collector).
    meter_period_s : float
        Period of the CPU / RSS samples [s].
    start_timeout_s : float
        Time allowed for start-up and matching [s].
    dynamics_code : str, optional
        Python code to run in place of the dynamics node (a stand-in, e.g. a plain relay that
        measures what rclpy and DDS alone cost); it must log ``ready: `` once up and
        ``of kind non_finite`` on its first NaN sample (see :meth:`handshake`).

    Notes
    -----
    Use as a context manager: on exit (also by an exception) every process is stopped
    (SIGINT, then SIGTERM, then SIGKILL of its process group) and the probe closed.

    """

    def __init__(self, env=None, node_params=None, monitor=False, monitor_params=None,
                 log_dir=None, diagnostics=False, meter_period_s=1.0, start_timeout_s=30.0,
                 dynamics_code=None):
        self.env = dict(env) if env is not None else isolated_ros_env()
        self.domain_id = int(self.env['ROS_DOMAIN_ID'])
        self.node_params = dict(node_params or {})
        self.monitor_params = dict(monitor_params or {})
        self.with_monitor = bool(monitor)
        self.with_diagnostics = bool(diagnostics)
        self.dynamics_code = dynamics_code
        self.log_dir = Path(log_dir) if log_dir is not None else Path(
            tempfile.mkdtemp(prefix='vt_hil_'))
        self.start_timeout_s = float(start_timeout_s)
        self.period_ns = rate_to_period_ns(float(self.node_params.get('rate_hz', 1000.0)))
        self.meter = ProcessMeter(meter_period_s)
        self.nodes = {}
        self.probe = None
        self.recorders = []
        self.diagnostics = None
        self.sent_ns = array('q')
        self._sent_count = 0
        self._message = None
        self._publisher = None
        self._starts = {}
        self.feed_window_s = None
        self.pace = None
        self.primer_samples = 0
        self._switch_interval = None

    # ---- life cycle ----
    def limits(self):
        """Return the engine input limits matching the dynamics node's parameters."""
        return limits_from_node_params(self.node_params)

    def start(self):
        """Start the nodes and the probe, wait for matching; returns self."""
        try:
            self.start_dynamics_node()
            if self.with_monitor:
                self._start_node('force_monitor', self.monitor_params)
            # The monitor's diagnostics say when its subscriptions have matched (see
            # wait_matched), so a run with the monitor always listens to them.
            self.probe = HilProbe(self.domain_id,
                                  diagnostics=self.with_diagnostics or self.with_monitor)
            self.recorders = self.probe.recorders
            self.diagnostics = self.probe.diagnostics
            self._publisher = self.probe.publisher
            self._message = self.probe.message
            self.wait_matched()
            self.handshake()
            self.meter.watch('probe (feeds + records)', os.getpid())
            self.meter.start()
            # The feeding thread must get the GIL back promptly from the executor thread.
            self._switch_interval = sys.getswitchinterval()
            sys.setswitchinterval(0.0005)
        except BaseException:
            self.close()
            raise
        return self

    def _start_node(self, executable, params, code=None):
        count = self._starts.get(executable, 0)
        self._starts[executable] = count + 1
        node = NodeProcess(None if code else executable, code=code, params=params or None,
                           env=self.env, log_path=self.log_dir / f'{executable}-{count}.log')
        self.nodes[executable] = node.start()
        node.wait_for_log(r'ready: ', timeout_s=self.start_timeout_s)
        self.meter.watch(executable, node.pid)
        return node

    def start_dynamics_node(self):
        """Start (or start again) the dynamics node and wait for its 'ready' line."""
        return self._start_node('dynamics_node', self.node_params, self.dynamics_code)

    def kill_dynamics_node(self, signum=9):
        """Kill the dynamics node's process group with ``signum`` (default SIGKILL)."""
        node = self.nodes['dynamics_node']
        node.send_signal(signum)
        node.wait(timeout_s=10.0)

    def wait_matched(self, timeout_s=None):
        """
        Wait until the dynamics node subscribes the probe's input and publishes every topic.

        With the monitor, also until each force topic has two subscriptions and the monitor's
        diagnostics report all four force subscriptions matched to a writer (then
        ``MATCH_SETTLE_S`` more for the writer's side). A subscription the graph lists is
        not matched yet: discovery that misses its first announcements on a loaded machine
        retries only every few seconds, and the monitor would miss the start of the run.

        Raises
        ------
        TimeoutError
            Not matched in time.

        """
        timeout_s = self.start_timeout_s if timeout_s is None else timeout_s

        def matched():
            # The monitor reads the node's batched topic; the probe the per-axle ones.
            return (self._publisher.get_subscription_count() >= 1
                    and all(r.subscription.get_publisher_count() >= 1 for r in self.recorders)
                    and all(self.probe.node.count_subscribers(topic) >= 1
                            for topic in FORCE_TOPICS)
                    and (not self.with_monitor
                         or self.probe.node.count_subscribers(BATCH_TOPIC) >= 1))
        if not self.probe.wait_until(matched, timeout_s=timeout_s):
            raise TimeoutError(f'nodes did not match the probe within {timeout_s} s on '
                               f'domain {self.domain_id}')
        if self.with_monitor:
            if not self.probe.wait_until(self._monitor_matched, timeout_s=timeout_s):
                raise TimeoutError(f'the force monitor did not match the dynamics node within '
                                   f'{timeout_s} s on domain {self.domain_id}')
            time.sleep(MATCH_SETTLE_S)

    def _monitor_matched(self):
        values = latest_status_values(self.diagnostics.messages(), 'force_monitor: stream')
        return values is not None and values.get('matched_topics', '0') != '0' \
            and values.get('matched_topics') == values.get('subscribed_topics')

    def handshake(self, timeout_s=None):
        """
        Make sure the dynamics node receives the probe's samples before the profile starts.

        Matching seen from the probe's writer is one-sided: the node's reader may match the
        writer later and then drop what was sent before (volatile durability). So NaN
        samples (rejected and counted as ``non_finite``, no other effect on the engine) go
        out every 20 ms until the node logs its warning about them. Their number is in
        :attr:`primer_samples` (the node counts those sent after its reader matched).

        Raises
        ------
        TimeoutError
            The node never logged the warning.

        """
        timeout_s = self.start_timeout_s if timeout_s is None else timeout_s
        node = self.nodes['dynamics_node']
        message = self._message
        deadline = time.monotonic() + timeout_s
        while 'of kind non_finite' not in node.log_text():
            if time.monotonic() > deadline or not node.is_running():
                raise TimeoutError(f'the dynamics node did not receive samples from the probe '
                                   f'within {timeout_s} s (log {node.log_path})')
            message.header.stamp.sec, message.header.stamp.nanosec = 0, 0
            message.point.x = message.point.z = float('nan')
            self._publisher.publish(message)
            self.primer_samples += 1
            time.sleep(0.02)

    def close(self):
        """Stop every process, then close the probe (idempotent)."""
        if self._switch_interval is not None:
            sys.setswitchinterval(self._switch_interval)
            self._switch_interval = None
        self.meter.stop()
        try:
            # Processes first: with no traffic left the probe's executor shuts down promptly.
            for node in self.nodes.values():
                node.stop()
        finally:
            if self.probe is not None:
                self.probe.close()

    def __enter__(self):
        return self.start()

    def __exit__(self, exc_type, exc, traceback):
        self.close()
        return False

    # ---- feeding ----
    def send(self, stamp_ns, chainage_m, z_up_m):
        """Publish one sample and record its send time (``time.monotonic_ns``)."""
        message = self._message
        message.header.stamp.sec, message.header.stamp.nanosec = divmod(int(stamp_ns),
                                                                        1_000_000_000)
        message.point.x = float(chainage_m)
        message.point.z = float(z_up_m)
        self.sent_ns.append(time.monotonic_ns())
        self._publisher.publish(message)
        self._sent_count += 1

    def feed(self, profile, pace=1.0, outputs_after=None, chunk_samples=CHUNK_SAMPLES,
             timeout_s=30.0):
        """
        Send the samples of ``profile`` at a pace, or flow-controlled.

        Parameters
        ----------
        profile : Profile or tuple
            (stamps_ns, chainage_m, z_up_m), each shape (n,).
        pace : float or None
            Sample i goes out ``(t_i - t_0) / pace`` after the first (1.0 = real time). None:
            flow control, ``chunk_samples`` at a time, each chunk followed by a wait until
            every axle has the outputs ``outputs_after`` (per-sample cumulative count of
            output steps since the start of this run, e.g. from
            :attr:`ReferenceRun.outputs_after`) says.
        outputs_after : array_like of int, optional
            Required with ``pace=None``, shape (n,).
        chunk_samples : int
            Samples per chunk with ``pace=None``.
        timeout_s : float
            Time allowed per chunk with ``pace=None`` [s].

        """
        stamps, chainage, z_up = (np.asarray(a) for a in profile)
        stamps_list, x_list, z_list = stamps.tolist(), chainage.tolist(), z_up.tolist()
        started_s = time.monotonic()
        self.pace = pace
        if pace is None:
            if outputs_after is None:
                raise ValueError('outputs_after is required for flow control (pace=None)')
            outputs_after = np.asarray(outputs_after)
            for begin in range(0, len(stamps_list), chunk_samples):
                end = min(begin + chunk_samples, len(stamps_list))
                for i in range(begin, end):
                    self.send(stamps_list[i], x_list[i], z_list[i])
                due = int(outputs_after[end - 1])
                if begin == 0 or due == int(outputs_after[begin - 1]):
                    # No outputs to wait for (rejections, re-synchronisation): wait for the
                    # node's reader to acknowledge instead (slower: heartbeat period), so the
                    # keep-last queues cannot overrun.
                    self._wait_acked(timeout_s)
                self.wait_for_outputs(due, timeout_s=timeout_s)
        else:
            if not (math.isfinite(pace) and pace > 0.0):
                raise ValueError(f'pace = {pace!r} must be a positive finite number or None')
            first = stamps_list[0] if stamps_list else 0
            start_ns = time.monotonic_ns()
            for stamp, x, z in zip(stamps_list, x_list, z_list):
                due_ns = start_ns + int((stamp - first) / pace)
                delay_ns = due_ns - time.monotonic_ns()
                if delay_ns > 0:
                    time.sleep(delay_ns * 1e-9)
                self.send(stamp, x, z)
        window = (started_s, time.monotonic())
        if self.feed_window_s is None:
            self.feed_window_s = window
        else:
            self.feed_window_s = (self.feed_window_s[0], window[1])

    def _wait_acked(self, timeout_s):
        from rclpy.duration import Duration
        if not self._publisher.wait_for_all_acked(Duration(seconds=timeout_s)):
            raise TimeoutError(f'the dynamics node did not acknowledge the samples within '
                               f'{timeout_s} s')

    def pause(self, duration_s):
        """Send nothing for ``duration_s`` [s]."""
        time.sleep(duration_s)

    def wait_for_outputs(self, count, timeout_s=30.0):
        """
        Wait until every axle has received ``count`` messages.

        Raises
        ------
        TimeoutError
            With the per-axle counts.

        """
        ok = self.probe.wait_until(lambda: all(len(r) >= count for r in self.recorders),
                                   timeout_s=timeout_s, period_s=0.005)
        if not ok:
            raise TimeoutError(f'expected {count} outputs per axle within {timeout_s} s, got '
                               f'{[len(r) for r in self.recorders]}')

    # ---- results ----
    def received(self):
        """
        Return what arrived: per-axle (stamps_ns, force_n, receive_ns), in arrival order.

        Returns
        -------
        list of tuple
            Four tuples of arrays, each shape (n_axle,).

        """
        return [recorder.arrays() for recorder in self.recorders]

    def received_forces(self):
        """
        Return (stamps_ns shape (n,), forces [N] shape (n, 4)) when all axles got the same.

        Raises
        ------
        AssertionError
            The axles received different stamp sequences.

        """
        axes = self.received()
        for stamps, _, _ in axes[1:]:
            np.testing.assert_array_equal(stamps, axes[0][0])
        return axes[0][0], np.column_stack([force for _, force, _ in axes])

    def report(self, reference, first_input=0):
        """
        Measure the run against ``reference`` (the engine fed the same samples).

        Parameters
        ----------
        reference : ReferenceRun
            Of the samples sent from input ``first_input`` of this run on.
        first_input : int
            Index in this run's send record of the reference's input 0.

        Returns
        -------
        HilReport

        """
        self.meter.sample_once()
        axes = self.received()
        expected = reference.stamps_ns
        send_ns = np.frombuffer(self.sent_ns, dtype=np.int64)[first_input:]
        lost = duplicates = unexpected = 0
        arrival = np.full((expected.size, 4), np.iinfo(np.int64).max, dtype=np.int64)
        max_error = 0.0
        for axle, (stamps, forces, receive) in enumerate(axes):
            lost += grid_loss(stamps, expected, self.period_ns)
            _, counts = np.unique(stamps, return_counts=True)
            duplicates += int(np.sum(counts - 1))
            unexpected += int(np.count_nonzero(~np.isin(stamps, expected)))
            order = np.argsort(stamps, kind='stable')
            position = np.searchsorted(stamps[order], expected)
            position = np.minimum(position, max(stamps.size - 1, 0))
            if stamps.size:
                found = stamps[order][position] == expected
                rows = order[position[found]]
                arrival[found, axle] = receive[rows]
                if found.any():
                    error = np.abs(forces[rows] - reference.forces_n[found, axle])
                    max_error = max(max_error, float(error.max()))
        complete = np.all(arrival != np.iinfo(np.int64).max, axis=1)
        latency_s = (arrival.max(axis=1)[complete]
                     - send_ns[reference.source_index[complete]]).astype(float) * 1e-9
        if latency_s.size:
            latency = LatencyStats(
                count=int(latency_s.size), unmatched=int(expected.size - latency_s.size),
                p50_s=float(np.percentile(latency_s, 50)),
                p99_s=float(np.percentile(latency_s, 99)), max_s=float(latency_s.max()),
                mean_s=float(latency_s.mean()))
        else:
            nan = float('nan')
            latency = LatencyStats(0, int(expected.size), nan, nan, nan, nan)
        stamps_1, _, receive_1 = axes[0]
        jitter = rtf = None
        pace = self.pace
        if stamps_1.size >= 2:
            nominal = self.period_ns * 1e-9 / pace if pace else None
            jitter = period_jitter(receive_1, nominal)
            rtf = real_time_factor(stamps_1, receive_1)
        first_send = send_ns[0] if send_ns.size else 0
        last_receive = max((int(r.max()) for _, _, r in axes if r.size), default=first_send)
        window = self.feed_window_s or (None, None)
        usage = {name: self.meter.usage(name, window[0], None) for name in self.meter.series}
        return HilReport(
            expected=int(expected.size), received=[int(a[0].size) for a in axes], lost=lost,
            duplicates=duplicates, unexpected=unexpected, latency=latency, jitter=jitter,
            rtf=float('nan') if rtf is None else rtf, max_force_error_n=max_error,
            force_scale_n=float(np.abs(reference.forces_n).max()) if expected.size else 0.0,
            usage=usage, wall_s=(last_receive - int(first_send)) * 1e-9, pace=pace)


def grid_loss(stamps_ns, expected_ns, period_ns):
    """
    Missing grid points of ``stamps_ns`` over the segments of ``expected_ns``.

    Each run of consecutive expected stamps (step ``period_ns``) is a grid t0 + k dt checked
    with :func:`count_loss`.

    Parameters
    ----------
    stamps_ns : array_like of int
        Received stamps [ns], shape (n,).
    expected_ns : array_like of int
        Stamps the reference produced [ns], increasing, shape (m,).
    period_ns : int
        Grid step [ns].

    Returns
    -------
    int

    """
    stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
    expected_ns = np.asarray(expected_ns, dtype=np.int64)
    if expected_ns.size == 0:
        return 0
    breaks = np.flatnonzero(np.diff(expected_ns) != period_ns) + 1
    missing = 0
    for segment in np.split(expected_ns, breaks):
        first, last = int(segment[0]), int(segment[-1])
        inside = stamps_ns[(stamps_ns >= first) & (stamps_ns <= last)]
        missing += count_loss(inside, first, period_ns, segment.size).missing
    return missing


def run_hil(profile, pace=1.0, node_params=None, monitor=True, params=None, env=None,
            log_dir=None, settle_timeout_s=30.0):
    """
    Run ``profile`` through the nodes at ``pace`` and return the :class:`HilReport`.

    Parameters
    ----------
    profile : Profile
        Samples to send.
    pace : float
        1.0 = real time.
    node_params : dict, optional
        Dynamics-node parameters.
    monitor : bool
        Also run the force monitor (its CPU and RSS are reported).
    params : VehicleTrackParameters, optional
        Parameters of the reference engine (default those of the nodes' defaults).
    env, log_dir
        See :class:`HilRun`.
    settle_timeout_s : float
        Time allowed after the last send for the outputs to arrive [s].

    Returns
    -------
    tuple
        (HilReport, ReferenceRun, received per axle as in :meth:`HilRun.received`).

    """
    node_params = dict(node_params or {})
    reference = reference_run(profile, params=params,
                              rate_hz=float(node_params.get('rate_hz', 1000.0)),
                              limits=limits_from_node_params(node_params))
    with HilRun(env=env, node_params=node_params, monitor=monitor, log_dir=log_dir) as run:
        run.feed(profile, pace=pace)
        try:
            run.wait_for_outputs(reference.count, timeout_s=settle_timeout_s)
        except TimeoutError:
            pass  # reported as loss
        report = run.report(reference)
        return report, reference, run.received()
