"""
``vt-dynamics sweep``: parameter grids on a real ``dask.distributed`` cluster and in process.

One small local cluster (a scheduler and two single-threaded worker processes) serves the
module; the sweeps are kept to a few hundred integration points so the whole file takes
seconds.
"""

import contextlib
import csv
import io
from pathlib import Path

import numpy as np
import pytest
from vt_dynamics.cli.main import main
from vt_dynamics.fleet.cluster import dask_client
from vt_dynamics.fleet.sweep import plan_tasks, run_sweep
from vt_dynamics.fleet.tables import read_table, write_table
from vt_dynamics.model.frequency import best_primary_damping, sigma_q_sweep
from vt_dynamics.model.parameters import VehicleTrackParameters
from vt_dynamics.model.study import PAPER_DAMPING_GRID, paper_sweep_spec
from vt_dynamics.model.sweep import (Block, load_sweep_spec, parse_values, SweepError,
                                     SweepSpec)

ROOT = Path(__file__).resolve().parents[2]
PAPER_SWEEP = ROOT / 'config' / 'sweeps' / 'paper_figures.yaml'
POINTS = 200
GRID = ['--grid', 'primary_damping_ratio=0.05:0.4:8', '--grid', 'wheelset_mass_kg=1400,1800',
        '--speed-kmh', '150,300', '--track-level', 'low,high', '--points', str(POINTS)]


@pytest.fixture(scope='module')
def cluster():
    """Yield a client of a real local cluster: a scheduler and 2 worker processes."""
    with dask_client(workers=2) as client:
        client.wait_for_workers(2, timeout=60)
        yield client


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


def test_the_cluster_runs_the_tasks_in_worker_processes(cluster):
    workers = cluster.scheduler_info()['workers']
    assert len(workers) == 2
    assert all(address.startswith('tcp://') for address in workers)


def test_cluster_and_serial_give_the_same_rows_bit_for_bit(cluster):
    spec = small_spec()
    serial, serial_tasks = run_sweep(spec)
    seen = []
    parallel, parallel_tasks = run_sweep(spec, cluster, progress=lambda d, t: seen.append(d))
    assert parallel == serial  # floats compared exactly
    assert parallel_tasks > serial_tasks  # grouped otherwise, the same numbers
    assert seen[0] == 0 and seen[-1] == spec.case_count == len(serial) == 2 * 4 * 2 * 2 + 2
    assert [row['case'] for row in serial] == list(range(len(serial)))


def test_rows_are_the_functions_of_the_study(cluster):
    spec = small_spec()
    rows, _ = run_sweep(spec, cluster)
    params = VehicleTrackParameters().replace(wheelset_mass_kg=1700.0)
    curve = [row for row in rows if row['wheelset_mass_kg'] == 1700.0
             and row['speed_kmh'] == 250.0 and row['track_level'] == '1e-06']
    assert [row['primary_damping_ratio'] for row in curve] == [0.05, 0.1, 0.2, 0.3]
    expected = sigma_q_sweep(params, [250.0 / 3.6], [0.05, 0.1, 0.2, 0.3], 1.0e-6,
                             n_points=POINTS)[0]
    assert np.array_equal([[row[f'sigma_q_axle_{axle}_n'] for axle in (1, 2, 3, 4)]
                           for row in curve], expected)
    best = best_primary_damping(params, 250.0 / 3.6, 2, 1.0e-6, n_points=POINTS,
                                tolerance=1e-3)
    assert {row['best_primary_damping_ratio_axle_2'] for row in curve} == {
        best.primary_damping_ratio}
    assert {row['sigma_q_axle_2_min_n'] for row in curve} == {best.sigma_n}
    # The other block: one case per curve at the base damping, no search, the columns of
    # the first block filled with this case's values.
    modes = [row for row in rows if row['block'] == 'modes']
    assert [row['carbody_bending_modes'] for row in modes] == [1.0, 3.0]
    assert modes[0]['wheelset_mass_kg'] == 1686.0
    assert modes[0]['best_primary_damping_ratio_axle_4'] is None
    assert modes[0]['sigma_q_axle_1_n'] != modes[1]['sigma_q_axle_1_n']


def test_cli_on_the_cluster_writes_the_serial_table(cluster, tmp_path):
    address = cluster.scheduler.address
    serial, parallel = tmp_path / 'serial.csv', tmp_path / 'parallel.csv'
    code, stdout, stderr = run_cli(['sweep', *GRID, '--serial', '--out', str(serial)])
    assert code == 0, stderr
    assert 'in this process' in stdout and f'wrote {serial} (64 rows' in stdout
    nested = tmp_path / 'new' / 'folder' / 'serial.csv'  # made before the sweep runs
    code, _, stderr = run_cli(['sweep', *GRID, '--serial', '--out', str(nested)])
    assert code == 0, stderr
    assert nested.read_bytes() == serial.read_bytes()
    code, stdout, stderr = run_cli(['sweep', *GRID, '--scheduler', address,
                                    '--out', str(parallel)])
    assert code == 0, stderr
    assert f'on 2 worker(s) at {address}' in stdout
    assert 'ETA' in stderr and '(64/64 cases' in stderr  # progress on stderr
    assert parallel.read_bytes() == serial.read_bytes()
    with open(serial, newline='', encoding='utf-8') as stream:
        header = next(csv.reader(stream))
    assert header[:8] == ['case', 'block', 'wheelset_mass_kg', 'primary_damping_ratio',
                          'speed_kmh', 'track_level', 'track_a_m_rad', 'sigma_q_axle_1_n']


def test_parquet_table_round_trips(tmp_path):
    pytest.importorskip('pyarrow')
    rows, _ = run_sweep(small_spec())
    path = tmp_path / 'sweep.parquet'
    write_table(rows, path)
    assert read_table(path) == rows


def test_paper_sweep_file_is_the_study(tmp_path):
    assert load_sweep_spec(PAPER_SWEEP) == paper_sweep_spec()
    assert parse_values('zeta', '0.03:0.40:38') == tuple(PAPER_DAMPING_GRID)
    table = tmp_path / 'paper.csv'
    code, _, stderr = run_cli(['sweep', str(PAPER_SWEEP), '--points', str(POINTS),
                               '--serial', '--out', str(table)])
    assert code == 0, stderr
    study = tmp_path / 'study'
    code, _, stderr = run_cli(['study', '--points', str(POINTS), '--out', str(study)])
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
