"""
``vt-dynamics comfort``: predicted carbody accelerations and ride comfort at one speed.

The model's vertical carbody acceleration above the front bogie pivot, at the centre and above
the rear pivot (rigid modes and the bending modes), from the same ORE integral as sigma_Q:
the RMS, the Wb-weighted RMS a_wz (EN 12299 / ISO 8041 weighting), the Sperling index Wz and
their comfort scales, for the flexible carbody and, with ``--compare-rigid``, for the same
carbody made rigid (bending stiffness x 1e4: the first bending mode moves from 8 Hz to
800 Hz), so the effect of the flexible carbody is measured, not assumed. Parsing and printing
only: the table is :func:`vt_dynamics.studies.predicted_comfort.comfort_table`.
"""

import math

from vt_dynamics.cli.main import CliError


def register(subparsers):
    """Add the ``comfort`` subcommand."""
    parser = subparsers.add_parser(
        'comfort', help='predicted carbody accelerations and ride comfort at one speed',
        description='Carbody acceleration RMS, Wb-weighted RMS a_wz and Sperling Wz above the '
                    'front pivot, at the centre and above the rear pivot (ORE PSD, as eq. 43).')
    parser.add_argument('--speed-kmh', type=float, default=250.0, help='speed [km/h]')
    parser.add_argument('--track', choices=('low', 'high'), default='low')
    parser.add_argument('--params', metavar='FILE.yaml', help='vehicle-track parameters')
    parser.add_argument('--compare-rigid', action='store_true',
                        help='also the same carbody made rigid (bending stiffness x 1e4)')
    parser.set_defaults(func=run_comfort)


def run_comfort(args):
    """Print the table; returns the exit code."""
    from vt_dynamics.model.parameters import VehicleTrackParameters
    from vt_dynamics.studies.predicted_comfort import comfort_table, rigid_carbody
    if not (math.isfinite(args.speed_kmh) and args.speed_kmh > 0.0):
        raise CliError(f'--speed-kmh {args.speed_kmh!r} must be a positive speed [km/h]')
    params = (VehicleTrackParameters.from_yaml(args.params) if args.params
              else VehicleTrackParameters())
    speed_mps = args.speed_kmh / 3.6
    cases = [('flexible', params)]
    if args.compare_rigid:
        cases.append(('rigid', rigid_carbody(params)))
    print(f'carbody vertical acceleration at {args.speed_kmh:g} km/h, ORE {args.track} '
          '(3-100 m), predicted:')
    print(f'{"carbody":9} {"point":12} {"rms [m/s^2]":>12} {"a_wz Wb [m/s^2]":>16} '
          f'{"Wz":>6}  Sperling comfort')
    for label, case in cases:
        for point, rms, weighted, wz, comfort in comfort_table(case, speed_mps, args.track):
            print(f'{label:9} {point:12} {rms:12.4f} {weighted:16.4f} {wz:6.2f}  {comfort}')
    return 0
