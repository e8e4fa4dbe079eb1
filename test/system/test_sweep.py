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
from vt_dynamics.fleet.sweep_grid import run_sweep
from vt_dynamics.model.frequency import best_primary_damping, DampingSearch, sigma_q_sweep
from vt_dynamics.model.parameters import VehicleTrackParameters
from vt_dynamics.studies.parameter_sweep import Block, SweepSpec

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
                                search=DampingSearch(tolerance=1e-3))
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
