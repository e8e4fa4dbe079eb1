"""The study, modes and sigma subcommands, in-process and through the console script."""

import contextlib
import csv
import io
import json
import os
import struct
import subprocess
import sys

import numpy as np
import pytest
from vt_dynamics.cli.main import main
from vt_dynamics.engine import DEFAULT_SUBSTEPS
from vt_dynamics.model.frequency import best_primary_damping, DampingSearch, sigma_q
from vt_dynamics.model.parameters import VehicleTrackParameters

TABLE_1 = VehicleTrackParameters()
QUICK_POINTS = 400  # what --quick uses
STUDY_FILES = (
    'fig2_speed.csv', 'fig3_secondary_damping.csv', 'fig4_axle_mass.csv',
    'fig5_bogie_wheelbase.csv', 'fig6_carbody_wheelbase.csv', 'best_damping.csv',
    'fig5_crossings.csv', 'comparison.md', 'fig2_speed.png', 'fig3_secondary_damping.png',
    'fig4_axle_mass.png', 'fig5_bogie_wheelbase.png', 'fig6_carbody_wheelbase.png',
    'p2_dipped_joint.csv')
#: Every number Section 4 states, as comparison.md writes it in its Paper column.
PAPER_COLUMN = ['1553', '1740', '1664', '1860', '0.090', '0.070', '0.100', '0.090', '0.110',
                '0.100', '0.090', '1760', '1802', '0.110', '0.090', '0.090', '0.380', '0.260',
                '61', '0.090', '0.090', '0.090']


