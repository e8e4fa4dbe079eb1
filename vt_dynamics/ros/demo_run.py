"""
The demo's runtime: the live chain source -> dynamics node -> force monitor, and its listener.

:func:`run_demo` starts ``irregularity_source``, ``dynamics_node`` and ``force_monitor`` as
separate processes on one ROS domain, listens to the forces, the monitor's RMS topics, its
state topic and ``/diagnostics`` from an rclpy node of its own (:class:`DemoListener`), calls
the caller's ``draw`` every second, and ends after ``duration_s`` of simulated running (force
stamps), on Ctrl-C or SIGTERM; the children get SIGINT, then SIGTERM, then SIGKILL. Then it
writes ``demo_report.png`` (force traces and PSDs per axle) and ``demo_summary.json`` into the
output folder, both atomically (:func:`write_demo_outputs`). ``vt-dynamics demo``
(:mod:`vt_dynamics.cli.demo_command`) checks the options, prints the table and the results.
"""

from dataclasses import dataclass
import json
import math
import os
import signal
import subprocess
import time

import numpy as np

from vt_dynamics import contract
from vt_dynamics.analysis.measure import count_loss, state_group, state_values, status_values
from vt_dynamics.analysis.run_report import write_force_report
from vt_dynamics.files import atomic_write
from vt_dynamics.ros.background import InProcessNode, reliable_qos
from vt_dynamics.ros.domain import isolated_ros_env, use_localhost_discovery
from vt_dynamics.ros.launch_plan import config_file, LOSSLESS_PARAMS
from vt_dynamics.ros.processes import NodeProcess

FORCE_TOPICS = contract.BAG_FORCE_TOPICS
#: Time allowed for the processes to start and discover each other [s].
STARTUP_TIMEOUT_S = 30.0
REPORT_NAME = 'demo_report.png'
SUMMARY_NAME = 'demo_summary.json'
LEVEL_NAMES = {0: 'OK', 1: 'WARN', 2: 'ERROR', 3: 'STALE'}


class DemoError(RuntimeError):
    """The demo cannot go on (a node died, nothing connected, nothing received)."""


@dataclass(frozen=True)
class DemoSettings:
    """What the demo runs (the checked options of ``vt-dynamics demo``)."""

    #: Simulated running [s].
    duration_s: float
    #: Vehicle speed [km/h].
    speed_kmh: float
    #: ORE track level, ``'low'`` or ``'high'``.
    track: str
    #: Pace against the wall clock (1 = real time).
    time_scale: float
    #: Output folder (the report, the summary and ``logs/``).
    out_dir: str
    #: Set the monitor's advice on the node after this many simulated seconds (None: never).
    apply_advice_at_s: float = None
    #: The lossless chain (``config/lossless.yaml`` for every node).
    lossless: bool = False
    #: Serve the topics to the Foxglove app on this port (None: no view).
    view_port: int = None
    #: ROS domain of the chain (None: the environment's).
    domain_id: int = None
    #: Folder of ``vt-dynamics secure init``: the chain over TLS with a discovery server.
    secure_dir: str = None

    def log(self, name):
        """Return the log file of one process."""
        return os.path.join(self.out_dir, 'logs', f'{name}.log')


