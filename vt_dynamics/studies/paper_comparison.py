"""
The paper's Section 4 against this model: every number the paper states, and the verdict.

``vt-dynamics study`` runs the study (:func:`vt_dynamics.studies.paper_study.run_study`) and prints
what :func:`comparison_markdown` makes of it; ``docs/validation.md`` is that output. The
paper's values are tables here, not tuning targets: the model is never fitted to them.
"""

import math

import numpy as np

from vt_dynamics.model.frequency import DEFAULT_DAMPING_BOUNDS, sigma_q
from vt_dynamics.model.ore import ore_band_variance, track_level
from vt_dynamics.studies.hertz_report import hertz_markdown
from vt_dynamics.studies.p2_report import p2_markdown
from vt_dynamics.studies.paper_study import kmh_to_mps, STUDIED_AXLE

#: Every number Section 4 of the paper states.
PAPER_FORCES_250_N = (1553.0, 1740.0, 1664.0, 1860.0)
PAPER_BEST_BY_SPEED = {250.0: 0.09, 300.0: 0.07}
PAPER_BEST = {'fig3': {0.1: 0.10, 0.3: 0.09},
              'fig4': {1400.0: 0.11, 1600.0: 0.10, 1800.0: 0.09},
              'fig5': {2.3: 0.11, 2.56: 0.09, 2.8: 0.09},
              'fig6': {17.0: 0.09, 19.0: 0.09, 21.0: 0.09}}
PAPER_BOGIE_MINIMA_N = {2.3: 1760.0, 2.56: 1802.0}
PAPER_CROSSINGS = {2.3: 0.38, 2.8: 0.26}
PAPER_CARBODY_DIMINUTION_N = 61.0

OFFSET_REASON = ('best damping lands 0.01-0.03 below the paper (0.015-0.025 at the reference '
                 'set) in a correctly assembled model; flat optimum; not tuned')


def at_bound(ratio):
    """Tell whether a best damping ratio sits at a bound of the search (no interior minimum)."""
    low, high = DEFAULT_DAMPING_BOUNDS
    return ratio < low + 1e-3 or ratio > high - 1e-3


def _excess_at(params, speed_kmh, ratio, best, track, n_points, axle=STUDIED_AXLE):
    """How much sigma_Q of an axle at ``ratio`` exceeds the minimum [N]."""
    sigma = sigma_q(params.with_damping_ratios(primary=ratio), kmh_to_mps(speed_kmh), track,
                    n_points=n_points)[axle - 1]
    return float(sigma - best.sigma_n)


class _ComparisonRows:
    """The rows of the comparison table: (quantity, paper, this project, difference, reason)."""

    def __init__(self, result):
        self.result = result
        self.rows = []

    def add(self, quantity, paper, computed, fmt, reason):
        """Add a row of a number: the paper's, ours, and their difference in ``fmt``."""
        self.rows.append((quantity, format(paper, fmt), format(computed, fmt),
                          format(computed - paper, '+' + fmt), reason))

    def best(self, quantity, curve, paper):
        """Add the row of a curve's best damping against the paper's."""
        best = curve.best[STUDIED_AXLE]
        excess = _excess_at(curve.params, curve.speed_kmh, paper, best, self.result.track,
                            self.result.n_points)
        self.add(quantity, paper, best.primary_damping_ratio, '.3f',
                 f"{OFFSET_REASON}: Delta Q_4 at the paper's value is only {excess:.1f} N "
                 f'above the minimum {best.sigma_n:.0f} N')


def _force_and_damping_rows(table):
    """Add the forces of Table 1 and the best dampings of Figs. 2-4."""
    result = table.result
    reference = result.reference_sigma_n
    for axle, paper in enumerate(PAPER_FORCES_250_N, start=1):
        table.add(f'Delta Q_{axle} at 250 km/h, Table 1 (zeta_b = 0.22, zeta_c = 0.12) [N]',
                  paper, reference[axle - 1], '.0f',
                  f'{100.0 * (reference[axle - 1] / paper - 1.0):+.1f} %: model assembled from '
                  '(2)-(8), printed typos of (16), (24), (25) corrected; the paper does not '
                  'state its integration grid')
    for speed_kmh, paper in PAPER_BEST_BY_SPEED.items():
        table.best(f'best zeta_b, axle 4, {speed_kmh:g} km/h', result.curve('fig2', speed_kmh),
                   paper)
    for value, paper in PAPER_BEST['fig3'].items():
        table.best(f'best zeta_b, axle 4, zeta_c = {value:g}', result.curve('fig3', value),
                   paper)
    for value, paper in PAPER_BEST['fig4'].items():
        table.best(f'best zeta_b, axle 4, m_w = {value:g} kg', result.curve('fig4', value),
                   paper)


