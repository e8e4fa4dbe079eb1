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
With ``--secure DIR`` (``vt-dynamics secure init``) the chain runs over TLS: the demo is the
folder's first host, starts its discovery server, and other hosts join as its clients.
Parsing, checks and printing only: the run is :func:`vt_dynamics.ros.demo_run.run_demo`.
"""

from dataclasses import replace
import json
import math
import os
import random
import sys

from vt_dynamics.checks import parse_positive
from vt_dynamics.cli.main import CliError

DEFAULT_OUT_DIR = os.path.join('out', 'demo')
#: Largest speed the dynamics node accepts by default (max_speed_mps 120 m/s) [km/h].
MAX_SPEED_KMH = 120.0 * 3.6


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
    parser.add_argument('--secure', default=None, metavar='DIR',
                        help='the chain over TLS (folder of vt-dynamics secure init; the demo '
                             'runs as its first host and starts the discovery server); other '
                             'hosts join with vt-dynamics secure env DIR --host NAME')
    parser.add_argument('--view-port', type=int, default=8765, metavar='PORT',
                        help='WebSocket port of --view (default 8765; 0: any free port)')
    parser.set_defaults(func=run_demo)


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


def _table(listener, speed_kmh, track, wall_s):
    from vt_dynamics.ros.demo_run import float_value, LEVEL_NAMES
    lines = [f'vt-dynamics demo: {speed_kmh:g} km/h, ORE {track}, wall {wall_s:.0f} s',
             f'{"axle":>4} {"RMS win [N]":>12} {"RMS run [N]":>12} {"sigma [N]":>10} '
             f'{"ratio":>6} {"max|dQ| [N]":>12} status']
    for axle in range(1, 5):
        status = listener.status(f'axle {axle}')
        level, message, values = status if status else (3, 'no diagnostics yet', {})
        lines.append(
            f'{axle:>4} {listener.rms.get(axle, math.nan):>12.1f} '
            f'{float_value(values, "rms_run_n"):>12.1f} '
            f'{float_value(values, "predicted_sigma_n"):>10.1f} '
            f'{float_value(values, "ratio"):>6.3f} {float_value(values, "max_abs_n"):>12.1f} '
            f'{LEVEL_NAMES.get(level, level)} {message}')
    dynamics = listener.status('input stream')
    dyn_values = dynamics[2] if dynamics else {}
    stream = listener.status('stream')
    stream_values = stream[2] if stream else {}
    sim_s, rtf = listener.progress()
    lines.append(
        f'input {float_value(dyn_values, "input_rate_hz"):.0f} Hz, implied speed '
        f'{float_value(dyn_values, "implied_speed_mps") * 3.6:.1f} km/h, simulated '
        f'{sim_s:.1f} s, real-time factor {rtf:.2f}, monitor lost '
        f'{stream_values.get("lost_samples", "?")} '
        f'({stream[1] if stream else "no stream status yet"})')
    return lines


class _Screen:
    """The live table: redrawn in place on a terminal, plain lines otherwise."""

    def __init__(self, speed_kmh, track):
        self.speed_kmh, self.track = speed_kmh, track
        self.tty = sys.stdout.isatty()
        self.drawn = 0

    def draw(self, listener, wall_s):
        """Draw the table of ``listener`` at ``wall_s`` seconds of wall time."""
        lines = _table(listener, self.speed_kmh, self.track, wall_s)
        if self.tty:
            if self.drawn:
                sys.stdout.write(f'\x1b[{self.drawn}F')
            sys.stdout.write(''.join(f'\x1b[2K{line}\n' for line in lines))
        else:
            sys.stdout.write('\n'.join(lines) + '\n')
        sys.stdout.flush()
        self.drawn = len(lines)


def _say(line):
    print(line, flush=True)


def _settings(args):
    """Check the options; return the :class:`~vt_dynamics.ros.demo_run.DemoSettings`."""
    from vt_dynamics.ros.demo_run import DemoSettings
    try:
        duration_s = parse_positive('--duration', args.duration)
        speed_kmh = parse_positive('--speed-kmh', args.speed_kmh, MAX_SPEED_KMH)
        time_scale = parse_positive('--time-scale', args.time_scale, 100.0)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    if args.track not in ('low', 'high'):
        raise CliError(f"--track = {args.track!r} must be 'low' or 'high'")
    if args.apply_advice_at is not None and not (math.isfinite(args.apply_advice_at)
                                                 and args.apply_advice_at >= 0.0):
        raise CliError(f'--apply-advice-at must be >= 0 s, got {args.apply_advice_at!r}')
    if args.secure is not None and args.estimate:
        raise CliError('--secure runs the force chain; it does not go with --estimate')
    return DemoSettings(duration_s, speed_kmh, args.track, time_scale, args.out,
                        args.apply_advice_at, args.lossless,
                        args.view_port if args.view else None, secure_dir=args.secure)


def _run_estimate(settings):
    from vt_dynamics.ros.demo_run import DemoError
    from vt_dynamics.ros.domain import isolated_ros_env, use_localhost_discovery
    from vt_dynamics.ros.estimate_demo import run_estimate_demo
    use_localhost_discovery()
    try:
        result = run_estimate_demo(settings, isolated_ros_env(settings.domain_id), _say)
    except DemoError as exc:
        raise CliError(str(exc)) from None
    print(f'report: {result.png_path}\nsummary: {result.summary_path}\n'
          + json.dumps(result.summary, indent=1), flush=True)
    return 0


def run_demo(args):
    """Run the demo; returns 0 (130 after Ctrl-C / SIGTERM)."""
    import rclpy  # noqa: F401 - first: a missing ROS stops before any process or file
    from vt_dynamics.ros.demo_run import DemoError, run_demo as run
    settings = _settings(args)
    if args.view:
        import foxglove  # noqa: F401 - a missing [viewer] extra stops before any process
    os.makedirs(os.path.join(settings.out_dir, 'logs'), exist_ok=True)
    domain_id, origin = _domain_id()
    settings = replace(settings, domain_id=domain_id)
    if settings.secure_dir is None:
        print(f'ROS_DOMAIN_ID={domain_id} ({origin}), ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: '
              'watch from another terminal with the same settings', flush=True)
    else:
        from vt_dynamics.ros.secure_setup import load_secure_dir
        config = load_secure_dir(settings.secure_dir)  # a bad folder stops before any process
        address = f"{config['server_address']}:{config['server_port']}"
        print(f'ROS_DOMAIN_ID={domain_id} ({origin}), over TLS: the discovery server at '
              f'{address}; watch from another host with eval '
              f'"$(vt-dynamics secure env {settings.secure_dir} --host NAME)"',
              flush=True)
    if args.estimate:
        return _run_estimate(settings)
    try:
        result = run(settings, _Screen(settings.speed_kmh, settings.track).draw, _say)
    except DemoError as exc:
        raise CliError(str(exc)) from None
    print(f'report: {result.png_path}\nsummary: {result.summary_path}', flush=True)
    return 130 if result.interrupted else 0
