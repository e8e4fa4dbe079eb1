"""
``vt-dynamics process`` and ``vt-dynamics make-profile``: the offline path, no DDS needed.

``process`` runs the live node's streaming engine over a recorded bag; ``make-profile`` writes
the irregularity source node's profile (same synthesis, same stamps) as a bag or a CSV file.
"""

import argparse
import math
from pathlib import Path
import sys
import time

from vt_dynamics.cli import fleet_process
from vt_dynamics.cli.main import CliError
from vt_dynamics.engine import check_substeps, DEFAULT_SUBSTEPS, InputLimits, rate_to_period_ns
from vt_dynamics.engine.hertz_contact import CONTACT_LAWS
from vt_dynamics.io.bags import IRREGULARITY_TOPIC, STORAGES, write_irregularity_bag
from vt_dynamics.io.processing import EngineSettings, OutputSelection, process_bag
from vt_dynamics.model.irregularity import write_profile_csv
from vt_dynamics.model.parameters import VehicleTrackParameters
from vt_dynamics.model.profile_source import build_profile, profile_stamps_ns


class Progress:
    """A one-line progress bar on stderr (plain lines when stderr is not a terminal)."""

    def __init__(self, label, stream=None):
        """Start timing; ``stream`` defaults to the current ``sys.stderr``."""
        self.label = label
        # Looked up now, not at import: a redirected stderr (pytest, a caller) is honoured.
        self.stream = sys.stderr if stream is None else stream
        self.started = time.monotonic()
        self.last = 0.0
        self.tty = self.stream.isatty()

    def __call__(self, done, total):
        """Report ``done`` of ``total``, at most a few times per second."""
        now = time.monotonic()
        if done < total and now - self.last < (0.2 if self.tty else 2.0):
            return
        self.last = now
        fraction = done / total if total else 1.0
        bar = '#' * int(30 * fraction)
        line = (f'{self.label} [{bar:<30}] {100 * fraction:5.1f} % '
                f'({self.counts(done, total, now)})')
        if self.tty:
            self.stream.write('\r' + line + ('\n' if done >= total else ''))
        else:
            self.stream.write(line + '\n')
        self.stream.flush()

    def counts(self, done, total, now):
        """Return the text in the progress line's parentheses (subclasses add to it)."""
        return f'{done}/{total}, {now - self.started:.1f} s'


def _load_params(path):
    return VehicleTrackParameters.from_yaml(path) if path else VehicleTrackParameters()


def _run_process(args):
    # Checked before any file is read: a bad --substeps or --rate-hz is a one-line error.
    check_substeps(args.substeps, rate_to_period_ns(args.rate_hz))
    if args.out_dir is None:
        fleet_process.check_single_bag_form(args)
        args.in_bag, args.out_bag = args.inputs
    params = _load_params(args.params)
    limits = InputLimits(max_irregularity_m=args.max_irregularity_m,
                         max_speed_mps=args.max_speed_mps, max_gap_m=args.max_gap_m,
                         max_gap_s=args.max_gap_s)
    if args.out_dir is not None:
        return fleet_process.run_many(args, params, limits)
    started = time.perf_counter()
    report = process_bag(args.in_bag, args.out_bag, params,
                         EngineSettings(args.rate_hz, limits, args.substeps, args.contact),
                         OutputSelection(args.csv, args.storage, args.overwrite),
                         args.topic, Progress('process'))
    elapsed = time.perf_counter() - started
    rejected = ', '.join(f'{kind} {count}' for kind, count in report.rejected.items()) or 'none'
    print(f'processed {report.samples} samples ({report.accepted} accepted; rejected/events: '
          f'{rejected}) into {report.outputs} samples per axle and carbody point in '
          f'{elapsed:.2f} s '
          f'(stepping {report.stepping_s:.2f} s)')
    print(f'wrote {args.out_bag}' + (f' and {args.csv}' if args.csv else ''))
    return 0


def _speed_profile(text):
    """Parse 'x0:v0,x1:v1,...' (chainage [m] : speed [km/h]) into [(x, v_mps), ...]."""
    points = []
    for item in text.split(','):
        try:
            chainage, speed_kmh = (float(part) for part in item.split(':'))
        except ValueError:
            raise CliError(f'--speed-profile item {item!r} must be CHAINAGE_M:SPEED_KMH') from None
        points.append((chainage, speed_kmh / 3.6))
    return points


def _run_make_profile(args):
    out = Path(args.out)
    is_csv = out.suffix.lower() == '.csv'
    if out.exists() and not args.overwrite:
        raise CliError(f'output {str(out)!r} exists (use --overwrite)')
    if not (math.isfinite(args.length_km) and args.length_km > 0):
        raise CliError(f'--length-km {args.length_km!r} must be a positive number')
    if not (math.isfinite(args.speed_kmh) and args.speed_kmh > 0):
        raise CliError(f'--speed-kmh {args.speed_kmh!r} must be a positive number')
    chainage, z_up = build_profile(
        track=args.track, wavelength_min_m=args.band_m[0], wavelength_max_m=args.band_m[1],
        seed=args.seed, spacing_m=args.spacing_m, length_m=1000.0 * args.length_km,
        csv_path=args.from_csv or '', defect_chainage_m=args.defect_chainage_m,
        defect_length_m=args.defect_length_m, defect_depth_m=args.defect_depth_m)
    if is_csv:
        write_profile_csv(out, chainage, z_up)
        print(f'wrote {chainage.size} samples ({chainage[-1] - chainage[0]:.1f} m) to {out}')
        return 0
    speed = _speed_profile(args.speed_profile) if args.speed_profile else None
    stamps = profile_stamps_ns(chainage, args.speed_kmh / 3.6,
                               speed and [v for p in speed for v in p], args.stamp_origin_s)
    write_irregularity_bag(out, stamps, chainage, z_up, args.topic, args.storage, args.overwrite)
    duration = (stamps[-1] - stamps[0]) * 1e-9
    print(f'wrote {chainage.size} samples ({chainage[-1] - chainage[0]:.1f} m, '
          f'{duration:.1f} s at the given speed) on {args.topic} to {out}')
    return 0