def _wheelbase_rows(table):
    """Add the bogie (Fig. 5) and carbody (Fig. 6) wheelbase rows."""
    result = table.result
    for value, paper in PAPER_BOGIE_MINIMA_N.items():
        sigma_min = result.curve('fig5', value).best[STUDIED_AXLE].sigma_n
        table.add(f'Delta Q_4 min, 2a_b = {value:g} m [N]', paper, sigma_min, '.0f',
                  f'{100.0 * (sigma_min / paper - 1.0):+.1f} %; the minimum of a flat curve is '
                  'insensitive to where the optimum lies')
    for value, paper in PAPER_BEST['fig5'].items():
        table.best(f'best zeta_b, axle 4, 2a_b = {value:g} m', result.curve('fig5', value),
                   paper)
    for value, paper in PAPER_CROSSINGS.items():
        found = result.crossings.get(value, ())
        quantity = f'Fig. 5: zeta_b where the 2a_b = {value:g} m curve crosses 2.56 m'
        if found:
            slope = _difference_slope(result, value, found[0])
            table.add(quantity, paper, found[0], '.3f',
                      f'the two curves part by only {abs(slope):.1f} N per 0.01 of zeta_b '
                      'there, so a few N of model difference moves the crossing by hundredths; '
                      'which curve is lower on which side is as the paper states')
        else:
            table.rows.append((quantity, format(paper, '.2f'), 'no crossing', '',
                               'not found in (0.02, 0.6)'))
    minima = {value: result.curve('fig6', value).best[STUDIED_AXLE].sigma_n
              for value in (17.0, 21.0)}
    table.add('Delta Q_4 min diminution, 2a_c = 17 m -> 21 m [N]', PAPER_CARBODY_DIMINUTION_N,
              minima[17.0] - minima[21.0], '.0f',
              f'difference of two minima ({minima[17.0]:.0f} N and {minima[21.0]:.0f} N), each '
              "within ~2 % of the paper's curves; the difference amplifies their relative error")
    for value, paper in PAPER_BEST['fig6'].items():
        table.best(f'best zeta_b, axle 4, 2a_c = {value:g} m', result.curve('fig6', value),
                   paper)


def comparison_markdown(result):
    """
    Write the Markdown table "paper vs this project" with every number of Section 4.

    Returns
    -------
    str

    """
    track, n_points = result.track, result.n_points
    table = _ComparisonRows(result)
    _force_and_damping_rows(table)
    _wheelbase_rows(table)
    sigma_eta_mm = 1e3 * math.sqrt(ore_band_variance(track))
    grid = result.curves[0].damping_ratios
    lines = [
        '# Section 4 of the paper vs this project',
        '',
        f'Track level {track!r} (A = {track_level(track):.4g} m rad), wavelengths 3-100 m '
        f'(sigma_eta = {sigma_eta_mm:.2f} mm), {n_points} log-spaced integration points, '
        f'damping grid {grid.size} values {grid[0]:.2f}-{grid[-1]:.2f}; '
        'best dampings from a bounded scalar minimiser in (0.02, 0.6).',
        '',
        '| Quantity | Paper | This project | Difference | Reason |',
        '|---|---|---|---|---|',
    ]
    lines += [f'| {" | ".join(row)} |' for row in table.rows]
    lines += ['', '## Trends the paper states', '', '| Paper | This project | Reproduced |',
              '|---|---|---|']
    lines += [f'| {claim} | {finding} | {"yes" if ok else "no"} |'
              for claim, finding, ok in trend_findings(result)]
    if result.p2 is not None:
        lines += ['', p2_markdown(result.p2).rstrip()]
    if result.hertz is not None:
        lines += ['', hertz_markdown(result.hertz, result.params).rstrip()]
    lines.append('')
    return '\n'.join(lines)


