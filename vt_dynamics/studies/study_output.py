"""
The files of a Section 4 study: CSV of every curve, PNG figures of Figs. 2-6, comparison.md.

:func:`study_files` and :func:`study_figures` render a :class:`~.paper_study.StudyResult` as
bytes by file name; :func:`write_study` writes them into a folder atomically, ``comparison.md``
last (its presence marks a complete set). ``vt-dynamics study`` calls it and prints the paths.
"""

import io
import os

import numpy as np

from vt_dynamics.files import atomic_write
from vt_dynamics.studies.hertz_report import hertz_csv_rows
from vt_dynamics.studies.p2_report import p2_csv_rows
from vt_dynamics.studies.paper_comparison import at_bound, comparison_markdown
from vt_dynamics.studies.paper_study import PAPER_VARIATIONS, STUDIED_AXLE

_FIGURE_TITLES = {'fig3': 'Fig. 3: secondary suspension damping, 250 km/h',
                  'fig4': 'Fig. 4: axle mass, 250 km/h',
                  'fig5': 'Fig. 5: bogie wheelbase, 250 km/h',
                  'fig6': 'Fig. 6: carbody wheelbase, 250 km/h'}
_CSV_NAMES = {'fig2': 'fig2_speed.csv', 'fig3': 'fig3_secondary_damping.csv',
              'fig4': 'fig4_axle_mass.csv', 'fig5': 'fig5_bogie_wheelbase.csv',
              'fig6': 'fig6_carbody_wheelbase.csv'}


def write_study(result, out_dir, progress=None):
    """
    Render a study's files and write them into ``out_dir`` (created), ``comparison.md`` last.

    Returns
    -------
    list of str
        The paths written, in the order written.

    """
    report = progress if progress is not None else (lambda message: None)
    report('comparing with the paper')
    files = study_files(result)
    report('rendering figures')
    files.update(study_figures(result))
    os.makedirs(out_dir, exist_ok=True)
    # comparison.md last: its presence marks a complete set.
    names = sorted(files, key=lambda name: name == 'comparison.md')
    paths = [os.path.join(out_dir, name) for name in names]
    for name, path in zip(names, paths):
        atomic_write(path, bytes(files[name]))
    return paths


def _csv_cell(value):
    if isinstance(value, str):
        return value
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    return repr(float(value))  # repr: round-trips the float exactly


def _csv(header, rows):
    lines = [','.join(header)]
    for row in rows:
        lines.append(','.join(_csv_cell(value) for value in row))
    return ('\n'.join(lines) + '\n').encode('utf-8')


def study_files(result):
    """
    Render the CSV files and ``comparison.md`` of a study.

    Returns
    -------
    dict
        File name -> content (bytes).

    """
    files = {}
    sigma_header = ['primary_damping_ratio'] + [f'sigma_q{j}_n' for j in range(1, 5)]
    for figure, name in _CSV_NAMES.items():
        curves = result.figure_curves(figure)
        if not curves:
            continue
        key = curves[0].key
        header = [key] + (['speed_kmh'] if key != 'speed_kmh' else []) + sigma_header
        rows = []
        for curve in curves:
            prefix = [curve.value] + ([curve.speed_kmh] if key != 'speed_kmh' else [])
            for ratio, sigmas in zip(curve.damping_ratios, curve.sigma_n):
                rows.append(prefix + [ratio] + list(sigmas))
        files[name] = _csv(header, rows)
    best_rows = []
    for curve in result.curves:
        for axle, best in sorted(curve.best.items()):
            best_rows.append([curve.figure, curve.key, curve.value, curve.speed_kmh, axle,
                              best.primary_damping_ratio, best.sigma_n,
                              'yes' if at_bound(best.primary_damping_ratio) else 'no'])
    files['best_damping.csv'] = _csv(
        ['figure', 'variable', 'value', 'speed_kmh', 'axle', 'best_primary_damping_ratio',
         'sigma_min_n', 'at_search_bound'], best_rows)
    crossing_rows = [[value, 2.0 * result.params.bogie_semi_wheelbase_m, ratio]
                     for value, ratios in sorted(result.crossings.items()) for ratio in ratios]
    files['fig5_crossings.csv'] = _csv(
        ['bogie_wheelbase_m', 'reference_bogie_wheelbase_m', 'primary_damping_ratio'],
        crossing_rows)
    if result.p2 is not None:
        files['p2_dipped_joint.csv'] = _csv(*p2_csv_rows(result.p2))
    if result.hertz is not None:
        files['hertz_contact.csv'] = _csv(*hertz_csv_rows(result.hertz))
    files['comparison.md'] = comparison_markdown(result).encode('utf-8')
    return files


