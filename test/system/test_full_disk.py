"""
A full disk: ``record``, ``process`` and the fleet path writing to a small filesystem that fills.

The filesystem is a 2 MiB tmpfs mounted for the test (root only; skipped with the reason where
mounting is not permitted). ``record`` must stop with one line (what, where, how much), exit 1
and leave a bag that rosbags and the independent mcap reader both read to the end, with the
message count of its metadata; ``process`` and the fleet path must fail the bag (a failed row)
and leave no output that looks complete.
"""

import os
from pathlib import Path
import subprocess
import sys

import pytest
from rosbags.highlevel import AnyReader
from vt_dynamics.fleet.tables import read_table
from vt_dynamics.io.bags import typestore
from vt_dynamics.ros.processes import NodeProcess
import yaml

VT_DYNAMICS = str(Path(sys.executable).parent / 'vt-dynamics')
SIZE = '2m'


@pytest.fixture
def small_fs(tmp_path):
    """Mount a 2 MiB tmpfs under ``tmp_path``; skip when this user may not mount."""
    mount_point = tmp_path / 'small'
    mount_point.mkdir()
    if os.geteuid() != 0:
        pytest.skip('mounting a small tmpfs needs root (the full-disk tests need one)')
    done = subprocess.run(['mount', '-t', 'tmpfs', '-o', f'size={SIZE}', 'tmpfs',
                           str(mount_point)], capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f'cannot mount a tmpfs here: {done.stderr.strip()}')
    try:
        yield mount_point
    finally:
        subprocess.run(['umount', '-l', str(mount_point)], check=False)


@pytest.fixture(scope='module')
def in_bag(tmp_path_factory):
    """Make a 2 km ORE-low irregularity bag (on the big disk): its outputs exceed 2 MiB."""
    folder = tmp_path_factory.mktemp('full_disk')
    subprocess.run([VT_DYNAMICS, 'make-profile', str(folder / 'in'), '--length-km', '2'],
                   check=True, capture_output=True)
    return folder / 'in'


def _read_counts(bag):
    """Messages per topic as rosbags reads them (each decoded), and as metadata.yaml says."""
    counts = {}
    with AnyReader([bag], default_typestore=typestore()) as reader:
        for connection, _, data in reader.messages():
            reader.deserialize(data, connection.msgtype)
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    return counts, {entry['topic_metadata']['name']: entry['message_count']
                    for entry in info['topics_with_message_count']}


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_record_stops_with_one_line_and_a_bag_that_reads(small_fs, ros_env, tmp_path, storage):
    out = small_fs / 'bag'
    started = [NodeProcess('dynamics_node', env=ros_env, log_path=tmp_path / 'node.log').start()]
    try:
        started[0].wait_for_log('ready', timeout_s=60.0)
        recorder = NodeProcess(VT_DYNAMICS, ['record', str(out), '--storage', storage],
                               env=ros_env, log_path=tmp_path / 'record.log').start()
        started.append(recorder)
        recorder.wait_for_log('recording /wheel_force/axle_4', timeout_s=60.0)
        started.append(NodeProcess('irregularity_source', env=ros_env, params={
            'length_m': 200000.0, 'time_scale': 5.0, 'wait_for_subscribers': 1},
            log_path=tmp_path / 'source.log').start())
        assert recorder.wait(timeout_s=180.0) == 1, recorder.log_text()[-2000:]
    finally:
        for process in started:
            process.stop()
    lines = [line for line in recorder.log_text().splitlines() if 'error' in line]
    assert len(lines) == 1, recorder.log_text()[-2000:]
    line = lines[0]
    print(line)
    assert line.startswith('record: error: No space left on device'), line
    assert f'writing {out}/bag.' in line and 'the bag keeps' in line, line
    counts, metadata_counts = _read_counts(out)
    assert sum(counts.values()) > 100, counts
    assert counts == {topic: n for topic, n in metadata_counts.items() if n}, metadata_counts
    assert f'the bag keeps {sum(counts.values())} messages' in line, (line, counts)
    if storage == 'mcap':
        from mcap.reader import make_reader
        with open(out / 'bag.mcap', 'rb') as handle:
            assert sum(1 for _ in make_reader(handle).iter_messages()) == sum(counts.values())


def _leftovers(folder):
    return sorted(str(path.relative_to(folder)) for path in folder.rglob('*'))


def test_process_fails_and_leaves_nothing_that_looks_complete(small_fs, in_bag):
    done = subprocess.run([VT_DYNAMICS, 'process', str(in_bag), str(small_fs / 'out')],
                          capture_output=True, text=True)
    assert done.returncode == 1
    errors = [line for line in done.stderr.splitlines() if line.startswith('error:')]
    assert errors == [f"error: cannot write bag '{small_fs / 'out'}': [Errno 28] No space "
                      'left on device; nothing was left there'], done.stderr
    assert _leftovers(small_fs) == []


def test_fleet_marks_the_bag_failed_and_writes_no_force_bag(small_fs, in_bag):
    out_dir = small_fs / 'fleet'
    done = subprocess.run([VT_DYNAMICS, 'process', '--serial', '--out-dir', str(out_dir),
                           str(in_bag)], capture_output=True, text=True)
    assert done.returncode == 1, done.stderr
    rows = read_table(out_dir / 'summary.parquet')
    assert [row['status'] for row in rows] == ['failed'], rows
    assert 'No space left on device' in rows[0]['error'], rows
    # The table and nothing else: no force bag, no partial folder, no record marking it done.
    assert _leftovers(out_dir) == ['summary.parquet'], _leftovers(out_dir)