def run_cli(argv):
    """Run ``vt-dynamics argv`` in-process; returns (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope='module')
def quick_study(tmp_path_factory):
    out_dir = tmp_path_factory.mktemp('study') / 'out'
    code, stdout, stderr = run_cli(['study', '--quick', '--out', str(out_dir)])
    return code, stdout, stderr, out_dir


def read_csv(path):
    with open(path, newline='', encoding='utf-8') as stream:
        return list(csv.DictReader(stream))


@pytest.mark.slow  # the quick study still runs the P2 Radau reference
def test_study_writes_every_file(quick_study):
    code, stdout, stderr, out_dir = quick_study
    assert code == 0, stderr
    assert sorted(os.listdir(out_dir)) == sorted(STUDY_FILES)  # no temp files left behind
    assert f'wrote {len(STUDY_FILES)} files to {out_dir}' in stdout
    assert 'study: fig2' in stderr and 'study: fig6' in stderr  # progress on stderr
    assert 'Traceback' not in stderr
    # The P2 case (test_isolated_defect checks its figures): the table and the CSV agree.
    comparison = (out_dir / 'comparison.md').read_text(encoding='utf-8')
    assert '## Isolated defect: the P2 force of a dipped joint' in comparison
    p2 = {row['quantity']: float(row['value_n'])
          for row in read_csv(out_dir / 'p2_dipped_joint.csv')}
    model_kn = p2[f'model_p2_substeps_{DEFAULT_SUBSTEPS}'] * 1e-3
    assert (f'| Model, {DEFAULT_SUBSTEPS} substeps (default) [kN] | {model_kn:.2f} |'
            in comparison)


@pytest.mark.slow  # the quick study still runs the P2 Radau reference
def test_csv_values_equal_the_library(quick_study):
    out_dir = quick_study[3]
    rows = read_csv(out_dir / 'fig2_speed.csv')
    assert len(rows) == 5 * 10
    for row in rows[::7]:
        params = TABLE_1.with_damping_ratios(primary=float(row['primary_damping_ratio']))
        expected = sigma_q(params, float(row['speed_kmh']) / 3.6, n_points=QUICK_POINTS)
        got = [float(row[f'sigma_q{j}_n']) for j in range(1, 5)]
        # The study sweeps on the decoupled sets, sigma_q on the coupled system: two exact
        # paths that agree to a few 1e-12.
        np.testing.assert_allclose(got, expected, rtol=1e-9)
    rows = read_csv(out_dir / 'fig4_axle_mass.csv')
    assert sorted({float(r['wheelset_mass_kg']) for r in rows}) == [1400.0, 1600.0, 1800.0]
    for row in rows[::9]:
        params = TABLE_1.replace(wheelset_mass_kg=float(row['wheelset_mass_kg']))
        params = params.with_damping_ratios(primary=float(row['primary_damping_ratio']))
        expected = sigma_q(params, 250.0 / 3.6, n_points=QUICK_POINTS)
        np.testing.assert_allclose(float(row['sigma_q4_n']), expected[3], rtol=1e-9)
    rows = read_csv(out_dir / 'fig6_carbody_wheelbase.csv')
    row = rows[-1]
    params = TABLE_1.replace(carbody_semi_wheelbase_m=float(row['carbody_wheelbase_m']) / 2.0)
    params = params.with_damping_ratios(primary=float(row['primary_damping_ratio']))
    np.testing.assert_allclose(float(row['sigma_q4_n']),
                               sigma_q(params, 250.0 / 3.6, n_points=QUICK_POINTS)[3],
                               rtol=1e-9)


@pytest.mark.slow  # the quick study still runs the P2 Radau reference
def test_best_damping_csv_is_the_minimiser(quick_study):
    rows = read_csv(quick_study[3] / 'best_damping.csv')
    reference = [r for r in rows if r['figure'] == 'fig2' and float(r['value']) == 250.0]
    assert len(reference) == 1 and reference[0]['axle'] == '4'
    found = best_primary_damping(TABLE_1, 250.0 / 3.6, 4, n_points=QUICK_POINTS,
                                 search=DampingSearch(tolerance=1e-3))
    assert float(reference[0]['best_primary_damping_ratio']) == pytest.approx(
        found.primary_damping_ratio, abs=1e-9)
    assert float(reference[0]['sigma_min_n']) == pytest.approx(found.sigma_n, rel=1e-12)
    assert 0.05 < found.primary_damping_ratio < 0.10
    crossings = read_csv(quick_study[3] / 'fig5_crossings.csv')
    assert [float(r['bogie_wheelbase_m']) for r in crossings] == [2.3, 2.8]


@pytest.mark.slow  # the quick study still runs the P2 Radau reference
def test_comparison_contains_every_paper_number(quick_study):
    text = (quick_study[3] / 'comparison.md').read_text(encoding='utf-8')
    table = [line.split(' | ') for line in text.splitlines()
             if line.startswith('| ') and ' | Paper | ' not in line
             and len(line.split(' | ')) == 5]
    assert [row[1] for row in table] == PAPER_COLUMN
    for row in table:
        assert row[4].strip(' |'), row  # every row gives a reason
        float(row[2])  # a computed value, not a placeholder
    assert 'not tuned' in text
    assert '## Trends the paper states' in text
    assert '| a higher zeta_c lowers Delta Q_4 (at every zeta_b) | at every grid zeta_b | yes |' \
        in text


def png_size(path):
    data = path.read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n'
    assert data[12:16] == b'IHDR'
    return len(data), struct.unpack('>II', data[16:24])


@pytest.mark.slow  # the quick study still runs the P2 Radau reference
@pytest.mark.parametrize('name', [n for n in STUDY_FILES if n.endswith('.png')])
def test_figures_are_valid_png(quick_study, name):
    size, (width, height) = png_size(quick_study[3] / name)
    assert size > 20_000
    assert width >= 600 and height >= 400


@pytest.mark.slow  # a second study --quick, in a child: make test runs it, make test-fast skips it
def test_console_script_subprocess_matches_in_process(quick_study, tmp_path):
    script = os.path.join(os.path.dirname(sys.executable), 'vt-dynamics')
    if not os.path.exists(script):
        pytest.skip(f'console script not installed next to {sys.executable}')
    out_dir = tmp_path / 'sub'
    done = subprocess.run([script, 'study', '--quick', '--out', str(out_dir)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert sorted(os.listdir(out_dir)) == sorted(STUDY_FILES)
    for name in STUDY_FILES:
        if name.endswith('.csv') or name.endswith('.md'):
            assert (out_dir / name).read_bytes() == (quick_study[3] / name).read_bytes(), name
    bad = subprocess.run([script, 'study', '--points', 'many', '--out', str(tmp_path / 'x')],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 1
    assert bad.stderr.splitlines() == ["error: --points 'many' must be an integer >= 16"]
    assert not (tmp_path / 'x').exists()


@pytest.mark.parametrize('argv, fragment', [
    (['study', '--points', 'abc'], "--points 'abc'"),
    (['study', '--points', '5'], "--points '5'"),
    (['study', '--track', 'medium'], "--track 'medium'"),
    (['study', '--track=-1e-7'], "--track '-1e-7'"),
    (['study', '--params', 'MISSING'], 'cannot read parameter file'),
    (['modes', '--params', 'MISSING'], 'cannot read parameter file'),
    (['sigma', '--speed-kmh', 'fast'], "--speed-kmh 'fast'"),
    (['sigma', '--speed-kmh', '-5'], "--speed-kmh '-5'"),
    (['sigma', '--speed-kmh', '250', '--axle', '5', '--best-damping'], "--axle '5'"),
    (['sigma', '--speed-kmh', '250', '--axle', '2'], '--best-damping'),
    (['sigma', '--speed-kmh', '250', '--track', 'bumpy'], "--track 'bumpy'"),
])
def test_bad_arguments_one_error_line(tmp_path, argv, fragment):
    argv = [str(tmp_path / 'missing.yaml') if a == 'MISSING' else a for a in argv]
    if argv[0] == 'study':
        argv += ['--out', str(tmp_path / 'out')]
    code, stdout, stderr = run_cli(argv)
    assert code == 1
    lines = stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith('error: ') and fragment in lines[0], stderr
    assert not (tmp_path / 'out').exists()


def test_bad_parameter_file_and_out_path(tmp_path):
    invalid = tmp_path / 'invalid.yaml'
    invalid.write_text('vehicle_track: {wheelset_mass_kg: -1.0}\n')
    code, _, stderr = run_cli(['sigma', '--speed-kmh', '250', '--params', str(invalid)])
    assert code == 1 and stderr.count('\n') == 1 and 'wheelset_mass_kg = -1.0' in stderr
    blocker = tmp_path / 'file'
    blocker.write_text('not a folder')
    code, _, stderr = run_cli(['study', '--quick', '--out', str(blocker)])
    assert code == 1 and stderr.startswith('error: --out') and stderr.count('\n') == 1


def test_modes_command_prints_the_table(tmp_path):
    code, stdout, stderr = run_cli(['modes'])
    assert code == 0, stderr
    lines = stdout.splitlines()
    assert 'frequency [Hz]' in lines[0] and 'symmetry' in lines[0]
    assert len(lines) == 17
    first = lines[1].split()
    assert first[3:5] == ['carbody', 'bounce'] and first[-1] == 'symmetric'
    assert 0.8 < float(first[1]) < 1.5
    assert any('wheelset-on-track' in line for line in lines)
    params_file = tmp_path / 'heavy.yaml'
    TABLE_1.replace(wheelset_mass_kg=2400.0).to_yaml(str(params_file))
    code, heavy, _ = run_cli(['modes', '--params', str(params_file)])
    assert code == 0 and heavy != stdout


def test_sigma_command_json_and_table():
    code, stdout, stderr = run_cli(['sigma', '--speed-kmh', '250', '--json'])
    assert code == 0, stderr
    report = json.loads(stdout)
    np.testing.assert_allclose(report['sigma_q_n'], sigma_q(TABLE_1, 250.0 / 3.6), rtol=1e-9)
    assert report['track_level_m_rad'] == 4.032e-7 and 'best_damping' not in report
    code, stdout, _ = run_cli(['sigma', '--speed-kmh', '250', '--best-damping', '--json'])
    report = json.loads(stdout)['best_damping']
    assert report['axle'] == 4 and report['minimised_axle'] == 4
    assert report['primary_damping_ratio'] == pytest.approx(0.0752, abs=0.002)
    code, stdout, _ = run_cli(['sigma', '--speed-kmh', '300', '--track', 'high',
                               '--best-damping', '--axle', 'worst'])
    assert code == 0
    assert 'best primary damping for the worst axle' in stdout
    high = sigma_q(TABLE_1, 300.0 / 3.6, 'high')
    assert f'{high[3]:11.1f}' in stdout


@pytest.mark.slow  # the full study: make test runs it, make test-fast skips it
def test_validation_document_is_what_the_study_writes_now(tmp_path):
    """doc/validation.md is generated, never edited: the full study rewrites it unchanged."""
    repository = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    stored = os.path.join(repository, 'doc', 'validation.md')
    written = tmp_path / 'validation.md'
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert main(['study', '--out', str(tmp_path / 'study'),
                     '--validation', str(written)]) == 0
    text = written.read_text(encoding='utf-8')
    assert text.startswith('# The model against the paper')
    assert '| Delta Q_4 at 250 km/h' in text and '## Trends the paper states' in text
    with open(stored, encoding='utf-8') as stream:
        expected = stream.read().replace('--validation doc/validation.md',
                                         f'--validation {written}')
    assert text == expected, 'doc/validation.md is stale: run `make validation`'
