"""
The ``demo`` subcommand: the live chain source -> dynamics node -> force monitor, on screen.

Starts ``irregularity_source``, ``dynamics_node`` and ``force_monitor`` as separate processes
on one ROS domain (``$ROS_DOMAIN_ID`` if set, else a random one of
``$VT_DYNAMICS_TEST_DOMAINS`` / 1-100, printed so other terminals can join with
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``), listens to the forces, the monitor's RMS topics
and ``/diagnostics`` from an rclpy node of its own, and refreshes a table every second (in
place with ANSI codes on a terminal, plain lines otherwise). It ends after ``--duration``
seconds of simulated running (force stamps), on Ctrl-C or SIGTERM; the children get SIGINT,
then SIGTERM, then SIGKILL. Then it writes ``demo_report.png`` (force traces and PSDs per
axle) and ``demo_summary.json`` into ``--out``, both atomically, and the node logs into
``--out/logs``. With ``--view`` it also forwards the vehicle's topics to the Foxglove app
(``vt-dynamics view`` in the same process, the ``[viewer]`` extra) and prints its ws:// URL.
"""

import json
import math
import os
import random
import signal
import subprocess
import sys
import time

import numpy as np

from vt_dynamics import contract
from vt_dynamics.analysis.measure import state_group, state_values
from vt_dynamics.analysis.run_report import atomic_write_bytes, write_force_report
from vt_dynamics.cli.main import CliError
from vt_dynamics.ros.background import InProcessNode, reliable_qos

DEFAULT_OUT_DIR = os.path.join('out', 'demo')
FORCE_TOPICS = contract.BAG_FORCE_TOPICS
#: Largest speed the dynamics node accepts by default (max_speed_mps 120 m/s) [km/h].
MAX_SPEED_KMH = 120.0 * 3.6
#: Time allowed for the processes to start and discover each other [s].
STARTUP_TIMEOUT_S = 30.0
REPORT_NAME = 'demo_report.png'
SUMMARY_NAME = 'demo_summary.json'


def register(subparsers):
    """Add the ``demo`` subcommand."""
    parser = subparsers.add_parser(
        'demo', help='run source, dynamics node and force monitor live; PNG report',
        description='Live demo: irregularity source -> dynamics node -> force monitor as '
                    'separate processes, a live table, and a PNG report at the end.')
    parser.add_argument('--duration', default='60', metavar='S',
                        help='simulated seconds of running (default 60)')
    parser.add_argument('--speed-kmh', default='250', metavar='KMH',
                        help='vehicle speed [km/h] (default 250)')
    parser.add_argument('--track', default='low', help='ORE track level: low or high')
    parser.add_argument('--time-scale', default='1.0', metavar='X',
                        help='pace against the wall clock (1 = real time)')
    parser.add_argument('--out', default=DEFAULT_OUT_DIR,
                        help=f'output folder (default {DEFAULT_OUT_DIR})')
    parser.add_argument('--apply-advice-at', type=float, default=None, metavar='S',
                        help="after S simulated seconds, set the monitor's advised primary "
                             'damping on the running node (vt-dynamics apply-advice) and '
                             'watch the prediction and the RMS follow')
    parser.add_argument('--lossless', action='store_true',
                        help='the lossless chain: every data stream KEEP_ALL and reliable '
                             '(config/lossless.yaml for every node)')
    parser.add_argument('--estimate', action='store_true',
                        help='instead: simulated sensor accelerations (noise, bias) replayed '
                             'live into track_estimator; report of estimate vs truth')
    parser.add_argument('--view', action='store_true',
                        help='also serve the topics to the Foxglove app (ws://127.0.0.1:PORT, '
                             'the [viewer] extra; see vt-dynamics view)')
    parser.add_argument('--view-port', type=int, default=8765, metavar='PORT',
                        help='WebSocket port of --view (default 8765; 0: any free port)')
    parser.set_defaults(func=run_demo)


def _positive(name, text, upper=math.inf):
    try:
        value = float(text)
    except ValueError:
        raise CliError(f'{name} = {text!r} is not a number') from None
    if not (math.isfinite(value) and 0.0 < value <= upper):
        bound = '' if math.isinf(upper) else f' and <= {upper:g}'
        raise CliError(f'{name} = {text!r} must be > 0{bound}')
    return value


