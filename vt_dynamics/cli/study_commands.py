"""
The ``study``, ``modes`` and ``sigma`` subcommands: Section 4 of the paper and quick looks.

``study`` reproduces Figs. 2-6 (CSV of every curve, PNG figures, a Markdown comparison with
every number the paper states in Section 4); ``modes`` prints the natural frequency table;
``sigma`` evaluates the RMS dynamic wheel forces (43) at one speed.
"""

import json
import math
import os
import sys

import numpy as np

from vt_dynamics.checks import require_int
from vt_dynamics.cli.main import CliError
from vt_dynamics.files import atomic_write
from vt_dynamics.model.frequency import best_primary_damping, DEFAULT_FREQUENCY_POINTS, sigma_q
from vt_dynamics.model.modes import modal_analysis
from vt_dynamics.model.ore import track_level
from vt_dynamics.model.parameters import VehicleTrackParameters
from vt_dynamics.studies.paper_comparison import at_bound, validation_markdown
from vt_dynamics.studies.paper_study import (kmh_to_mps, PAPER_DAMPING_GRID, run_study,
                                             STUDIED_AXLE, StudyPlan)
from vt_dynamics.studies.study_output import write_study

#: Default output folder of ``study``.
DEFAULT_STUDY_DIR = os.path.join('out', 'study')
#: ``--quick``: integration points, damping grid (step 0.04) and minimiser tolerance.
QUICK_POINTS = 400
QUICK_DAMPING_GRID = np.round(np.arange(3, 41, 4) * 0.01, 2)
QUICK_TOLERANCE = 1e-3


def register(subparsers):
    """Add the ``study``, ``modes`` and ``sigma`` subcommands."""
    study = subparsers.add_parser(
        'study', help='reproduce Section 4 (Figs. 2-6, comparison with the paper)',
        description='Sweep the primary damping ratio as in Figs. 2-6 of the paper; write CSV '
                    'files, PNG figures and comparison.md (paper vs this project).')
    study.add_argument('--out', default=DEFAULT_STUDY_DIR,
                       help=f'output folder (default {DEFAULT_STUDY_DIR})')
    _add_track_argument(study)
    study.add_argument('--points', default=None, metavar='N',
                       help=f'integration points per sigma_Q (default {DEFAULT_FREQUENCY_POINTS},'
                            f' {QUICK_POINTS} with --quick)')
    _add_params_argument(study)
    study.add_argument('--quick', action='store_true',
                       help='coarse run for smoke tests: 10 damping values, fewer points')
    study.add_argument('--no-hertz', dest='hertz', action='store_false',
                       help='leave out the Hertz contact cases (their stiff references take '
                            'half a minute or more); the figures and tables of Section 4 are '
                            'the same')
    study.add_argument('--validation', metavar='PATH',
                       help='also write the validation report (conventions, paper vs this '
                            'project, trends) to PATH, e.g. doc/validation.md')
    study.set_defaults(func=run_study_command)

    modes = subparsers.add_parser(
        'modes', help='print the natural frequencies of the vehicle-track system',
        description='Natural frequencies, damping ratios, dominant DOF group and symmetry.')
    _add_params_argument(modes)
    modes.set_defaults(func=run_modes_command)

    sigma = subparsers.add_parser(
        'sigma', help='RMS dynamic wheel forces at one speed (eq. 43)',
        description='sigma_Q of the four axles over 3-100 m wavelengths, optionally the best '
                    'primary damping.')
    sigma.add_argument('--speed-kmh', required=True, metavar='V', help='speed [km/h]')
    _add_track_argument(sigma)
    _add_params_argument(sigma)
    sigma.add_argument('--best-damping', action='store_true',
                       help='also search the primary damping ratio minimising sigma_Q')
    sigma.add_argument('--axle', metavar='N|worst',
                       help='axle (1-4) whose sigma_Q the best damping minimises, or "worst" '
                            'for the largest of the four (default 4; needs --best-damping)')
    sigma.add_argument('--json', action='store_true', help='print JSON instead of a table')
    sigma.set_defaults(func=run_sigma_command)


def _add_track_argument(parser):
    parser.add_argument('--track', default='low', metavar='low|high|A',
                        help='ORE track level: low (A = 4.032e-7 m rad), high '
                             '(A = 1.080e-6 m rad) or A itself [m rad] (default low)')


def _add_params_argument(parser):
    parser.add_argument('--params', default=None, metavar='FILE.yaml',
                        help='parameter file (default: Table 1 of the paper)')


def _load_params(path):
    return VehicleTrackParameters() if path is None else VehicleTrackParameters.from_yaml(path)


def _parse_track(text):
    """Return a track level for ORE functions: a preset name or a positive A [m rad]."""
    if text in ('low', 'high'):
        return text
    try:
        value = float(text)
    except ValueError:
        raise CliError(f'--track {text!r} is not known: expected low, high or a positive '
                       'number A [m rad]') from None
    if not (math.isfinite(value) and value > 0.0):
        raise CliError(f'--track {text!r} must be low, high or a positive finite A [m rad]')
    return value


# ---------------------------------------------------------------------------------------------
# study
# ---------------------------------------------------------------------------------------------

