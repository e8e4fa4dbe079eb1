"""
The study's Hertz contact cases: both laws against a stiff solver, for the validation page.

Rendered into ``comparison.md`` of ``vt-dynamics study`` (not ``--quick``) and into
docs/validation.md; the runs are :func:`.hertz_validation.compare_case`'s.
"""

import math

from vt_dynamics.engine.hertz_contact import HertzLaw
from vt_dynamics.studies.hertz_validation import (compare_case, DURATION_TOLERANCE, PEAK_TOLERANCE,
                                                  RMS_TOLERANCE)

#: The cases of the report, in order.
HERTZ_CASES = ('ore', 'joint', 'flat')


def hertz_cases(params, progress=None):
    """Run every case of :data:`HERTZ_CASES` (the ORE one shortened to 300 m): a list of dicts."""
    results = []
    for name in HERTZ_CASES:
        if progress is not None:
            progress(f'Hertz contact: {name} through both laws and the stiff reference')
        results.append(compare_case(params, name, shortened=True))
    return results


def _percent(value, reference):
    if not (math.isfinite(value) and math.isfinite(reference)) or reference == 0.0:
        return 'n/a'
    return f'{100.0 * (value / reference - 1.0):+.1f} %'


def _rows(result):
    """Table rows (quantity, reference, Hertz, linear) of one case."""
    kn, ms = 1e-3, 1e3
    reference, hertz, linear = result['reference'], result['hertz'], result['linear']
    rows = [('force RMS, leading wheel [kN]', reference.rms_n * kn, hertz.rms_n * kn,
             linear.rms_n * kn, RMS_TOLERANCE, hertz.rms_n, linear.rms_n, reference.rms_n)]
    if reference.loss_duration_s > 0.0:
        rows.append(('contact-loss duration [ms]', reference.loss_duration_s * ms,
                     hertz.loss_duration_s * ms, linear.loss_duration_s * ms,
                     DURATION_TOLERANCE, hertz.loss_duration_s, linear.loss_duration_s,
                     reference.loss_duration_s))
        rows.append(('landing impact: peak Q0 + dQ after it [kN]', reference.landing_peak_n * kn,
                     hertz.landing_peak_n * kn, linear.landing_peak_n * kn, PEAK_TOLERANCE,
                     hertz.landing_peak_n, linear.landing_peak_n, reference.landing_peak_n))
    return rows


def hertz_markdown(results, params):
    """Return the Markdown section of the Hertz cases (a level-2 heading and its text)."""
    law = HertzLaw.from_params(params)
    lines = [
        '## Beyond the linearised contact: Hertz with loss of contact',
        '',
        f'The Hertz law Q = C_H delta^1.5 (delta > 0, else 0) with C_H = Q0 / delta_0^1.5, '
        f'delta_0 = 3 Q0 / (2 k_H): {law.coefficient_n_per_m15:.4g} N/m^1.5 and '
        f'{law.static_compression_m * 1e6:.1f} um for Q0 = {law.static_load_n * 1e-3:.2f} kN and '
        f'k_H = {law.stiffness_n_per_m * 1e-9:g} GN/m (the same tangent stiffness at the static '
        'load). Each case runs through the engine as the node calls it (one sample per call, '
        '1 kHz output, default substeps) under both laws; the reference is an LSODA '
        'integration (`solve_ivp`, rtol 1e-9; 1e-7 on the ORE track; it agrees with Radau to '
        'within 1e-7, checked by `test_hertz_validation`) of the same continuous '
        'model under the Hertz law '
        "with the engine's own inputs, piecewise linear between its internal steps, restarted "
        'at every kink of the input and at every contact event (a wheel leaving or landing, '
        'located by `events`). Figures of the leading wheel at the output instants: the '
        'contact-loss duration counts the output samples with no contact force (x 1 ms), the '
        'landing peak is the largest total force after the first of them. Targets: RMS within '
        f'{100 * RMS_TOLERANCE:g} % (no lift-off), loss duration within '
        f'{100 * DURATION_TOLERANCE:g} % and landing peak within {100 * PEAK_TOLERANCE:g} % '
        '(severe defects); the linear column shows what linearisation costs.',
        '']
    for result in results:
        case = result['case']
        lines += [f'### {case.label}, {case.speed_kmh:g} km/h', '',
                  '| Quantity | Reference (Hertz) | Hertz law | vs reference | Linear law | '
                  'vs reference |',
                  '|---|---|---|---|---|---|']
        for label, ref, hertz, linear, _, h_raw, l_raw, r_raw in _rows(result):
            lines.append(f'| {label} | {ref:.2f} | {hertz:.2f} | {_percent(h_raw, r_raw)} | '
                         f'{linear:.2f} | {_percent(l_raw, r_raw)} |')
        intervals = result['reference_intervals_s']
        if intervals:
            first = intervals[0]
            lines += ['', f'The reference located {len(intervals)} contact losses of the leading '
                      'wheel; '
                      f'the first from {first[0]:.4f} s to {first[1]:.4f} s '
                      f'({1e3 * (first[1] - first[0]):.2f} ms), '
                      f'{1e3 * sum(b - a for a, b in intervals):.2f} ms in all.']
        lines.append('')
    return '\n'.join(lines)


def hertz_csv_rows(results):
    """Return (header, rows) of the cases for ``hertz_contact.csv``."""
    header = ['case', 'quantity', 'reference', 'hertz', 'linear']
    rows = []
    for result in results:
        for label, ref, hertz, linear, *_ in _rows(result):
            rows.append([result['case'].name, label, ref, hertz, linear])
    return header, rows