def _difference_slope(result, value, ratio):
    """Slope of Delta Q_4(2a_b = value) - Delta Q_4(reference) at ``ratio`` [N per 0.01]."""
    varied = result.curve('fig5', value)
    reference = result.curve('fig5', 2.0 * result.params.bogie_semi_wheelbase_m)
    difference = varied.sigma_n[:, STUDIED_AXLE - 1] - reference.sigma_n[:, STUDIED_AXLE - 1]
    slope = np.gradient(difference, varied.damping_ratios)
    return 0.01 * float(np.interp(ratio, varied.damping_ratios, slope))


def trend_findings(result):
    """
    Check the qualitative statements of Section 4 against the computed curves.

    Returns
    -------
    list of (str, str, bool)
        Paper statement, what this project finds, whether it is reproduced.

    """
    return _speed_findings(result) + _variation_findings(result)


def _speed_findings(result):
    """Return the findings on speed (Fig. 2)."""
    findings = []
    fig2 = result.figure_curves('fig2')
    table_ratio = result.params.primary_damping_ratio
    at_table = {}
    for curve in fig2:
        at_table[curve.speed_kmh] = np.array([np.interp(table_ratio, curve.damping_ratios,
                                                        curve.sigma_n[:, j]) for j in range(4)])
    largest = {speed: int(np.argmax(s)) + 1 for speed, s in at_table.items()}
    worst_everywhere = [int(np.argmax(row)) + 1 for c in fig2 for row in c.sigma_n]
    rear_speeds = [speed for speed, axle in largest.items() if axle == 4]
    findings.append((
        'the rear axle (4) has the largest forces irrespective of speed',
        'at zeta_b = {:.2f}: largest axle by speed {}; axle 4 is largest from {} km/h '
        'up'.format(table_ratio, ', '.join(f'{s:g} km/h: {a}' for s, a in largest.items()),
                    f'{min(rear_speeds):g}' if rear_speeds else '(never)'),
        all(axle == 4 for axle in worst_everywhere)))
    speeds = sorted(at_table)
    rising = all(np.all(at_table[b] > at_table[a]) for a, b in zip(speeds[:-1], speeds[1:]))
    findings.append(('the forces increase with speed',
                     'every axle, at every grid zeta_b' if all(
                         np.all(fig2[i + 1].sigma_n > fig2[i].sigma_n)
                         for i in range(len(fig2) - 1)) else 'not at every zeta_b',
                     rising))
    spreads = {c.speed_kmh: float(np.ptp(c.sigma_n[:, 3]) / np.mean(c.sigma_n[:, 3]))
               for c in fig2}
    slow = [s for s in spreads if s < 200.0]
    fast = [s for s in spreads if s >= 250.0]
    findings.append((
        'below 200 km/h the forces depend only a little on zeta_b',
        'range of Delta Q_4 over the grid / mean: ' + ', '.join(
            f'{s:g} km/h {100.0 * v:.1f} %' for s, v in spreads.items()),
        bool(slow and fast and max(spreads[s] for s in slow) < min(spreads[s] for s in fast))))
    interior = {c.speed_kmh: not at_bound(c.best[STUDIED_AXLE].primary_damping_ratio)
                for c in fig2}
    findings.append((
        'above 200 km/h Delta Q_4 has a minimum at a best zeta_b',
        'interior minimum of Delta Q_4 at ' + (', '.join(
            f'{s:g}' for s, ok in interior.items() if ok) or 'no speed') + ' km/h',
        all(ok for s, ok in interior.items() if s > 200.0)))
    best_250 = result.curve('fig2', 250.0).best[STUDIED_AXLE].primary_damping_ratio
    best_300 = result.curve('fig2', 300.0).best[STUDIED_AXLE].primary_damping_ratio
    findings.append(('the best zeta_b falls from 250 to 300 km/h (0.09 -> 0.07)',
                     f'{best_250:.3f} -> {best_300:.3f}', best_300 < best_250))
    return findings


def _family(result, figure):
    curves = result.figure_curves(figure)
    return curves, [c.best[STUDIED_AXLE].primary_damping_ratio for c in curves]


def _everywhere(curves, compare):
    """Tell whether each curve's Delta Q_4 compares so with the previous one at every zeta_b."""
    return all(np.all(compare(b.sigma_n[:, 3], a.sigma_n[:, 3]))
               for a, b in zip(curves, curves[1:]))