def run_study_command(args):
    """Run the Section 4 study and write its files; returns the exit code."""
    track = _parse_track(args.track)
    default_points = QUICK_POINTS if args.quick else DEFAULT_FREQUENCY_POINTS
    n_points = (default_points if args.points is None
                else require_int('--points', args.points, 16, ' '))
    params = _load_params(args.params)
    out_dir = args.out
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise CliError(f'--out {out_dir!r} exists and is not a folder')

    def progress(message):
        print(f'study: {message}', file=sys.stderr, flush=True)

    if args.quick:
        plan = StudyPlan(params, track, n_points, QUICK_DAMPING_GRID, tolerance=QUICK_TOLERANCE,
                         fig2_best_axles=(STUDIED_AXLE,), crossing_scan=12)
    else:
        plan = StudyPlan(params, track, n_points, PAPER_DAMPING_GRID, hertz=args.hertz)
    result = run_study(plan, progress)
    paths = write_study(result, out_dir, progress)
    print(f'wrote {len(paths)} files to {out_dir}:')
    for path in paths:
        print(f'  {path}')
    if args.validation:
        command = 'vt-dynamics study' + (' --quick' if args.quick else '') + (
            '' if args.hertz or args.quick else ' --no-hertz') + (
            f' --track {args.track}' if args.track != 'low' else '') + (
            f' --params {args.params}' if args.params else '') + (
            f' --validation {args.validation}')
        atomic_write(args.validation, validation_markdown(result, command))
        print(f'wrote {args.validation}')
    return 0


# ---------------------------------------------------------------------------------------------
# modes and sigma
# ---------------------------------------------------------------------------------------------

def run_modes_command(args):
    """Print the natural frequency table; returns the exit code."""
    analysis = modal_analysis(_load_params(args.params))
    print(f'{"#":>3} {"frequency [Hz]":>15} {"damping ratio":>14}  {"label":<26} symmetry')
    for number, mode in enumerate(analysis.modes, start=1):
        print(f'{number:>3} {mode.frequency_hz:>15.3f} {mode.damping_ratio:>14.4f}  '
              f'{mode.label:<26} {mode.symmetry}')
    for pole in analysis.real_poles_rad_s:
        print(f'overdamped real pole {pole:.4g} rad/s')
    return 0


def run_sigma_command(args):
    """Evaluate sigma_Q at one speed (optionally the best damping); returns the exit code."""
    try:
        speed_kmh = float(args.speed_kmh)
    except ValueError:
        raise CliError(f'--speed-kmh {args.speed_kmh!r} must be a number [km/h]') from None
    if not (math.isfinite(speed_kmh) and speed_kmh > 0.0):
        raise CliError(f'--speed-kmh {args.speed_kmh!r} must be a positive finite speed [km/h]')
    track = _parse_track(args.track)
    if args.axle is not None and not args.best_damping:
        raise CliError('--axle selects the axle of --best-damping; give --best-damping too')
    axle = STUDIED_AXLE
    if args.axle is not None:
        if args.axle == 'worst':
            axle = None
        elif args.axle in ('1', '2', '3', '4'):
            axle = int(args.axle)
        else:
            raise CliError(f'--axle {args.axle!r} must be 1, 2, 3, 4 or worst')
    params = _load_params(args.params)
    speed_mps = kmh_to_mps(speed_kmh)
    sigmas = sigma_q(params, speed_mps, track)
    report = {
        'speed_kmh': speed_kmh,
        'track': track,
        'track_level_m_rad': track_level(track),
        'primary_damping_ratio': params.primary_damping_ratio,
        'secondary_damping_ratio': params.secondary_damping_ratio,
        'sigma_q_n': [float(s) for s in sigmas],
    }
    best = None
    if args.best_damping:
        best = best_primary_damping(params, speed_mps, axle, track)
        report['best_damping'] = {
            'axle': 'worst' if axle is None else axle,
            'minimised_axle': best.axle,
            'primary_damping_ratio': best.primary_damping_ratio,
            'sigma_n': best.sigma_n,
            'sigma_q_n': list(best.sigma_all_n),
            'at_search_bound': at_bound(best.primary_damping_ratio),
        }
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(f'speed {speed_kmh:g} km/h, track {track!r} (A = {track_level(track):.4g} m rad), '
          f'wavelengths 3-100 m, zeta_b = {params.primary_damping_ratio:.4f}, '
          f'zeta_c = {params.secondary_damping_ratio:.4f}')
    print('axle  sigma_Q [N]')
    for number, value in enumerate(sigmas, start=1):
        print(f'{number:>4}  {value:11.1f}')
    if best is not None:
        which = 'the worst axle' if axle is None else f'axle {axle}'
        note = ' (at the search bound: no interior minimum)' if at_bound(
            best.primary_damping_ratio) else ''
        print(f'best primary damping for {which}: zeta_b = {best.primary_damping_ratio:.4f}, '
              f'sigma_Q{best.axle} = {best.sigma_n:.1f} N{note}')
        print('  sigma_Q at the best damping [N]: '
              + ', '.join(f'{s:.1f}' for s in best.sigma_all_n))
    return 0