class DemoListener(InProcessNode):
    """An rclpy node in its own context recording forces, RMS, state and diagnostics."""

    def __init__(self, domain_id):
        self.forces = [[] for _ in FORCE_TOPICS]
        self.first_receive_ns = None
        self.last_receive_ns = None
        self.rms = {}
        self.statuses = {}
        self.monitor_state = {}
        super().__init__(domain_id, 'vt_demo', executor='events', localhost=False)

    def create_entities(self, node):
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import WrenchStamped
        from std_msgs.msg import Float64MultiArray
        self._force_subscriptions = [
            node.create_subscription(WrenchStamped, topic, self._force_callback(index),
                                     reliable_qos(10000))
            for index, topic in enumerate(FORCE_TOPICS)]
        for index, topic in enumerate(contract.RMS_TOPICS):
            node.create_subscription(WrenchStamped, contract.absolute(topic),
                                     self._rms_callback(index + 1), 10)
        # The table shows the statuses in words (diagnostics are for people); what the run
        # waits on is on the monitor's typed state topic.
        node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS_TOPIC,
                                 self._on_diagnostics, 50)
        node.create_subscription(Float64MultiArray,
                                 contract.state_topic(contract.MONITOR_NODE_NAME),
                                 self._on_monitor_state, reliable_qos(1))

    def _force_callback(self, index):
        records = self.forces[index]

        def on_force(message):
            stamp = message.header.stamp
            records.append((contract.stamp_to_ns(stamp), message.wrench.force.z))
            now_ns = time.monotonic_ns()
            if self.first_receive_ns is None:
                self.first_receive_ns = now_ns
            self.last_receive_ns = now_ns
        return on_force

    def _rms_callback(self, axle):
        def on_rms(message):
            self.rms[axle] = message.wrench.force.z
        return on_rms

    def _on_diagnostics(self, message):
        for status in message.status:
            self.statuses[status.name] = (status.level[0] if isinstance(status.level, bytes)
                                          else int(status.level), status.message,
                                          status_values(status))

    def _on_monitor_state(self, message):
        self.monitor_state = state_values(message)

    def connected(self):
        """
        Tell whether the listener and the monitor have matched every force topic's writer.

        The graph lists a subscription before it is matched, and a discovery announcement
        missed on a loaded machine is repeated only every few seconds: the source must not
        start before both are matched, or they miss the start of the run.
        """
        if not all(subscription.get_publisher_count() >= 1
                   for subscription in self._force_subscriptions):
            return False
        stream = state_group(self.monitor_state, 'stream')
        return stream.get(contract.MATCHED_TOPICS, 0) > 0 \
            and stream.get(contract.MATCHED_TOPICS) == stream.get(contract.SUBSCRIBED_TOPICS)

    def status(self, suffix):
        """Return (level, message, values) of the latest status named ``'*: suffix'``, or None."""
        for name, value in self.statuses.items():
            if name.endswith(f': {suffix}'):
                return value
        return None

    def progress(self):
        """Return (simulated s, real-time factor) of the forces received so far."""
        records = self.forces[0]
        if len(records) < 2 or self.first_receive_ns is None:
            return 0.0, math.nan
        sim_s = (records[-1][0] - records[0][0]) * 1e-9
        wall_s = (self.last_receive_ns - self.first_receive_ns) * 1e-9
        return sim_s, sim_s / wall_s if wall_s > 0 else math.nan


def float_value(values, key):
    """Return a status value as a float (NaN when missing or not a number)."""
    try:
        return float(values.get(key, 'nan'))
    except (TypeError, ValueError):
        return math.nan


def _raise_keyboard_interrupt(signum, frame):
    raise KeyboardInterrupt


def check_alive(children):
    """Raise :class:`DemoError` naming the first child that exited, with its last log lines."""
    for child in children:
        if child.process is not None and not child.is_running():
            tail = ' | '.join(child.log_text().strip().splitlines()[-3:])
            raise DemoError(f'{os.path.basename(child.command[0])} exited with '
                            f'{child.process.returncode}: {tail}')


class _Advice:
    """``vt-dynamics apply-advice`` once the simulated time reaches ``apply_advice_at_s``."""

    def __init__(self, settings, env, report):
        self.settings, self.env, self.report = settings, env, report
        self.process = None
        self.reported = False

    def update(self, sim_s):
        """Start apply-advice once it is time; report its result once it ended."""
        if self.settings.apply_advice_at_s is None:
            return
        if self.process is None:
            if sim_s >= self.settings.apply_advice_at_s:
                self.report(f'at {sim_s:.1f} s: applying the advised primary damping ...')
                self.process = NodeProcess('vt-dynamics', ['apply-advice', '--timeout', '30'],
                                           env=self.env,
                                           log_path=self.settings.log('apply_advice')).start()
            return
        if not self.reported and not self.process.is_running():
            lines = [line for line in self.process.log_text().splitlines() if line.strip()]
            self.report(lines[-1] if lines else 'apply-advice ended without output')
            self.reported = True

    def finish(self, sim_s):
        """Let a running apply-advice end within the run it was asked for."""
        if self.process is not None and self.process.is_running():
            try:
                self.process.wait(timeout_s=40.0)
            except subprocess.TimeoutExpired:
                self.report('apply-advice did not finish within 40 s: stopped')
            self.update(sim_s)

    def stop(self):
        """Stop apply-advice if it runs."""
        if self.process is not None:
            self.process.stop()


def _secure_envs(env, settings):
    """
    Return the chain's environment over TLS and the discovery server's process (not started).

    The demo runs on the folder's first host, the server's. This process's own participants
    (the listener, the view) take the same client profile through ``os.environ``, read when
    rclpy creates the first one.
    """
    from vt_dynamics.ros.secure_setup import (CLEARED_VARIABLES, load_secure_dir, secure_env,
                                              server_env)
    host = load_secure_dir(settings.secure_dir)['server_host']
    client = secure_env(env, settings.secure_dir, host)
    for name in CLEARED_VARIABLES:
        os.environ.pop(name, None)
    for name in ('FASTRTPS_DEFAULT_PROFILES_FILE', 'ROS_AUTOMATIC_DISCOVERY_RANGE'):
        os.environ[name] = client[name]
    server = NodeProcess('vt-dynamics', ['secure', 'server', str(settings.secure_dir)],
                         env=server_env(env, settings.secure_dir),
                         log_path=settings.log('discovery_server'))
    return client, server


