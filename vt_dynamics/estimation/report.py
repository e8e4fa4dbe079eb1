"""
The validation table of the estimator: cases run, figures against the issue's targets.

Targets (issue 24): D1 standard deviation per 200 m within 5 %, correlation of the D1-filtered
profile with the truth >= 0.95, wheel-force RMS within 5 %, and the normalised error squared
within its 95 % chi-square band (:func:`.validation.nees`).
"""

import json

from vt_dynamics.files import atomic_write
from vt_dynamics.model.parameters import VehicleTrackParameters

from .validation import BURN_IN_M, Case, PRIOR_TRUTH_BAND_M, validate

#: Targets of the issue.
D1_STD_TARGET_PCT = 5.0
D1_CORRELATION_TARGET = 0.95
FORCE_RMS_TARGET_PCT = 5.0
#: The study's grid: speeds [km/h], noise levels [m/s^2 RMS], sensor subsets.
STUDY_SPEEDS_KMH = (160.0, 250.0, 300.0)
STUDY_NOISE_MPS2 = (0.02, 0.1)
STUDY_SUBSETS = ('all', 'axle_boxes', 'carbody')
#: Bias added to every sensor in the study [m/s^2].
STUDY_BIAS_MPS2 = 0.05


#: What the table says about consistency, written with it (the figures quoted in it from
#: runs outside the table name their case).
FINDINGS = """## Findings

- **Why the NEES is below its band on the ORE rows** (the stated sigma too large): the
  estimator's prior is the ORE PSD times a second-order high-pass at 100 m, which leaves
  power above 100 m; the ORE profiles stop sharply at 100 m (and at 3 m). Accelerometers do
  not see those long wavelengths, so the stated sigma of the profile and of the
  irregularity under the axles carries the prior's uncertainty about them, which the ORE
  truth does not have. The `prior_ore_band` rows show it: the estimator's own prior
  restricted to 3-100 m gives NEES as low as the ORE rows, where the full prior (`prior`,
  1-1000 m) is inside the band. At 250 km/h, 0.02 m/s^2, 900 m (outside the table): the
  profile NEES was 0.27 with the prior's 3-100 m, 0.36 with 1-100 m, 0.65 (inside its band
  [0.46, 1.75]) with 3-1000 m, and the profile error 0.17 mm against 0.31 mm RMS: the
  wavelengths above 100 m make the difference, not those below 3 m. This is a mismatch of
  the truth with the declared prior, not a defect of the filter or of the NEES (which uses
  the smoothed covariance for the smoothed nodes and the filtered one for the axles); the
  prior was not changed towards the number.
- **The force NEES** is low on every truth (0.54-0.62 on the prior rows): the declared
  input noise (1 um per axle and internal step) overstates the model error of the
  interpolated input (see the estimation page).
- **The steady state.** At a constant speed the estimator switches from the full covariance
  recursion to its recorded periodic steady state after 250-480 m (estimation page); the
  figures above are mostly from the steady state. Against the full recursion at every sample
  with 0.5 m nodes (the table before the steady state, same cases): the D1 sigma errors
  changed by -0.13 to +0.19 percentage points, the D1 correlations by at most 0.0003, the
  force RMS errors by at most 1.3 points on the carbody rows (0.01 elsewhere).
- **More sensors, lower D1 correlation** (not explained yet, narrowed down). At 250 km/h,
  900 m, seed 1 (outside the table), the RMS of the D1-filtered (3-25 m) profile error was
  0.019 mm with the axle boxes alone and 0.065-0.076 mm as soon as any bogie or carbody
  sensor is added (all 0.065, axle boxes + bogies 0.076, axle boxes + carbody 0.071,
  bogies + carbody without axle boxes 0.067), in every sub-band (3-8 m: 0.008 against
  0.034 mm; 15-25 m: 0.017 against 0.058 mm), with the estimate's D1 sigma 1.9-2.4 % too
  large against 1.4 % too small; while the error above 25 m falls from 0.41 to 0.14-0.16 mm.
  It is not the sensor noise: at a tenth of it (0.002 m/s^2, declared and applied) the D1
  error is 0.063 mm (all) and 0.019 mm (axle boxes). It is not the sensor rows: the
  estimator's own discrete model driven by the truth's exact profile reproduces the
  engine's accelerations within 0.0001-0.0007 m/s^2 RMS at the bogies and the carbody
  (0.004 at the axle boxes, the engine's spline input), far below the noise. It comes with
  the wavelengths above 25 m being pinned down: the axle boxes alone with a tenth of the
  declared input noise (1e-7 m) at 160 km/h go the same way (error above 25 m 0.68 ->
  0.19 mm, D1 error 0.053 -> 0.084 mm, D1 sigma ratio 0.94 -> 1.026), while every sensor
  at 250 km/h hardly moves with it (0.065 -> 0.063 mm). So the D1 band takes an error of
  about 0.06-0.08 mm (and 2 % too much D1 sigma) whenever the long wavelengths are
  estimated well; why the long-wavelength information leaks into 3-25 m is open.
- **The D1 misses of the 5 % target** (the largest deviation over about 30 overlapping
  200 m windows): with the axle boxes alone at 160 km/h (7.5-7.6 %) the estimate's D1 sigma
  is too small (ratio 0.94 over 900 m, the error mostly at 15-25 m), and not for the noise:
  0.940 at a tenth of the sensor noise too. The limit there is the declared input noise
  (with a tenth of it the ratio is 1.026, the case above). The misses with every sensor at
  0.1 m/s^2 (5.2-5.6 %) and with the carbody are on the too-large side (ratio 1.02 at
  250 km/h, 0.1 m/s^2, all: the leak above plus noise). Not tuned.
"""


