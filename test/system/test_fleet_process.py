"""
``vt-dynamics process --out-dir``: many bags on a real dask.distributed cluster.

One local cluster (a scheduler and two single-threaded worker processes, started by the
package's own :func:`vt_dynamics.fleet.cluster.dask_client`) serves the whole module; the
bags are short (600 m of track each) so the file takes seconds.
"""

import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from vt_dynamics.analysis.track_quality import d1_window_std
from vt_dynamics.cli.main import main
from vt_dynamics.fleet.batch import COLUMNS
from vt_dynamics.fleet.inputs import expand_inputs, InputError
from vt_dynamics.fleet.tables import read_table
from vt_dynamics.io.bags import BagWriter, read_forces, read_irregularity, write_irregularity
from vt_dynamics.io.processing import process_bag
from vt_dynamics.model.parameters import VehicleTrackParameters
from vt_dynamics.model.profile_source import build_profile, build_schedule, relative_stamps_ns

pytest.importorskip('dask.distributed')
pytest.importorskip('pyarrow')

REPOSITORY = Path(__file__).resolve().parents[2]
PARAMS = VehicleTrackParameters()
#: Chainage of the first sample [m]: the 600 m bags cross the km 999 / km 1000 boundary.
ORIGIN_M = 999_700.0
GOOD = ('run_a', 'run_b', 'run_c')
#: Injected into run_c: NaN heights at these sample indices, and a 20 m gap (> max_gap_m).
NAN_INDICES = (100, 101, 1900)
GAP_AFTER_INDEX = 1500


def _write_bag(path, seed, damage=False):
    chainage, z_up = build_profile(seed=seed, length_m=600.0)
    chainage = chainage + ORIGIN_M
    if damage:
        z_up = z_up.copy()
        z_up[list(NAN_INDICES)] = math.nan
        chainage = chainage.copy()
        chainage[GAP_AFTER_INDEX:] += 20.0
    schedule = build_schedule(300 / 3.6, None, float(chainage[0]))
    stamps = 5_000_000_000 + relative_stamps_ns(schedule, chainage)
    with BagWriter(path) as bag:
        write_irregularity(bag, stamps, chainage, z_up)