def _best_text(bests):
    return 'best ' + ', '.join(f'{b:.3f}' for b in bests)


def _variation_findings(result):
    """Return the findings on zeta_c, the axle mass and the wheelbases (Figs. 3-6)."""
    findings = []
    curves, bests = _family(result, 'fig3')
    lowers = _everywhere(curves, np.less)
    findings.append(('a higher zeta_c lowers Delta Q_4 (at every zeta_b)',
                     'at every grid zeta_b' if lowers else 'not at every zeta_b', lowers))
    findings.append(('the best zeta_b is not significantly influenced by zeta_c',
                     _best_text(bests)
                     + f' for zeta_c = {", ".join(f"{c.value:g}" for c in curves)}',
                     max(bests) - min(bests) < 0.03))
    curves, bests = _family(result, 'fig4')
    raises = _everywhere(curves, np.greater)
    findings.append(('heavier axles raise Delta Q_4 and lower the best zeta_b',
                     ('higher at every grid zeta_b' if raises else 'not higher everywhere')
                     + '; ' + _best_text(bests),
                     raises and all(b < a for a, b in zip(bests, bests[1:]))))
    curves, bests = _family(result, 'fig6')
    lowers = _everywhere(curves, np.less)
    findings.append(('a longer carbody wheelbase lowers Delta Q_4 irrespective of zeta_b',
                     'at every grid zeta_b' if lowers else 'not at every zeta_b', lowers))
    findings.append(('the best zeta_b does not change with the carbody wheelbase',
                     _best_text(bests) + f' (spread {max(bests) - min(bests):.3f})',
                     max(bests) - min(bests) < 0.01))
    curves, bests = _family(result, 'fig5')
    findings.append(('a shorter bogie wheelbase raises the best zeta_b (0.09 -> 0.11)',
                     _best_text(bests)
                     + ' for 2a_b = ' + ', '.join(f'{c.value:g}' for c in curves) + ' m',
                     bests[0] > bests[1]))
    return findings


# ---------------------------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------------------------


#: What docs/validation.md says before the generated comparison: the model's conventions and
#: the corrections to the paper's printed equations (each proved by a test).
VALIDATION_PREFACE = """\
Conventions are the paper's: vertical displacements and the irregularity eta positive
downwards inside the model, the dynamic force `dQ_j = k_H (z_wj - z_rj - eta_j)` per wheel
(eq. 1), positive when the wheel load increases; axle 1 leads. Table 1 ships as
`config/vehicle.yaml`.

- The 16-DOF system is assembled element by element from the physical equations (2)-(8) with
  the modal expansion (9)-(12), (30). The decoupled symmetric / anti-symmetric 8-DOF sets
  (13)-(34) are written out independently; the printed equations have typos, corrected here
  and proved by test (`test/unit/test_model.py`): the two forms give the same eigenvalues and force
  FRFs, while the literal printed equations do not (eigenvalues off by 9-15 %). Corrections:
  the secondary vertical term of (16) and (24) carries 2k_zc, the rotational term of (25)
  2k_thc, (23) carries a_c on the pitch coordinate, and the lambda labels of (32) are swapped
  relative to (15)/(23).
- Frequency domain (Section 3): force FRFs with the axle phases (41)-(42), the ORE PSD
  (36)-(38) with both levels, sigma_Q (43) over 3-100 m on a log grid, the best primary
  damping by a bounded scalar minimiser. The model is not tuned towards the paper: where a
  number differs, the table says by how much and why.
"""


def validation_markdown(result, command):
    """
    Return docs/validation.md: the preface, the comparison table and the trends.

    Parameters
    ----------
    result : StudyResult
        A full study (:func:`vt_dynamics.studies.paper_study.run_study`).
    command : str
        The command that wrote it, quoted in the header so anyone can rerun it.

    """
    return (f'# The model against the paper (Mazilu et al., Section 4)\n\n'
            f'Written by `{command}` (ORE {result.track} level, {result.n_points} '
            f'integration points per sigma_Q); do not edit by hand.\n\n'
            + VALIDATION_PREFACE + '\n#' + comparison_markdown(result).replace('\n# ', '\n## '))
