"""
The ``estimate`` and ``estimate-study`` subcommands: the track estimator offline.

``estimate IN_BAG OUT_BAG`` runs the estimator over a bag of accelerations and speed (the
same :class:`.estimation.kalman.TrackEstimator` calls as the live ``track_estimator`` node);
``estimate-study`` makes the validation table with known truth.
"""

import json
import sys

from vt_dynamics.cli.main import CliError
from vt_dynamics.files import atomic_write
from vt_dynamics.model.parameters import VehicleTrackParameters


def register(subparsers):
    """Add the ``estimate`` and ``estimate-study`` subcommands."""
    study = subparsers.add_parser(
        'estimate-study', help='validate the track estimator on data with known truth',
        description='Forward engine -> sensor accelerations + noise + bias -> estimator -> '
                    'compare with the truth (D1 sigma per 200 m, correlation, wheel-force RMS, '
                    'NEES); writes the validation table as Markdown.')
    study.add_argument('--length-m', type=float, default=1500.0,
                       help='profile length per case [m] (default 1500)')
    study.add_argument('--speeds-kmh', default='160,250,300', help='comma-separated speeds')
    study.add_argument('--noise-mps2', default='0.02,0.1', help='comma-separated noise RMS')
    study.add_argument('--sensors', default='all,axle_boxes,carbody',
                       help='comma-separated sensor subsets (all, axle_boxes, bogies, carbody, '
                            'bogies_carbody)')
    study.add_argument('--out', default=None, metavar='PATH',
                       help='write the Markdown page here (default: print it)')
    study.add_argument('--json', default=None, metavar='PATH', help='also write the figures')
    study.set_defaults(func=run_study_command)
    _register_estimate(subparsers)


def _floats(text, name):
    try:
        values = tuple(float(part) for part in text.split(',') if part.strip())
    except ValueError:
        raise CliError(f'--{name} {text!r}: expected comma-separated numbers') from None
    if not values or any(not value > 0.0 for value in values):
        raise CliError(f'--{name} {text!r}: expected positive numbers')
    return values


def run_study_command(args):
    """Run the validation study and write its table."""
    from vt_dynamics.estimation.report import study_cases, study_markdown
    from vt_dynamics.estimation.sensors import sensor_subset
    from vt_dynamics.estimation.validation import validate
    subsets = tuple(part.strip() for part in args.sensors.split(',') if part.strip())
    for subset in subsets:
        sensor_subset(subset)
    if not args.length_m >= 900.0:
        raise CliError(f'--length-m {args.length_m!r}: needs >= 900 m (start, D1 filter '
                       'support and one 200 m window)')
    cases = study_cases(args.length_m, _floats(args.speeds_kmh, 'speeds-kmh'),
                        _floats(args.noise_mps2, 'noise-mps2'), subsets)
    params = VehicleTrackParameters()
    results = []
    for number, case in enumerate(cases, 1):
        print(f'estimate-study: case {number}/{len(cases)}: {case}', file=sys.stderr)
        results.append(validate(params, case))
    command = 'vt-dynamics estimate-study ' + ' '.join(sys.argv[2:]) if len(
        sys.argv) > 2 else 'vt-dynamics estimate-study'
    page = study_markdown(results, command)
    if args.json:
        atomic_write(args.json, json.dumps(results, indent=1) + '\n')
    if args.out:
        atomic_write(args.out, page)
    else:
        sys.stdout.write(page)
    return 0


def _register_estimate(subparsers):
    """Placeholder until the bag path is registered (see run_estimate_command)."""
