"""Sweeps without a cluster: Parquet tables, the paper sweep file, bad grids, task grouping."""

import contextlib
import io
from pathlib import Path

import pytest
from vt_dynamics.cli.main import main
from vt_dynamics.fleet.sweep_grid import plan_tasks, run_sweep
from vt_dynamics.fleet.tables import read_table, write_table
from vt_dynamics.model.parameters import VehicleTrackParameters
from vt_dynamics.studies.paper_study import PAPER_DAMPING_GRID, paper_sweep_spec
from vt_dynamics.studies.parameter_sweep import (Block, load_sweep_spec, parse_values, SweepError,
                                                 SweepSpec)

ROOT = Path(__file__).resolve().parents[2]
PAPER_SWEEP = ROOT / 'config' / 'sweeps' / 'paper_figures.yaml'
POINTS = 200


def run_cli(argv):
    """Run ``vt-dynamics argv`` in-process; returns (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def small_spec():
    return SweepSpec((
        Block('masses', (('primary_damping_ratio', (0.05, 0.1, 0.2, 0.3)),
                         ('wheelset_mass_kg', (1400.0, 1700.0))), (120.0, 250.0),
              ('low', 1.0e-6), (2, 4)),
        Block('modes', (('carbody_bending_modes', (1.0, 3.0)),), (200.0,), ('high',), ())),
        VehicleTrackParameters(), POINTS, 1e-3)


def test_parquet_table_round_trips(tmp_path):
    pytest.importorskip('pyarrow')
    rows, _ = run_sweep(small_spec())
    path = tmp_path / 'sweep.parquet'
    write_table(rows, path)
    assert read_table(path) == rows


@pytest.mark.slow  # the full paper sweep and study: make test runs it, make test-fast skips it
def test_paper_sweep_file_is_the_study(tmp_path):
    assert load_sweep_spec(PAPER_SWEEP) == paper_sweep_spec()
    assert parse_values('zeta', '0.03:0.40:38') == tuple(PAPER_DAMPING_GRID)
    table = tmp_path / 'paper.csv'
    code, _, stderr = run_cli(['sweep', str(PAPER_SWEEP), '--points', str(POINTS),
                               '--serial', '--out', str(table)])
    assert code == 0, stderr
    study = tmp_path / 'study'
    # The figures only (the Hertz contact cases do not enter them; their Radau runs are long).
    code, _, stderr = run_cli(['study', '--points', str(POINTS), '--no-hertz', '--out',
                               str(study)])
    assert code == 0, stderr
    rows = read_table(table)
    assert len(rows) == 5 * 38 + 4 * 3 * 38
    printed = {}
    for name, key in (('fig2_speed.csv', 'speed_kmh'),
                      ('fig3_secondary_damping.csv', 'secondary_damping_ratio'),
                      ('fig4_axle_mass.csv', 'wheelset_mass_kg'),
                      ('fig5_bogie_wheelbase.csv', 'bogie_wheelbase_m'),
                      ('fig6_carbody_wheelbase.csv', 'carbody_wheelbase_m')):
        for line in read_table(str(study / name).replace('.csv', '.csv')):
            printed[(name[:4], line[key], line['primary_damping_ratio'])] = [
                line[f'sigma_q{axle}_n'] for axle in (1, 2, 3, 4)]
    keys = {'fig2': 'speed_kmh', 'fig3': 'secondary_damping_ratio', 'fig4': 'wheelset_mass_kg',
            'fig5': 'bogie_wheelbase_m', 'fig6': 'carbody_wheelbase_m'}
    swept = {(row['block'], row[keys[row['block']]], row['primary_damping_ratio']):
             [row[f'sigma_q_axle_{axle}_n'] for axle in (1, 2, 3, 4)] for row in rows}
    assert swept == printed  # every sigma_Q of every figure, exactly
    best_printed = {(line['figure'], line['value'], line['axle']):
                    (line['best_primary_damping_ratio'], line['sigma_min_n'])
                    for line in read_table(str(study / 'best_damping.csv'))}
    best_swept = {(row['block'], row[keys[row['block']]], axle):
                  (row[f'best_primary_damping_ratio_axle_{axle}'],
                   row[f'sigma_q_axle_{axle}_min_n'])
                  for row in rows for axle in (1, 2, 3, 4)
                  if row[f'best_primary_damping_ratio_axle_{axle}'] is not None}
    assert best_swept == best_printed


@pytest.mark.parametrize('grid,message', [
    (['--grid', 'wheel_mass=1,2'], "unknown parameter 'wheel_mass'"),
    (['--grid', 'wheelset_mass_kg=heavy'], "wheelset_mass_kg: 'heavy' is not a number"),
    (['--grid', 'wheelset_mass_kg=1400:1800:0'], 'is empty'),
    (['--grid', 'wheelset_mass_kg='], 'wheelset_mass_kg: no values given'),
    (['--grid', 'wheelset_mass_kg'], 'must be NAME=start:stop:count'),
    (['--grid', 'wheelset_mass_kg=-5,1400'], 'wheelset_mass_kg = -5.0 is out of range'),
    (['--grid', 'bogie_wheelbase_m=2,3', '--grid', 'bogie_semi_wheelbase_m=1'],
     'the same quantity'),
    (['--speed-kmh', '0,100'], 'speed_kmh: 0.0 must be a positive speed'),
    (['--track-level', 'bumpy'], "track_level: 'bumpy' is not low, high"),
    (['--best-axles', '5'], "best_damping_axles: '5' is not an axle 1-4"),
    (['--workers', 'two'], "--workers 'two' must be an integer"),
    (['--out', 'sweep.txt'], "--out 'sweep.txt' must end in .parquet or .csv"),
    (['--grid', 'carbody_bending_modes=1:3:4'], 'carbody_bending_modes: 1.6666'),
])
def test_bad_grids_exit_1_with_one_line_and_no_table(tmp_path, grid, message):
    out = tmp_path / 'sweep.csv'
    where = [] if '--workers' in grid else ['--serial']
    code, stdout, stderr = run_cli(['sweep', *where, '--out', str(out), *grid])
    assert code == 1
    assert stderr.startswith('error: ') and message in stderr, stderr
    assert stderr.count('\n') == 1 and 'Traceback' not in stderr
    assert not out.exists()


def test_bad_sweep_files(tmp_path):
    path = tmp_path / 'bad.yaml'
    path.write_text('blocks:\n  - name: a\n    grid: {wheelset_mass_kg: [1400]}\n'
                    '    speeds: [100]\n', encoding='utf-8')
    code, _, stderr = run_cli(['sweep', str(path), '--serial', '--out',
                               str(tmp_path / 'x.csv')])
    assert code == 1 and "block 1: unknown key(s) ['speeds']" in stderr
    with pytest.raises(SweepError, match='cannot read sweep file'):
        load_sweep_spec(tmp_path / 'missing.yaml')


def test_tasks_group_whole_curves():
    curves = small_spec().curves()
    tasks = plan_tasks(curves, 90)
    assert sorted(i for task in tasks for i in task) == list(range(len(curves)))
    assert all(sum(curves[i].cost for i in task) >= 90 for task in tasks[:-1])
    assert plan_tasks(curves, 1) == [[i] for i in range(len(curves))]
