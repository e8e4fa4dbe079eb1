"""The offline path: make-profile and process, without DDS."""

import os
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from vt_dynamics import contract
from vt_dynamics.cli.main import main
from vt_dynamics.engine import StreamingEngine
from vt_dynamics.io.bags import BagWriter, read_accelerations, read_forces, read_irregularity
from vt_dynamics.io.bags import typestore, write_irregularity
from vt_dynamics.io.cdr import encode_accel_stamped, encode_wrench_stamped
from vt_dynamics.io.processing import compute_outputs
from vt_dynamics.model.parameters import VehicleTrackParameters
from vt_dynamics.model.profile_source import build_profile, build_schedule, relative_stamps_ns

PARAMS = VehicleTrackParameters()


def run_cli(args, capsys):
    code = main([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.fixture(scope='module')
def profile_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('profile') / 'route'
    assert main(['make-profile', str(path), '--length-km', '0.5', '--speed-kmh', '250',
                 '--seed', '7', '--stamp-origin-s', '100']) == 0
    return path


def test_make_profile_bag_carries_the_source_nodes_samples(profile_bag):
    stamps, chainage, z = read_irregularity(profile_bag)
    expected_x, expected_z = build_profile(seed=7, length_m=500.0)
    schedule = build_schedule(250 / 3.6, None, float(expected_x[0]))
    assert np.array_equal(chainage, expected_x)
    assert np.array_equal(z, expected_z)
    assert np.array_equal(stamps, 100_000_000_000 + relative_stamps_ns(schedule, expected_x))


def test_make_profile_csv_and_refusals(tmp_path, capsys):
    out = tmp_path / 'p.csv'
    code, stdout, _ = run_cli(['make-profile', out, '--length-km', '0.2'], capsys)
    assert code == 0 and 'wrote 800 samples' in stdout
    lines = out.read_text().splitlines()
    assert lines[0] == 'chainage_m,z_m' and len(lines) == 801
    code, _, err = run_cli(['make-profile', out, '--length-km', '0.2'], capsys)
    assert code == 1 and err.startswith('error: ') and 'exists' in err
    code, _, err = run_cli(['make-profile', tmp_path / 'q', '--length-km', '-1'], capsys)
    assert code == 1 and '--length-km' in err
    code, _, err = run_cli(['make-profile', tmp_path / 'q', '--speed-profile', '0:100,x'],
                           capsys)
    assert code == 1 and 'speed-profile' in err
    assert not (tmp_path / 'q').exists()


def test_process_equals_the_engine_and_is_deterministic(profile_bag, tmp_path, capsys):
    out_a, out_b = tmp_path / 'a', tmp_path / 'b'
    code, stdout, _ = run_cli(['process', profile_bag, out_a, '--csv', tmp_path / 'a.csv'],
                              capsys)
    assert code == 0 and 'wrote' in stdout
    assert main(['process', str(profile_bag), str(out_b)]) == 0
    stamps_a, forces_a = read_forces(out_a)
    stamps_b, forces_b = read_forces(out_b)
    assert np.array_equal(stamps_a, stamps_b) and np.array_equal(forces_a, forces_b)
    samples = read_irregularity(profile_bag)
    engine = StreamingEngine(PARAMS)
    expected = engine.push(*samples)
    assert np.array_equal(stamps_a, expected.stamps_ns)
    assert np.max(np.abs(forces_a - expected.forces_n)) <= 1e-9 * np.max(np.abs(forces_a))
    # The carbody accelerations: bit for bit the live path's (the node's), equal to the
    # batch path's to round-off, at the force stamps.
    stamps_acc, accelerations = read_accelerations(out_a)
    assert np.array_equal(stamps_acc, stamps_a) and accelerations.shape == (stamps_a.size, 3)
    _, live_forces, live_accelerations, _ = compute_outputs(*samples, PARAMS)
    assert np.array_equal(accelerations, live_accelerations)
    assert np.array_equal(forces_a, live_forces)
    assert np.max(np.abs(accelerations - expected.accelerations_up_mps2)) <= 1e-9 * np.max(
        np.abs(accelerations))
    assert 0.05 < np.max(np.abs(accelerations)) < 5.0  # m/s^2: a carbody, not zeros
    # The input travels along, unchanged.
    copied = read_irregularity(out_a)
    for original, copy in zip(samples, copied):
        assert np.array_equal(original, copy)
    table = np.loadtxt(tmp_path / 'a.csv', delimiter=',', skiprows=1)
    assert np.array_equal(table[:, 0].astype(np.int64), stamps_a)
    assert np.array_equal(table[:, 1:], forces_a)


def test_process_output_matches_the_node_contract(profile_bag, tmp_path):
    out = tmp_path / 'forces'
    assert main(['process', str(profile_bag), str(out), '--storage', 'sqlite3']) == 0
    with AnyReader([out], default_typestore=typestore()) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        assert topics == {'/track/irregularity': 'geometry_msgs/msg/PointStamped',
                          **{f'/wheel_force/axle_{j}': 'geometry_msgs/msg/WrenchStamped'
                             for j in range(1, 5)},
                          **dict.fromkeys(contract.BAG_ACCELERATION_TOPICS,
                                          'geometry_msgs/msg/AccelStamped')}
        frames = {}
        for connection, bag_time, data in reader.messages(
                [c for c in reader.connections if c.topic in contract.BAG_ACCELERATION_TOPICS]):
            message = reader.deserialize(data, connection.msgtype)
            frames[connection.topic] = message.header.frame_id
            assert message.accel.linear.x == 0.0 and message.accel.angular.z == 0.0
            if len(frames) == 3:
                break
        assert frames == dict(zip(contract.BAG_ACCELERATION_TOPICS, contract.CARBODY_FRAMES))
        for connection, bag_time, data in reader.messages(
                [c for c in reader.connections if c.topic == '/wheel_force/axle_3']):
            message = reader.deserialize(data, connection.msgtype)
            assert message.header.frame_id == 'axle_3'
            stamp = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
            assert stamp == bag_time
            assert message.wrench.force.x == 0.0 and message.wrench.torque.z == 0.0
            break


def test_vectorised_cdr_equals_the_rosbags_serialiser_by_value():
    stamps = np.array([0, 999_999_999, 1_700_000_000_123_456_789], dtype=np.int64)
    forces = np.array([1.5, -2.0e3, 3.25])
    for raw, stamp, value in zip(encode_accel_stamped(stamps, forces, 'carbody_centre'), stamps,
                                 forces):
        message = typestore().deserialize_cdr(raw, contract.ACCELERATION_TYPE)
        assert message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec == stamp
        assert (message.header.frame_id, message.accel.linear.z) == ('carbody_centre', value)
        assert raw == bytes(typestore().serialize_cdr(message, contract.ACCELERATION_TYPE))
    for raw, stamp, force in zip(encode_wrench_stamped(stamps, forces, 'axle_2'), stamps,
                                 forces):
        message = typestore().deserialize_cdr(raw, 'geometry_msgs/msg/WrenchStamped')
        assert message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec == stamp
        assert message.header.frame_id == 'axle_2'
        assert message.wrench.force.z == force
        assert len(raw) == len(typestore().serialize_cdr(message,
                                                         'geometry_msgs/msg/WrenchStamped'))


def test_bad_samples_inside_a_good_bag_follow_the_node_rules(tmp_path, capsys):
    x, z = build_profile(seed=2, length_m=600.0)
    stamps = relative_stamps_ns(build_schedule(60.0, None, 0.0), x)
    z = z.copy()
    z[1000] = np.nan
    z[1500] = 0.5
    bag = tmp_path / 'bad_samples'
    with BagWriter(bag) as writer:
        write_irregularity(writer, stamps, x, z)
    code, stdout, _ = run_cli(['process', bag, tmp_path / 'out'], capsys)
    assert code == 0
    assert 'non_finite 1' in stdout and 'implausible_irregularity 1' in stdout
    _, forces = read_forces(tmp_path / 'out')
    assert np.all(np.isfinite(forces))


def test_process_error_cases(profile_bag, tmp_path, capsys):
    cases = []
    cases.append((['process', tmp_path / 'missing', tmp_path / 'o1'], 'does not exist'))
    cases.append((['process', profile_bag, tmp_path / 'o2', '--topic', '/nope'],
                  'not in bag'))
    wrong_type = tmp_path / 'wrong_type'
    with BagWriter(wrong_type) as writer:
        types = typestore().types
        message = types['std_msgs/msg/String'](data='hello')
        writer.write('/track/irregularity', 1, message)
    cases.append((['process', wrong_type, tmp_path / 'o3'], 'type'))
    corrupt = tmp_path / 'corrupt.mcap'
    storage = next(Path(profile_bag).glob('*.mcap'))
    corrupt.write_bytes(storage.read_bytes()[:2000])
    cases.append((['process', corrupt, tmp_path / 'o4'], 'cannot read'))
    backwards = tmp_path / 'backwards'
    x, z = build_profile(seed=2, length_m=100.0)
    stamps = relative_stamps_ns(build_schedule(60.0, None, 0.0), x)
    header_stamps = stamps.copy()
    header_stamps[200] = stamps[100]  # recorded in order, but the header stamp jumps back
    with BagWriter(backwards) as writer:
        types = typestore().types
        writer.add_topic('/track/irregularity', 'geometry_msgs/msg/PointStamped')
        for bag_time, stamp, chainage, height in zip(stamps, header_stamps, x, z):
            message = types['geometry_msgs/msg/PointStamped'](
                header=types['std_msgs/msg/Header'](
                    stamp=types['builtin_interfaces/msg/Time'](
                        sec=int(stamp // 1_000_000_000), nanosec=int(stamp % 1_000_000_000)),
                    frame_id='track'),
                point=types['geometry_msgs/msg/Point'](x=chainage, y=0.0, z=height))
            writer.write('/track/irregularity', int(bag_time), message)
    cases.append((['process', backwards, tmp_path / 'o5'], 'backwards'))
    existing = tmp_path / 'existing'
    existing.mkdir()
    cases.append((['process', profile_bag, existing], 'exists'))
    for args, fragment in cases:
        code, _, err = run_cli(args, capsys)
        assert code == 1, args
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith('error: ') and fragment in lines[0], err
        assert 'Traceback' not in err
    for name in ('o1', 'o2', 'o3', 'o4', 'o5'):
        assert not (tmp_path / name).exists()
    leftovers = [p.name for p in tmp_path.iterdir() if p.name.startswith('.')]
    assert leftovers == []


def test_process_console_script_runs_without_ros_environment(profile_bag, tmp_path):
    script = Path(sys.executable).with_name('vt-dynamics')
    env = {k: v for k, v in os.environ.items() if not k.startswith('ROS_')}
    result = subprocess.run([str(script), 'process', str(profile_bag), str(tmp_path / 'o')],
                            capture_output=True, text=True, env=env, timeout=120)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / 'o' / 'metadata.yaml').is_file()