def _band(text):
    try:
        low, high = (float(part) for part in text.split(','))
    except ValueError:
        raise CliError(f'--band-m {text!r} must be MIN,MAX in metres') from None
    return low, high


def register(subparsers):
    """Add the ``process`` and ``make-profile`` subcommands."""
    process = subparsers.add_parser(
        'process', help='compute the wheel forces of recorded irregularity bags offline',
        usage='%(prog)s [options] IN_BAG OUT_BAG\n'
              '       %(prog)s [options] --out-dir DIR IN [IN ...]',
        description="Run the live node's streaming engine over the irregularity messages of "
                    'IN_BAG and write the four wheel-force topics (and the input) to OUT_BAG. '
                    'With --out-dir, do that for many bags on a Dask cluster and write a '
                    'summary table per bag and per kilometre (see "many bags").')
    process.add_argument('inputs', nargs='+', metavar='IN_BAG OUT_BAG | IN',
                         help='single-bag form: the input bag (folder or bare .mcap/.db3 '
                              'file) and the output bag folder; many-bag form: the inputs')
    process.add_argument('--params', metavar='FILE.yaml', help='vehicle-track parameters')
    process.add_argument('--topic', default=IRREGULARITY_TOPIC, help='irregularity topic')
    process.add_argument('--storage', choices=STORAGES, default='mcap')
    process.add_argument('--rate-hz', type=float, default=1000.0, help='output step rate [Hz]')
    process.add_argument('--substeps', type=int, default=DEFAULT_SUBSTEPS,
                         help='model steps per output step (default %(default)s; the model '
                              'steps at rate-hz * substeps, outputs stay on the rate-hz grid)')
    process.add_argument('--contact', choices=CONTACT_LAWS, default='linear',
                         help="wheel/rail contact law: 'linear' (the paper's k_H) or 'hertz' "
                         "(Q = C_H delta^1.5 with loss of contact; the node's contact)")
    process.add_argument('--csv', metavar='FILE.csv', help='also write a flat force table')
    process.add_argument('--overwrite', action='store_true',
                         help='replace existing outputs (many-bag form: redo every bag)')
    limits = InputLimits()
    process.add_argument('--max-irregularity-m', type=float, default=limits.max_irregularity_m)
    process.add_argument('--max-speed-mps', type=float, default=limits.max_speed_mps)
    process.add_argument('--max-gap-m', type=float, default=limits.max_gap_m)
    process.add_argument('--max-gap-s', type=float, default=limits.max_gap_s)
    # Kept so scripts that pass it still run: the engine has one path, exact and fast.
    process.add_argument('--batch', action='store_true', help=argparse.SUPPRESS)
    fleet_process.add_arguments(process)
    process.set_defaults(func=_run_process)

    make = subparsers.add_parser(
        'make-profile', help='write a synthetic irregularity bag or CSV (no ROS needed)',
        description='Synthesise an ORE irregularity profile exactly as the irregularity_source '
                    'node does and write it as a rosbag2 bag (stamps from the speed) or, for '
                    'an OUT ending in .csv, as a chainage_m,z_m table.')
    make.add_argument('out', metavar='OUT_BAG|OUT.csv')
    make.add_argument('--track', choices=('low', 'high'), default='low')
    make.add_argument('--length-km', type=float, default=20.0)
    make.add_argument('--speed-kmh', type=float, default=250.0)
    make.add_argument('--speed-profile', metavar='X:KMH,...',
                      help='speed ramp: chainage [m] : speed [km/h] points (overrides '
                           '--speed-kmh)')
    make.add_argument('--spacing-m', type=float, default=0.25)
    make.add_argument('--seed', type=int, default=0)
    make.add_argument('--band-m', type=_band, default=(3.0, 100.0), metavar='MIN,MAX',
                      help='wavelength band [m] (default 3,100)')
    make.add_argument('--from-csv', metavar='FILE.csv', help='use a chainage_m,z_m profile')
    make.add_argument('--defect-chainage-m', type=float, default=0.0)
    make.add_argument('--defect-length-m', type=float, default=1.0)
    make.add_argument('--defect-depth-m', type=float, default=0.0)
    make.add_argument('--stamp-origin-s', type=float, default=0.0,
                      help='stamp of the first sample [s]')
    make.add_argument('--topic', default=IRREGULARITY_TOPIC)
    make.add_argument('--storage', choices=STORAGES, default='mcap')
    make.add_argument('--overwrite', action='store_true')
    make.set_defaults(func=_run_make_profile)