class _DemoRun:
    """The processes, the listener and the optional view of one demo."""

    def __init__(self, settings, report):
        self.settings, self.report = settings, report
        use_localhost_discovery()
        self.env = isolated_ros_env(settings.domain_id)
        server = None
        if settings.secure_dir is not None:
            self.env, server = _secure_envs(self.env, settings)
        self.listener = None
        self.view = None
        self.advice = _Advice(settings, self.env, report)
        self.monitor, self.dynamics, self.source = self._processes()
        self.children = [self.monitor, self.dynamics]
        if server is not None:
            self.children.insert(0, server)

    def _processes(self):
        settings, env = self.settings, self.env
        speed_mps = settings.speed_kmh / 3.6
        # --lossless: the one parameters file of the lossless chain, for every node.
        params_file = config_file(LOSSLESS_PARAMS) if settings.lossless else None
        # The speed is known here, so the monitor's prediction starts with the monitor
        # instead of waiting for the dynamics node's speed topic.
        monitor = NodeProcess('force_monitor', env=env, log_path=settings.log('force_monitor'),
                              params_file=params_file,
                              params={'track': settings.track, 'speed_mps': speed_mps})
        dynamics = NodeProcess('dynamics_node', env=env, log_path=settings.log('dynamics_node'),
                               params_file=params_file)
        source = NodeProcess(
            'irregularity_source', env=env, log_path=settings.log('irregularity_source'),
            params_file=params_file,
            params={'track': settings.track, 'speed_mps': speed_mps,
                    'time_scale': settings.time_scale, 'wait_for_subscribers': 1,
                    'length_m': speed_mps * (settings.duration_s + 10.0) + 50.0})
        return monitor, dynamics, source

    def start(self):
        """Start the view, the monitor and the node; the source once both are connected."""
        settings = self.settings
        if settings.view_port is not None:
            from vt_dynamics.ros.foxglove_view import start_view
            self.view = start_view('127.0.0.1', settings.view_port, '/', settings.domain_id)
            self.view.start_pumping()
            self.report(f'Foxglove: open {self.view.url} in the Foxglove app (layout: '
                        'config/foxglove_layout.json)')
        for child in self.children:
            child.start()
        self.listener = DemoListener(settings.domain_id)
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        while not self.listener.connected():
            check_alive(self.children)
            if time.monotonic() > deadline:
                raise DemoError(f'the nodes did not connect within {STARTUP_TIMEOUT_S:g} s '
                                f'(logs in {os.path.join(settings.out_dir, "logs")})')
            time.sleep(0.1)
        self.children.insert(0, self.source)
        self.source.start()

    def run(self, wall_start, draw):
        """Draw every second until the simulated duration (or the wall-time bound)."""
        settings = self.settings
        wall_limit_s = settings.duration_s / settings.time_scale * 3.0 + STARTUP_TIMEOUT_S
        while True:
            time.sleep(1.0)
            check_alive(self.children)
            draw(self.listener, time.monotonic() - wall_start)
            sim_s, _ = self.listener.progress()
            self.advice.update(sim_s)
            if sim_s >= settings.duration_s:
                break
            if time.monotonic() - wall_start > wall_limit_s:
                self.report(f'warning: only {sim_s:.1f} s simulated within {wall_limit_s:.0f} s '
                            'of wall time (the chain is slower than the requested pace)')
                break
        self.advice.finish(sim_s)
        self.source.stop()
        time.sleep(1.5)  # one more diagnostics period with the final statistics

    def close(self):
        """Stop every child, the listener and the view (printing the view's summary)."""
        for child in self.children:
            child.stop()
        self.advice.stop()
        if self.listener is not None:
            self.listener.close()
        if self.view is not None:
            self.view.close()
            self.report(self.view.summary_line())


@dataclass(frozen=True)
class DemoResult:
    """What a demo wrote: its files and whether it was interrupted."""

    png_path: str
    summary_path: str
    interrupted: bool