def study_figures(result):
    """
    Render Figs. 2-6 as PNG.

    Returns
    -------
    dict
        File name -> PNG bytes.

    """
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot

    figures = {}
    fig2 = result.figure_curves('fig2')
    if fig2:
        figure, axes = pyplot.subplots(2, 2, figsize=(10, 7.5), sharex=True)
        for axle, axis in zip(range(1, 5), axes.flat):
            for curve in fig2:
                line, = axis.plot(curve.damping_ratios, curve.sigma_n[:, axle - 1],
                                  label=f'{curve.speed_kmh:g} km/h')
                _mark_best(axis, curve, axle, line.get_color())
            axis.set_title(f'({"abcd"[axle - 1]}) $\\Delta Q_{axle}$')
            axis.set_ylabel('RMS dynamic force [N]')
            axis.grid(True, alpha=0.3)
        for axis in axes[1]:
            axis.set_xlabel(r'primary damping ratio $\zeta_b$')
        axes.flat[0].legend(fontsize=8)
        figure.suptitle('Fig. 2: influence of speed (dots: best damping from the minimiser; '
                        'none drawn when it is at the search bound)', fontsize=10)
        figures['fig2_speed.png'] = _png(figure, pyplot)
    for variation in PAPER_VARIATIONS:
        curves = result.figure_curves(variation.figure)
        if not curves:
            continue
        figure, axis = pyplot.subplots(figsize=(7, 5))
        for curve, style in zip(curves, ('-', '--', ':', '-.')):
            line, = axis.plot(curve.damping_ratios, curve.sigma_n[:, STUDIED_AXLE - 1],
                              style, label=f'{variation.symbol} = {curve.value:g} '
                                           f'{variation.unit}'.rstrip())
            _mark_best(axis, curve, STUDIED_AXLE, line.get_color())
        if variation.figure == 'fig5':
            for value, ratios in sorted(result.crossings.items()):
                for ratio in ratios:
                    axis.axvline(ratio, color='0.5', lw=0.8, ls='-.')
                    axis.annotate(f'2.56 m / {value:g} m cross at {ratio:.3f}', (ratio, 0.02),
                                  xycoords=('data', 'axes fraction'), rotation=90,
                                  fontsize=7, ha='right', va='bottom')
        axis.set_xlabel(r'primary damping ratio $\zeta_b$')
        axis.set_ylabel(r'RMS dynamic force $\Delta Q_4$ [N]')
        axis.set_title(_FIGURE_TITLES[variation.figure] + ' (dots: best damping)')
        axis.grid(True, alpha=0.3)
        axis.legend()
        name = _CSV_NAMES[variation.figure].replace('.csv', '.png')
        figures[name] = _png(figure, pyplot)
    return figures


def _mark_best(axis, curve, axle, color):
    best = curve.best.get(axle)
    if best is None or at_bound(best.primary_damping_ratio):
        return
    axis.plot([best.primary_damping_ratio], [best.sigma_n], 'o', color=color, ms=5)
    axis.annotate(f'{best.primary_damping_ratio:.3f}', (best.primary_damping_ratio, best.sigma_n),
                  textcoords='offset points', xytext=(0, -11), ha='center', fontsize=7,
                  color=color)


def _png(figure, pyplot):
    buffer = io.BytesIO()
    figure.tight_layout()
    figure.savefig(buffer, format='png', dpi=110)
    pyplot.close(figure)
    return buffer.getvalue()