def study_cases(length_m, speeds=STUDY_SPEEDS_KMH, noise=STUDY_NOISE_MPS2,
                subsets=STUDY_SUBSETS, seed=1):
    """Return the study's cases: the grid on ORE truth, then prior and prior-band rows."""
    cases = [Case(v, n, s, STUDY_BIAS_MPS2, length_m, seed, 'ore')
             for v in speeds for n in noise for s in subsets]
    cases += [Case(v, noise[0], subsets[0], STUDY_BIAS_MPS2, length_m, seed, truth)
              for truth in ('prior', 'prior_ore_band') for v in speeds]
    return cases


def _nees_cell(value):
    mean, low, high, n = value
    mark = '' if low <= mean <= high else (' (low)' if mean < low else ' (HIGH)')
    return f'{mean:.2f} [{low:.2f}, {high:.2f}] n={n}{mark}'


def verdicts(figures):
    """Return the pass/fail of each target for one case's figures, as a dict of bools."""
    def inside(value):
        return value[1] <= value[0] <= value[2]
    return {
        'd1_std': figures['d1_std_error_pct'] <= D1_STD_TARGET_PCT,
        'd1_correlation': figures['d1_correlation'] >= D1_CORRELATION_TARGET,
        'force_rms': figures['force_rms_error_pct'] <= FORCE_RMS_TARGET_PCT,
        'nees_profile': inside(figures['profile_nees']),
        'nees_axle': inside(figures['axle_nees']),
        'nees_force': inside(figures['force_nees']),
    }


def table_markdown(results):
    """Return the Markdown table of the results (one row per case)."""
    lines = ['| speed [km/h] | noise [m/s^2] | sensors | truth | D1 sigma [mm] | '
             'D1 sigma err max [%] | D1 corr | force RMS err max [%] | NEES profile | '
             'NEES axle z | NEES force | targets met |',
             '|---|---|---|---|---|---|---|---|---|---|---|---|']
    for f in results:
        v = verdicts(f)
        failed = [name for name, ok in v.items() if not ok]
        lines.append(
            f"| {f['speed_kmh']:.0f} | {f['noise_mps2']:g} | {f['sensors']} | {f['truth']} | "
            f"{f['d1_std_true_mm']:.3f} | {f['d1_std_error_pct']:.2f} | "
            f"{f['d1_correlation']:.4f} | {f['force_rms_error_pct']:.2f} | "
            f"{_nees_cell(f['profile_nees'])} | {_nees_cell(f['axle_nees'])} | "
            f"{_nees_cell(f['force_nees'])} | "
            f"{'all' if not failed else 'not: ' + ', '.join(failed)} |")
    return '\n'.join(lines) + '\n'


def study_markdown(results, command):
    """Return the whole generated page: how it was made, the table, the raw figures."""
    length = results[0]['length_m'] if results else 0.0
    return (
        '# Estimator validation table (generated)\n\n'
        f'Generated by `{command}`; do not edit by hand.\n\n'
        f'Each row: the forward engine over {length:.0f} m of profile at a constant speed, '
        "the sensors' accelerations with white noise of the stated RMS and a bias of "
        f'{STUDY_BIAS_MPS2} m/s^2 on every sensor, the estimator told the noise level (its '
        'bias prior: 0.1 m/s^2), its figures after a start of '
        f'{BURN_IN_M:.0f} m. Truth `ore`: the ORE profiles (3-100 m) of the irregularity '
        f"source; `prior`: a profile drawn from the estimator's declared prior "
        f'({PRIOR_TRUTH_BAND_M[0]:g}-{PRIOR_TRUTH_BAND_M[1]:g} m), on which a consistent '
        'filter must land inside the NEES band. NEES cells: mean [95 % band] and the number '
        'of decorrelated samples; (low) = stated sigma too large, (HIGH) = too small. '
        f'Targets: D1 sigma within {D1_STD_TARGET_PCT:g} %, D1 correlation >= '
        f'{D1_CORRELATION_TARGET}, force RMS within {FORCE_RMS_TARGET_PCT:g} %.\n\n'
        + table_markdown(results) + '\n' + FINDINGS
        + '\n<details><summary>figures (JSON)</summary>\n\n```json\n'
        + json.dumps(results, indent=1) + '\n```\n\n</details>\n')


def run_validation_study(cases, params=None, progress=None):
    """
    Validate the estimator on every case; return the figures of each, in order.

    ``params`` is the vehicle (default: Table 1 of the paper); ``progress(number, total,
    case)`` is called before each case (a case takes seconds to minutes).
    """
    params = VehicleTrackParameters() if params is None else params
    results = []
    for number, case in enumerate(cases, 1):
        if progress is not None:
            progress(number, len(cases), case)
        results.append(validate(params, case))
    return results


def write_validation_study(results, command, out_path=None, json_path=None):
    """Write the figures (JSON, if ``json_path``) and the page (if ``out_path``); return it."""
    page = study_markdown(results, command)
    if json_path:
        atomic_write(json_path, json.dumps(results, indent=1) + '\n')
    if out_path:
        atomic_write(out_path, page)
    return page