def _domain_id():
    from vt_dynamics.ros.domain import domain_range
    text = os.environ.get('ROS_DOMAIN_ID')
    if text:
        try:
            domain = int(text)
        except ValueError:
            raise CliError(f'ROS_DOMAIN_ID = {text!r} is not an integer') from None
        if not 0 <= domain <= 101:
            raise CliError(f'ROS_DOMAIN_ID = {text!r} must be in 0..101')
        return domain, 'from ROS_DOMAIN_ID'
    return random.choice(list(domain_range())), 'isolated'


class DemoListener(InProcessNode):
    """An rclpy node in its own context recording forces, RMS and diagnostics."""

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
                                          {pair.key: pair.value for pair in status.values})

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


def _float(values, key):
    try:
        return float(values.get(key, 'nan'))
    except (TypeError, ValueError):
        return math.nan


LEVEL_NAMES = {0: 'OK', 1: 'WARN', 2: 'ERROR', 3: 'STALE'}


def _table(listener, speed_kmh, track, wall_s):
    lines = [f'vt-dynamics demo: {speed_kmh:g} km/h, ORE {track}, wall {wall_s:.0f} s',
             f'{"axle":>4} {"RMS win [N]":>12} {"RMS run [N]":>12} {"sigma [N]":>10} '
             f'{"ratio":>6} {"max|dQ| [N]":>12} status']
    for axle in range(1, 5):
        status = listener.status(f'axle {axle}')
        level, message, values = status if status else (3, 'no diagnostics yet', {})
        lines.append(
            f'{axle:>4} {listener.rms.get(axle, math.nan):>12.1f} '
            f'{_float(values, "rms_run_n"):>12.1f} {_float(values, "predicted_sigma_n"):>10.1f} '
            f'{_float(values, "ratio"):>6.3f} {_float(values, "max_abs_n"):>12.1f} '
            f'{LEVEL_NAMES.get(level, level)} {message}')
    dynamics = listener.status('input stream')
    dyn_values = dynamics[2] if dynamics else {}
    stream = listener.status('stream')
    stream_values = stream[2] if stream else {}
    sim_s, rtf = _progress(listener)
    lines.append(
        f'input {_float(dyn_values, "input_rate_hz"):.0f} Hz, implied speed '
        f'{_float(dyn_values, "implied_speed_mps") * 3.6:.1f} km/h, simulated {sim_s:.1f} s, '
        f'real-time factor {rtf:.2f}, monitor lost {stream_values.get("lost_samples", "?")} '
        f'({stream[1] if stream else "no stream status yet"})')
    return lines


def _progress(listener):
    records = listener.forces[0]
    if len(records) < 2 or listener.first_receive_ns is None:
        return 0.0, math.nan
    sim_s = (records[-1][0] - records[0][0]) * 1e-9
    wall_s = (listener.last_receive_ns - listener.first_receive_ns) * 1e-9
    return sim_s, sim_s / wall_s if wall_s > 0 else math.nan


def _draw(lines, previous_count, tty):
    if tty:
        if previous_count:
            sys.stdout.write(f'\x1b[{previous_count}F')
        sys.stdout.write(''.join(f'\x1b[2K{line}\n' for line in lines))
    else:
        sys.stdout.write('\n'.join(lines) + '\n')
    sys.stdout.flush()
    return len(lines)


def _loss(records):
    if len(records) < 2:
        return {contract.RECEIVED: len(records), 'missing': 0, 'duplicates': 0}
    from vt_dynamics.analysis.measure import count_loss
    stamps = np.array([stamp for stamp, _ in records], dtype=np.int64)
    period = int(np.median(np.diff(stamps)))
    report = count_loss(stamps, int(stamps[0]), max(period, 1))
    return {contract.RECEIVED: report.received, 'missing': report.missing,
            'duplicates': report.duplicates, 'period_ns': period}