def run_demo(settings, draw, report):
    """
    Run the demo; return a :class:`DemoResult`.

    Parameters
    ----------
    settings : DemoSettings
        The run.
    draw : callable
        ``draw(listener, wall_s)`` once a second (the live table).
    report : callable
        Called with each line to show (the view's URL, apply-advice's result, warnings).

    Raises
    ------
    DemoError
        A node exited, the nodes did not connect, or no force arrived.

    """
    os.makedirs(os.path.join(settings.out_dir, 'logs'), exist_ok=True)
    demo = _DemoRun(settings, report)
    interrupted = False
    previous_handler = signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)
    wall_start = time.monotonic()
    try:
        demo.start()
        demo.run(wall_start, draw)
    except KeyboardInterrupt:
        interrupted = True
        report('\ninterrupted: stopping the nodes')
    finally:
        signal.signal(signal.SIGTERM, previous_handler)
        demo.close()
    wall_s = time.monotonic() - wall_start
    listener = demo.listener
    if listener is None or len(listener.forces[0]) < 2:
        raise DemoError('no wheel forces were received; see the logs in '
                        f'{os.path.join(settings.out_dir, "logs")}')
    png_path, summary_path = write_demo_outputs(listener, settings, wall_s, interrupted)
    return DemoResult(png_path, summary_path, interrupted)


def _loss(records):
    if len(records) < 2:
        return {contract.RECEIVED: len(records), 'missing': 0, 'duplicates': 0}
    stamps = np.array([stamp for stamp, _ in records], dtype=np.int64)
    period = int(np.median(np.diff(stamps)))
    report = count_loss(stamps, int(stamps[0]), max(period, 1))
    return {contract.RECEIVED: report.received, 'missing': report.missing,
            'duplicates': report.duplicates, 'period_ns': period}


def _axle_summary(listener, axle, forces, axle_records):
    status = listener.status(f'axle {axle}')
    level, message, values = status if status else (3, 'no diagnostics', {})
    rms = math.sqrt(float(np.mean(np.square(forces)))) if forces.size else math.nan
    return {
        'axle': axle, 'samples': int(forces.size), 'rms_demo_n': rms,
        contract.RMS_WINDOW: listener.rms.get(axle, math.nan),
        contract.RMS_RUN: float_value(values, contract.RMS_RUN),
        contract.PREDICTED_SIGMA: float_value(values, contract.PREDICTED_SIGMA),
        'ratio': float_value(values, 'ratio'),
        'max_abs_n': float_value(values, 'max_abs_n'),
        'max_total_force_n': float_value(values, 'max_total_force_n'),
        'best_primary_damping_ratio': float_value(values, 'best_primary_damping_ratio'),
        'level': LEVEL_NAMES.get(level, str(level)), 'message': message,
        'loss': _loss(axle_records)}


def _status_summary(status):
    if not status:
        return None
    return {'level': LEVEL_NAMES.get(status[0], str(status[0])), 'message': status[1],
            **status[2]}


def write_demo_outputs(listener, settings, wall_s, interrupted):
    """Write the PNG report and the JSON summary; return their paths."""
    records = [list(axle_records) for axle_records in listener.forces]
    origin_ns = min(axle_records[0][0] for axle_records in records if axle_records)
    traces, axles = [], []
    for axle, axle_records in enumerate(records, start=1):
        stamps = np.array([stamp for stamp, _ in axle_records], dtype=np.int64)
        forces = np.array([force for _, force in axle_records], dtype=float)
        traces.append(((stamps - origin_ns) * 1e-9, forces))
        axles.append(_axle_summary(listener, axle, forces, axle_records))
    sigma = [entry[contract.PREDICTED_SIGMA] for entry in axles]
    sim_s, rtf = listener.progress()
    title = (f'vt_dynamics live demo: {settings.speed_kmh:g} km/h, ORE {settings.track} track, '
             f'{sim_s:.1f} s simulated (time scale {settings.time_scale:g})')
    png_path = os.path.join(settings.out_dir, REPORT_NAME)
    write_force_report(png_path, traces, sigma, title)
    summary = {
        'speed_kmh': settings.speed_kmh, 'track': settings.track,
        'time_scale': settings.time_scale, 'simulated_s': sim_s, 'wall_s': wall_s,
        'real_time_factor': rtf, 'domain_id': settings.domain_id, 'interrupted': interrupted,
        'report_png': REPORT_NAME, 'axles': axles,
        'monitor_stream': _status_summary(listener.status('stream')),
        'dynamics_input_stream': _status_summary(listener.status('input stream')),
    }
    summary_path = os.path.join(settings.out_dir, SUMMARY_NAME)
    text = json.dumps(_finite_or_none(summary), indent=2, default=_json_default)
    atomic_write(summary_path, (text + '\n').encode('utf-8'))
    return png_path, summary_path


def _json_default(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return str(value)


def _finite_or_none(value):
    """Replace NaN and infinities by None (strict JSON) throughout a nested structure."""
    if isinstance(value, dict):
        return {key: _finite_or_none(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_or_none(item) for item in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