@pytest.fixture(scope='module')
def fleet(tmp_path_factory):
    """Three good bags, a truncated .mcap and a bag folder with garbage metadata."""
    root = tmp_path_factory.mktemp('fleet')
    inputs = root / 'recordings'
    inputs.mkdir()
    for seed, name in enumerate(GOOD, 1):
        _write_bag(inputs / name, seed, damage=name == 'run_c')
    storage = next((inputs / 'run_a').glob('*.mcap')).read_bytes()
    (inputs / 'truncated.mcap').write_bytes(storage[:len(storage) // 2])
    (inputs / 'garbage').mkdir()
    (inputs / 'garbage' / 'metadata.yaml').write_text('rosbag2_bagfile_information: [\n')
    return root


@pytest.fixture(scope='module')
def scheduler():
    """Yield the address of a real local cluster: scheduler + 2 worker processes."""
    from vt_dynamics.fleet.cluster import dask_client
    with dask_client(workers=2) as client:
        assert len(client.scheduler_info()['workers']) == 2
        yield client.scheduler.address


def run_cli(args, capsys):
    code = main([str(arg) for arg in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.fixture(scope='module')
def serial_run(fleet):
    """Run the reference: every bag in this process, no Dask."""
    out = fleet / 'serial'
    code = main(['process', '--out-dir', str(out), '--workers', '0', str(fleet / 'recordings')])
    return code, out


def _rows(table):
    return {(row['bag'], row['scope'], row['km']): row for row in read_table(table)}


def _same(a, b):
    """Rows equal exactly (NaN equal to NaN)."""
    assert a.keys() == b.keys()
    for key in a:
        x, y = a[key], b[key]
        same = x == y or (isinstance(x, float) and isinstance(y, float)
                          and math.isnan(x) and math.isnan(y))
        assert same, (key, x, y)


def test_dask_equals_serial_bit_for_bit_and_a_corrupt_bag_stops_nothing(
        fleet, scheduler, serial_run, capsys):
    serial_code, serial_out = serial_run
    dask_out = fleet / 'dask'
    code, stdout, stderr = run_cli(['process', '--out-dir', dask_out, '--scheduler', scheduler,
                                    fleet / 'recordings'], capsys)
    # Two bad bags: non-zero exit, both named, every good bag done.
    assert serial_code == 1 and code == 1
    assert '5 bag(s): 3 ok (0 already done), 2 failed' in stdout
    assert 'failed: truncated: cannot read bag' in stderr
    assert 'failed: garbage: cannot read bag' in stderr and 'ETA' in stderr
    serial_rows, dask_rows = _rows(serial_out / 'summary.parquet'), _rows(
        dask_out / 'summary.parquet')
    assert serial_rows.keys() == dask_rows.keys()
    for key in serial_rows:
        _same(serial_rows[key], dask_rows[key])
    for name in GOOD:
        assert serial_rows[(name, 'bag', None)]['status'] == 'ok'
        stamps_s, forces_s = read_forces(serial_out / name)
        stamps_d, forces_d = read_forces(dask_out / name)
        assert stamps_s.size > 5_000
        assert np.array_equal(stamps_s, stamps_d) and np.array_equal(forces_s, forces_d)
    for name in ('truncated', 'garbage'):
        row = serial_rows[(name, 'bag', None)]
        assert row['status'] == 'failed' and 'cannot read bag' in row['error']
        assert '\n' not in row['error'] and row['rms_axle_1_n'] is None
        assert not (serial_out / name).exists()
        assert not (serial_out / f'{name}.summary.json').exists()
    assert list(read_table(serial_out / 'summary.parquet')[0]) == list(COLUMNS)


def test_the_fleet_force_bag_is_the_single_bag_commands(fleet, serial_run, tmp_path):
    _, serial_out = serial_run
    single = tmp_path / 'single'
    report = process_bag(fleet / 'recordings' / 'run_c', single, PARAMS)
    for read in (read_forces, read_irregularity):
        for ours, theirs in zip(read(serial_out / 'run_c'), read(single)):
            np.testing.assert_array_equal(ours, theirs)  # NaN equal to NaN (run_c has some)
    # The table's counts are the engine's report.
    row = _rows(serial_out / 'summary.parquet')[('run_c', 'bag', None)]
    assert report.rejected == {'non_finite': len(NAN_INDICES), 'gap': 1}
    assert row['rejected_non_finite'] == report.rejected['non_finite']
    assert row['gaps'] == report.rejected['gap']
    assert row['force_samples'] == 4 * report.outputs


def test_summary_rows_hold_the_forces_of_the_bag(fleet, serial_run):
    _, serial_out = serial_run
    rows = _rows(serial_out / 'summary.parquet')
    for name in GOOD:
        bag = rows[(name, 'bag', None)]
        stamps, forces = read_forces(serial_out / name)
        assert bag['force_samples'] == forces.size
        for axle in range(4):
            rms = math.sqrt(np.mean(forces[:, axle] ** 2))
            assert bag[f'rms_axle_{axle + 1}_n'] == pytest.approx(rms, rel=1e-12)
        assert bag['max_abs_dq_n'] == np.max(np.abs(forces))
        q0 = PARAMS.static_wheel_load_n
        assert bag['max_total_force_n'] == q0 + np.max(forces)
        assert bag['limit_level'] == 0 and bag['over_total_limit_samples'] == 0
        assert bag['over_dynamic_limit_samples'] is None
        kilometres = [rows[key] for key in rows if key[0] == name and key[1] == 'km']
        assert [row['km'] for row in kilometres] == [999, 1000]
        assert sum(row['force_samples'] for row in kilometres) == forces.size
        assert sum(row['samples'] for row in kilometres) == bag['samples']
        assert max(row['max_abs_dq_n'] for row in kilometres) == bag['max_abs_dq_n']
        _, chainage, z_up = read_irregularity(fleet / 'recordings' / name)
        finite = np.isfinite(z_up)
        windows = d1_window_std(chainage[finite], z_up[finite])
        # run_c's holes leave no 200 m stretch whole: no window, no estimate.
        assert bag['d1_std_max_m'] == (max(window.std_m for window in windows)
                                       if windows else None)
        assert len(windows) == (0 if name == 'run_c' else 3)
        assert sum(row['d1_windows'] for row in kilometres) == len(windows)
    clean, damaged = rows[('run_a', 'bag', None)], rows[('run_c', 'bag', None)]
    assert clean['rejected_non_finite'] == 0 and clean['gaps'] == 0
    assert damaged['rejected_non_finite'] == len(NAN_INDICES) and damaged['gaps'] == 1
    # Samples 100, 101 lie in km 999 (chainage 999 725 m), 1900 and the gap in km 1000.
    assert rows[('run_c', 'km', 999)]['rejected_non_finite'] == 2
    assert rows[('run_c', 'km', 1000)]['rejected_non_finite'] == 1
    assert rows[('run_c', 'km', 1000)]['gaps'] == 1


def _good_list(fleet):
    listing = fleet / 'good.txt'
    listing.write_text('# the good bags\n' + ''.join(f'recordings/{name}\n' for name in GOOD))
    return listing


def test_an_interrupted_run_resumes_where_it_stopped(fleet, scheduler, serial_run, capsys):
    out = fleet / 'resumed'
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(REPOSITORY)] + [p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep) if p]))
    process = subprocess.Popen(
        [sys.executable, '-m', 'vt_dynamics.cli.main', 'process', '--out-dir', str(out),
         '--serial', f'@{_good_list(fleet)}'], env=env, stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60.0
        while not list(out.glob('*.summary.json')) and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        process.send_signal(signal.SIGKILL)
        process.wait()
    done = sorted(path.name[:-len('.summary.json')] for path in out.glob('*.summary.json'))
    assert 1 <= len(done) < len(GOOD), done  # killed mid-way, not before or after
    assert not (out / 'summary.parquet').exists()
    # Nothing visible that looks complete without being so: every record has its force bag,
    # and whatever bag folder is visible reads whole.
    for name in done:
        read_forces(out / name)
    for path in out.iterdir():
        if path.is_dir() and not path.name.startswith('.'):
            read_forces(path)
    code, stdout, stderr = run_cli(['process', '--out-dir', out, '--scheduler', scheduler,
                                    f'@{fleet / "good.txt"}'], capsys)
    assert code == 0, stderr
    assert f'3 bag(s): 3 ok ({len(done)} already done), 0 failed' in stdout
    assert stderr.count('already done, skipped') == len(done)
    reference = _rows(serial_run[1] / 'summary.parquet')
    resumed = _rows(out / 'summary.parquet')
    assert {key[0] for key in resumed} == set(GOOD)
    for key, row in resumed.items():
        _same(row, reference[key])
    # A changed input is done again; the others stay done.
    bag_file = next((fleet / 'recordings' / 'run_b').glob('*.mcap'))
    os.utime(bag_file, ns=(time.time_ns(), time.time_ns()))
    code, stdout, stderr = run_cli(['process', '--out-dir', out, '--serial',
                                    f'@{fleet / "good.txt"}'], capsys)
    assert code == 0 and '3 ok (2 already done)' in stdout
    assert 'run_b: ok' in stderr


def test_csv_table_when_pyarrow_is_absent(fleet, serial_run, tmp_path):
    out = tmp_path / 'csv'
    args = ['process', '--out-dir', str(out), '--serial', '--summary-only',
            *(str(fleet / 'recordings' / name) for name in GOOD)]
    # Neither extra installed: pyarrow and dask imports now raise (the serial path needs none).
    code = ("import sys; sys.modules['pyarrow'] = None; sys.modules['dask'] = None\n"
            'from vt_dynamics.cli.main import main\n'
            'sys.exit(main(sys.argv[1:]))\n')
    env = dict(os.environ, PYTHONPATH=str(REPOSITORY))
    result = subprocess.run([sys.executable, '-c', code, *args], capture_output=True,
                            text=True, env=env, timeout=120)
    assert result.returncode == 0, result.stderr
    assert f'wrote {out / "summary.csv"}' in result.stdout
    assert not (out / 'summary.parquet').exists() and not (out / 'run_a').exists()
    # Summary-only gives the same numbers (and digest) as the full run, exactly, via CSV.
    reference = _rows(serial_run[1] / 'summary.parquet')
    rows = _rows(out / 'summary.csv')
    assert rows and {key[0] for key in rows} == set(GOOD)
    for key, row in rows.items():
        _same(row, reference[key])
    refused = subprocess.run([sys.executable, '-c', code, *args, '--table',
                              str(tmp_path / 't.parquet')], capture_output=True, text=True,
                             env=env, timeout=120)
    assert refused.returncode == 1
    assert refused.stderr.strip().splitlines() == [
        f"error: --table {tmp_path / 't.parquet'}: Parquet needs pyarrow: pip install "
        "'vt_dynamics[parquet]' (or give a .csv table)"]
    no_dask = subprocess.run([sys.executable, '-c', code, 'process', '--out-dir',
                              str(tmp_path / 'd'), '--summary-only',
                              str(fleet / 'recordings' / 'run_a')], capture_output=True,
                             text=True, env=env, timeout=120)
    assert no_dask.returncode == 1
    assert no_dask.stderr.strip().splitlines() == [
        'error: this command needs dask, which is not installed: pip install '
        "'vt_dynamics[fleet]'"]


def test_inputs_and_their_errors(fleet, tmp_path, capsys):
    recordings = fleet / 'recordings'
    bags = expand_inputs([str(recordings / 'run_*'), str(recordings / 'run_a'),
                          str(recordings)], exclude=[fleet / 'serial'])
    assert [bag.name for bag in bags] == ['run_a', 'run_b', 'run_c', 'garbage',
                                          'truncated.mcap']
    for items, message in (([str(tmp_path / 'nope')], 'no such bag'),
                           ([str(tmp_path / 'x*')], 'no bag matches'),
                           ([f'@{tmp_path / "missing.txt"}'], 'cannot read the list file')):
        with pytest.raises(InputError, match=message):
            expand_inputs(items)
    twin = tmp_path / 'elsewhere' / 'run_a'
    twin.parent.mkdir()
    _write_bag(twin, 9)
    for args, message in (
            (['process', '--out-dir', tmp_path / 'o', recordings / 'run_a', twin],
             'would both write'),
            (['process', recordings / 'run_a', tmp_path / 'a', tmp_path / 'b'],
             'single-bag form is'),
            (['process', recordings / 'run_a', tmp_path / 'a', '--summary-only'],
             '--summary-only need(s) the many-bag form'),
            (['process', '--out-dir', tmp_path / 'o', '--table', tmp_path / 't.txt',
              recordings / 'run_a'], 'must end in .parquet or .csv')):
        code, _, stderr = run_cli(args, capsys)
        assert code == 1 and message in stderr and len(stderr.strip().splitlines()) == 1
    assert not (tmp_path / 'o').exists() and not (tmp_path / 'a').exists()