def run_demo(args):
    """Run the demo; returns 0 (130 after Ctrl-C / SIGTERM)."""
    import rclpy  # noqa: F401 - first: a missing ROS stops before any process or file
    duration_s = _positive('--duration', args.duration)
    speed_kmh = _positive('--speed-kmh', args.speed_kmh, MAX_SPEED_KMH)
    time_scale = _positive('--time-scale', args.time_scale, 100.0)
    if args.track not in ('low', 'high'):
        raise CliError(f"--track = {args.track!r} must be 'low' or 'high'")
    if args.apply_advice_at is not None and not (math.isfinite(args.apply_advice_at)
                                                 and args.apply_advice_at >= 0.0):
        raise CliError(f'--apply-advice-at must be >= 0 s, got {args.apply_advice_at!r}')
    out_dir = args.out
    os.makedirs(os.path.join(out_dir, 'logs'), exist_ok=True)
    view = None
    if args.view:
        import foxglove  # noqa: F401 - a missing [viewer] extra stops before any process
    domain_id, origin = _domain_id()
    from vt_dynamics.ros.domain import isolated_ros_env, use_localhost_discovery
    from vt_dynamics.ros.launch_plan import config_file, LOSSLESS_PARAMS
    from vt_dynamics.ros.processes import NodeProcess
    use_localhost_discovery()
    env = isolated_ros_env(domain_id)
    print(f'ROS_DOMAIN_ID={domain_id} ({origin}), ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: '
          'watch from another terminal with the same settings', flush=True)

    if args.estimate:
        from vt_dynamics.cli.estimate_demo import run_estimate_demo
        return run_estimate_demo(args, duration_s, speed_kmh, time_scale, env)
    speed_mps = speed_kmh / 3.6

    def log(name):
        return os.path.join(out_dir, 'logs', f'{name}.log')
    # The speed is known here, so the monitor's prediction starts with the monitor instead
    # of waiting for the dynamics node's diagnostics.
    # --lossless: the one parameters file of the lossless chain, for every node.
    params_file = config_file(LOSSLESS_PARAMS) if args.lossless else None
    monitor = NodeProcess('force_monitor', env=env, log_path=log('force_monitor'),
                          params_file=params_file,
                          params={'track': args.track, 'speed_mps': speed_mps})
    dynamics = NodeProcess('dynamics_node', env=env, log_path=log('dynamics_node'),
                           params_file=params_file)
    source = NodeProcess('irregularity_source', env=env, log_path=log('irregularity_source'),
                         params_file=params_file,
                         params={'track': args.track, 'speed_mps': speed_mps,
                                 'time_scale': time_scale, 'wait_for_subscribers': 1,
                                 'length_m': speed_mps * (duration_s + 10.0) + 50.0})
    children = [monitor, dynamics]
    interrupted = False
    previous_handler = signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)
    listener = None
    advice = None  # the apply-advice process and whether its result was printed
    wall_start = time.monotonic()
    try:
        if args.view:
            from vt_dynamics.cli.view_command import start_view
            view = start_view('127.0.0.1', args.view_port, '/', domain_id)
            view.start_pumping()
            print(f'Foxglove: open {view.url} in the Foxglove app (layout: '
                  'config/foxglove_layout.json)', flush=True)
        for child in children:
            child.start()
        listener = DemoListener(domain_id)
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        while not listener.connected():
            _check_alive(children)
            if time.monotonic() > deadline:
                raise CliError(f'the nodes did not connect within {STARTUP_TIMEOUT_S:g} s '
                               f'(logs in {os.path.join(out_dir, "logs")})')
            time.sleep(0.1)
        children.insert(0, source)
        source.start()
        tty = sys.stdout.isatty()
        drawn = 0
        wall_limit_s = duration_s / time_scale * 3.0 + STARTUP_TIMEOUT_S
        while True:
            time.sleep(1.0)
            _check_alive(children)
            drawn = _draw(_table(listener, speed_kmh, args.track,
                                 time.monotonic() - wall_start), drawn, tty)
            sim_s, _ = _progress(listener)
            advice = _advise(args, advice, sim_s, env, log)
            if sim_s >= duration_s:
                break
            if time.monotonic() - wall_start > wall_limit_s:
                print(f'warning: only {sim_s:.1f} s simulated within {wall_limit_s:.0f} s of '
                      'wall time (the chain is slower than the requested pace)', flush=True)
                break
        if advice is not None and advice[0].is_running():
            try:  # its result belongs in the run it was asked for
                advice[0].wait(timeout_s=40.0)
            except subprocess.TimeoutExpired:
                print('apply-advice did not finish within 40 s: stopped', flush=True)
            _advise(args, advice, sim_s, env, log)
        source.stop()
        time.sleep(1.5)  # one more diagnostics period with the final statistics
    except KeyboardInterrupt:
        interrupted = True
        print('\ninterrupted: stopping the nodes', flush=True)
    finally:
        signal.signal(signal.SIGTERM, previous_handler)
        for child in children:
            child.stop()
        if advice is not None:
            advice[0].stop()
        if listener is not None:
            listener.close()
        if view is not None:
            view.close()
            print(view.summary_line(), flush=True)
    wall_s = time.monotonic() - wall_start
    if listener is None or len(listener.forces[0]) < 2:
        raise CliError('no wheel forces were received; see the logs in '
                       f'{os.path.join(out_dir, "logs")}')
    png_path, summary_path = _write_outputs(listener, out_dir, speed_kmh, args.track,
                                            time_scale, domain_id, wall_s, interrupted)
    print(f'report: {png_path}\nsummary: {summary_path}', flush=True)
    return 130 if interrupted else 0


