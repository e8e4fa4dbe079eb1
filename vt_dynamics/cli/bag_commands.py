"""
The ``replay`` and ``record`` subcommands: rosbag2 bags to and from live ROS topics.

Parsing, argument checks and the summary line only; the runtime is
:func:`vt_dynamics.ros.replay.replay` (a bag published with its recorded timing scaled by
``--rate``, optionally with ``/clock``) and :func:`vt_dynamics.ros.record.record` (a bag written
in place that stays readable even when the recorder is killed).
"""

from pathlib import Path
import sys

from vt_dynamics import contract
from vt_dynamics.cli.main import CliError
from vt_dynamics.io.bags import STORAGES
from vt_dynamics.ros.domain import MATCH_SETTLE_S

#: Topics that ``record`` takes by default (each also with anything under it).
CONTRACT_TOPICS = contract.RECORDED_TOPICS


def register(subparsers):
    """Add the ``replay`` and ``record`` subcommands."""
    replay = _bag_parser(subparsers, ('replay', 'bag'), (
        'publish a bag on its topics with the recorded timing',
        'Publish the messages of a rosbag2 bag (folder or .mcap/.db3 file) on their topics, '
        'timed by their bag timestamps divided by --rate.',
        'bag folder or bare .mcap / .db3 file', 'replay only these topics (default: all)'))
    replay.add_argument('--rate', type=float, default=1.0,
                        help='playback speed factor, > 0 (2 = twice as fast; default 1)')
    replay.add_argument('--clock', action='store_true',
                        help=f'publish {contract.CLOCK_TOPIC} ({contract.CLOCK_TYPE}) at the '
                             'bag time, '
                             'with every message and at >= 100 Hz between')
    replay.add_argument('--start', type=float, default=0.0, metavar='S',
                        help='skip the first S seconds of bag time (default 0)')
    replay.add_argument('--loop', action='store_true', help='repeat until interrupted')
    replay.add_argument('--qos-reliability', choices=('reliable', 'best_effort'),
                        default='reliable', help='publisher reliability (default reliable)')
    replay.add_argument('--qos-depth', type=int, default=1000,
                        help='publisher history depth (default 1000)')
    replay.add_argument('--flow-control', action='store_true',
                        help='lossless: keep-all reliable publishers that wait for the slowest '
                             'keep-all subscriber; --rate becomes an upper bound and the '
                             'summary says which rate was reached')
    replay.add_argument('--wait-subscribers', type=int, default=0, metavar='N',
                        help='before starting, wait until every topic (and '
                             f'{contract.CLOCK_TOPIC} with --clock) has N subscribers')
    replay.add_argument('--wait-timeout', type=float, default=10.0, metavar='S',
                        help='longest wait for subscribers [s] (default 10); then start '
                             'anyway with a warning. Once they are there, replay waits '
                             f'{MATCH_SETTLE_S} s more for the matching to settle')
    replay.set_defaults(func=run_replay)

    record = _bag_parser(subparsers, ('record', 'out'), (
        'record topics into a bag (readable even if killed)',
        'Record topics into a rosbag2 bag. The bag is flushed twice a second, so Ctrl-C, '
        'SIGTERM or even SIGKILL loses at most the last second.', 'output bag folder',
        'topics to record, each with anything under it (default: '
        + ', '.join(CONTRACT_TOPICS) + ')'))
    record.add_argument('--storage', choices=STORAGES, default='mcap',
                        help='storage plugin (default mcap)')
    record.add_argument('--duration', type=float, metavar='D',
                        help='stop after D seconds (default: until interrupted)')
    record.add_argument('--discovery-timeout', type=float, default=10.0, metavar='S',
                        help='report requested topics not seen after S seconds (default 10)')
    record.add_argument('--overwrite', action='store_true',
                        help='replace an existing output folder')
    record.add_argument('--qos-history', choices=('keep_last', 'keep_all'), default='keep_last',
                        help='subscription history: keep_last (default; messages missed are '
                             'counted per topic) or keep_all (lossless with keep-all '
                             'publishers: they are held back instead)')
    record.add_argument('--qos-depth', type=int, default=1000,
                        help='keep-last depth of the subscriptions (default 1000)')
    record.set_defaults(func=run_record)


def _bag_parser(subparsers, names, texts):
    """Add a subcommand with a bag path and ``--topics``: (command, path) and their texts."""
    (command, path), (summary, description, path_help, topics_help) = names, texts
    parser = subparsers.add_parser(command, help=summary, description=description)
    parser.add_argument(path, help=path_help)
    parser.add_argument('--topics', nargs='+', metavar='TOPIC', help=topics_help)
    return parser


def run_replay(args):
    """Publish a bag's messages with the recorded timing; returns the exit code."""
    if not args.rate > 0:
        raise CliError(f'--rate must be > 0, got {args.rate!r}')
    if args.start < 0:
        raise CliError(f'--start must be >= 0 s, got {args.start!r}')
    if args.qos_depth < 1:
        raise CliError(f'--qos-depth must be >= 1, got {args.qos_depth!r}')
    if args.flow_control and args.qos_reliability != 'reliable':
        raise CliError('--flow-control needs --qos-reliability reliable')
    from vt_dynamics.ros.replay import replay, ReplaySettings
    summary = replay(ReplaySettings(
        bag=args.bag, topics=tuple(args.topics) if args.topics else None, rate=args.rate,
        clock=args.clock, start_s=args.start, loop=args.loop,
        reliability=args.qos_reliability, depth=args.qos_depth,
        flow_control=args.flow_control, wait_subscribers=args.wait_subscribers,
        wait_timeout_s=args.wait_timeout))
    print(summary.line())
    return 0


def run_record(args):
    """Record topics into a bag until interrupted or ``--duration``; returns the exit code."""
    # First: a missing ROS stops before any file is touched.
    from vt_dynamics.ros.record import record, RecordSettings
    if args.duration is not None and not args.duration > 0:
        raise CliError(f'--duration must be > 0 s, got {args.duration!r}')
    if args.qos_depth < 1:
        raise CliError(f'--qos-depth must be >= 1, got {args.qos_depth!r}')
    out = Path(args.out)
    if (out.exists() or out.is_symlink()) and not args.overwrite:
        raise CliError(f'output {str(out)!r} exists (use --overwrite)')
    summary = record(RecordSettings(
        out=out, topics=tuple(args.topics) if args.topics else None, storage=args.storage,
        duration_s=args.duration, discovery_timeout_s=args.discovery_timeout,
        overwrite=args.overwrite, history=args.qos_history, depth=args.qos_depth))
    if summary.stopped is not None:
        # A full disk: the bag was cut back to its last good flush; one line, exit 1.
        print(f'record: error: {summary.stopped}', file=sys.stderr, flush=True)
        return 1
    print(summary.line())
    return 0
