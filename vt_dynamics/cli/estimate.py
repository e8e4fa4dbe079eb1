"""
The ``estimate`` and ``estimate-study`` subcommands: the track estimator offline.

``estimate IN_BAG OUT_BAG`` runs the estimator over a bag of accelerations and speed (the
same :class:`.estimation.kalman.TrackEstimator` calls as the live ``track_estimator`` node);
``estimate-study`` makes the validation table with known truth.
"""

import sys

from vt_dynamics.cli.main import CliError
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
    from vt_dynamics.estimation.report import (run_validation_study, study_cases,
                                               write_validation_study)
    from vt_dynamics.estimation.sensors import sensor_subset
    subsets = tuple(part.strip() for part in args.sensors.split(',') if part.strip())
    for subset in subsets:
        sensor_subset(subset)
    if not args.length_m >= 900.0:
        raise CliError(f'--length-m {args.length_m!r}: needs >= 900 m (start, D1 filter '
                       'support and one 200 m window)')
    cases = study_cases(args.length_m, _floats(args.speeds_kmh, 'speeds-kmh'),
                        _floats(args.noise_mps2, 'noise-mps2'), subsets)

    def progress(number, total, case):
        print(f'estimate-study: case {number}/{total}: {case}', file=sys.stderr)
    results = run_validation_study(cases, VehicleTrackParameters(), progress)
    command = 'vt-dynamics estimate-study ' + ' '.join(sys.argv[2:]) if len(
        sys.argv) > 2 else 'vt-dynamics estimate-study'
    page = write_validation_study(results, command, args.out, args.json)
    if not args.out:
        sys.stdout.write(page)
    return 0


def _register_estimate(subparsers):
    estimate = subparsers.add_parser(
        'estimate', help='estimate track irregularity and wheel forces from a bag of '
                         'accelerations',
        description='Run the track estimator (Kalman filter and fixed-lag smoother on the '
                    'vehicle-track model) over the sensor accelerations and speed of IN_BAG; '
                    'write the estimates to OUT_BAG, bit-equal to the live track_estimator.')
    estimate.add_argument('in_bag', help='input bag (sensors/acceleration/*, vehicle/speed)')
    estimate.add_argument('out_bag', help='output bag folder (estimate/... topics)')
    _add_estimator_arguments(estimate)
    estimate.add_argument('--overwrite', action='store_true', help='replace OUT_BAG')
    estimate.set_defaults(func=run_estimate_command)

    simulate = subparsers.add_parser(
        'simulate-sensors', help='write a bag of simulated accelerations with known truth',
        description="Forward engine over an ORE profile at a constant speed: the sensors' "
                    'accelerations plus white noise and a bias, the speed, and the truth '
                    '(profile and forces), for estimate and its tests.')
    simulate.add_argument('out_bag', help='output bag folder')
    simulate.add_argument('--speed-kmh', type=float, default=250.0, help='speed [km/h]')
    simulate.add_argument('--length-m', type=float, default=1000.0, help='profile length [m]')
    simulate.add_argument('--seed', type=int, default=1, help='profile and noise seed')
    simulate.add_argument('--noise-mps2', type=float, default=0.02, help='white noise RMS')
    simulate.add_argument('--bias-mps2', type=float, default=0.05, help='bias, every sensor')
    simulate.add_argument('--sensors', default='all', help='sensor subset or names')
    simulate.add_argument('--overwrite', action='store_true', help='replace OUT_BAG')
    simulate.set_defaults(func=run_simulate_command)


def _add_estimator_arguments(parser):
    parser.add_argument('--sensors', default=None,
                        help='sensor subset or comma-separated names (default: those in '
                             'the bag)')
    parser.add_argument('--noise-mps2', type=float, default=0.02,
                        help='sensor white noise RMS the filter assumes [m/s^2]')
    parser.add_argument('--bias-std-mps2', type=float, default=0.1,
                        help='prior std of each sensor bias [m/s^2]')
    parser.add_argument('--lag-m', type=float, default=25.0,
                        help='fixed lag of the smoothed profile behind the leading axle [m]')
    parser.add_argument('--track', default='low', help="prior ORE level: 'low', 'high' or A")
    parser.add_argument('--start-chainage-m', type=float, default=0.0,
                        help='odometer chainage of the leading axle at the first sample')


def estimator_config(args, sensors):
    """Return the EstimatorConfig of the parsed arguments."""
    from vt_dynamics.estimation.kalman import EstimatorConfig
    try:
        track = float(args.track)
    except ValueError:
        track = args.track
    config = EstimatorConfig(sensors=sensors, noise_mps2=args.noise_mps2,
                             bias_std_mps2=args.bias_std_mps2, smoother_lag_m=args.lag_m,
                             track=track)
    config.checked()
    return config


def run_estimate_command(args):
    """Estimate a bag."""
    from vt_dynamics.estimation.sensors import sensor_subset
    from vt_dynamics.io.estimate_bags import estimate_bag, sensors_in_bag
    sensors = sensor_subset(args.sensors) if args.sensors else sensors_in_bag(args.in_bag)
    if not sensors:
        raise CliError(f'{args.in_bag}: no sensors/acceleration/* topic in the bag')
    config = estimator_config(args, sensors)
    samples, nodes, counts = estimate_bag(args.in_bag, args.out_bag, VehicleTrackParameters(),
                                          config, args.start_chainage_m,
                                          overwrite=args.overwrite)
    notes = ', '.join(f'{key} {value}' for key, value in counts.items() if value)
    print(f'estimate: {samples} samples, {nodes} profile nodes from {len(sensors)} sensors '
          f'({", ".join(sensors)}) -> {args.out_bag}' + (f'; {notes}' if notes else ''))
    return 0


def run_simulate_command(args):
    """Write a simulated sensor bag."""
    from vt_dynamics.estimation.sensors import sensor_subset
    from vt_dynamics.io.sensor_bags import write_sensor_bag
    if not (args.speed_kmh > 0.0 and args.length_m >= 50.0):
        raise CliError('--speed-kmh must be > 0 and --length-m >= 50')
    sensors = sensor_subset(args.sensors)
    write_sensor_bag(args.out_bag, VehicleTrackParameters(),
                     (args.speed_kmh / 3.6, args.length_m, args.seed, sensors),
                     (args.noise_mps2, args.bias_mps2), args.overwrite)
    print(f'simulate-sensors: {args.length_m:g} m at {args.speed_kmh:g} km/h, '
          f'{len(sensors)} sensors -> {args.out_bag}')
    return 0