def _advise(args, advice, sim_s, env, log):
    """Start ``apply-advice`` once ``--apply-advice-at`` is reached; report when it ends."""
    from vt_dynamics.ros.processes import NodeProcess
    if args.apply_advice_at is None:
        return None
    if advice is None:
        if sim_s < args.apply_advice_at:
            return None
        print(f'at {sim_s:.1f} s: applying the advised primary damping ...', flush=True)
        return [NodeProcess('vt-dynamics', ['apply-advice', '--timeout', '30'], env=env,
                            log_path=log('apply_advice')).start(), False]
    process, reported = advice
    if not reported and not process.is_running():
        lines = [line for line in process.log_text().splitlines() if line.strip()]
        print(lines[-1] if lines else 'apply-advice ended without output', flush=True)
        advice[1] = True
    return advice


def _raise_keyboard_interrupt(signum, frame):
    raise KeyboardInterrupt


def _check_alive(children):
    for child in children:
        if child.process is not None and not child.is_running():
            tail = ' | '.join(child.log_text().strip().splitlines()[-3:])
            raise CliError(f'{os.path.basename(child.command[0])} exited with '
                           f'{child.process.returncode}: {tail}')


def _write_outputs(listener, out_dir, speed_kmh, track, time_scale, domain_id, wall_s,
                   interrupted):
    records = [list(axle_records) for axle_records in listener.forces]
    origin_ns = min(axle_records[0][0] for axle_records in records if axle_records)
    traces = []
    axles = []
    for axle, axle_records in enumerate(records, start=1):
        stamps = np.array([stamp for stamp, _ in axle_records], dtype=np.int64)
        forces = np.array([force for _, force in axle_records], dtype=float)
        traces.append(((stamps - origin_ns) * 1e-9, forces))
        status = listener.status(f'axle {axle}')
        level, message, values = status if status else (3, 'no diagnostics', {})
        rms = math.sqrt(float(np.mean(np.square(forces)))) if forces.size else math.nan
        axles.append({
            'axle': axle, 'samples': int(forces.size), 'rms_demo_n': rms,
            contract.RMS_WINDOW: listener.rms.get(axle, math.nan),
            contract.RMS_RUN: _float(values, contract.RMS_RUN),
            contract.PREDICTED_SIGMA: _float(values, contract.PREDICTED_SIGMA),
            'ratio': _float(values, 'ratio'),
            'max_abs_n': _float(values, 'max_abs_n'),
            'max_total_force_n': _float(values, 'max_total_force_n'),
            'best_primary_damping_ratio': _float(values, 'best_primary_damping_ratio'),
            'level': LEVEL_NAMES.get(level, str(level)), 'message': message,
            'loss': _loss(axle_records)})
    sigma = [entry[contract.PREDICTED_SIGMA] for entry in axles]
    sim_s, rtf = _progress(listener)
    title = (f'vt_dynamics live demo: {speed_kmh:g} km/h, ORE {track} track, '
             f'{sim_s:.1f} s simulated (time scale {time_scale:g})')
    png_path = os.path.join(out_dir, REPORT_NAME)
    write_force_report(png_path, traces, sigma, title)
    stream = listener.status('stream')
    dynamics = listener.status('input stream')
    summary = {
        'speed_kmh': speed_kmh, 'track': track, 'time_scale': time_scale,
        'simulated_s': sim_s, 'wall_s': wall_s, 'real_time_factor': rtf,
        'domain_id': domain_id, 'interrupted': interrupted, 'report_png': REPORT_NAME,
        'axles': axles,
        'monitor_stream': ({'level': LEVEL_NAMES.get(stream[0], str(stream[0])),
                            'message': stream[1], **stream[2]} if stream else None),
        'dynamics_input_stream': ({'level': LEVEL_NAMES.get(dynamics[0], str(dynamics[0])),
                                   'message': dynamics[1], **dynamics[2]}
                                  if dynamics else None),
    }
    summary_path = os.path.join(out_dir, SUMMARY_NAME)
    text = json.dumps(_finite_or_none(summary), indent=2, default=_json_default)
    atomic_write_bytes(summary_path, (text + '\n').encode('utf-8'))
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
