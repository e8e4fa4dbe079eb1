"""Tests of vt_dynamics.io.bags on real rosbag2 bags written into tmp_path."""

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores
from ruamel.yaml import YAML

from vt_dynamics.io.bags import (bag_summary, BagError, BagWriter, FORCE_TOPICS,
                                 iter_raw_messages, read_forces, read_irregularity,
                                 read_raw_topic, write_forces, write_irregularity)
from vt_dynamics.io.cdr import encode_point_stamped
from vt_dynamics.io.recording import RecordingWriter

N_SAMPLES = 50
T0_NS = 1_700_000_000_000_000_000
DT_NS = 2_000_000


def _samples():
    stamps_ns = T0_NS + DT_NS * np.arange(N_SAMPLES, dtype=np.int64)
    chainage_m = 0.25 * np.arange(N_SAMPLES)
    z_m = 1e-3 * np.sin(0.3 * np.arange(N_SAMPLES))
    forces_n = np.arange(N_SAMPLES * 4, dtype=float).reshape(N_SAMPLES, 4) * 10.0 - 500.0
    return stamps_ns, chainage_m, z_m, forces_n


def _write_bag(path, storage='mcap'):
    stamps_ns, chainage_m, z_m, forces_n = _samples()
    with BagWriter(path, storage=storage) as bag:
        write_irregularity(bag, stamps_ns, chainage_m, z_m)
        write_forces(bag, stamps_ns, forces_n)
    return path


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_round_trip(tmp_path, storage):
    bag = _write_bag(tmp_path / 'bag', storage)
    stamps_ns, chainage_m, z_m, forces_n = _samples()
    read_stamps, read_chainage, read_z = read_irregularity(bag)
    assert read_stamps.dtype == np.int64
    np.testing.assert_array_equal(read_stamps, stamps_ns)
    np.testing.assert_array_equal(read_chainage, chainage_m)
    np.testing.assert_array_equal(read_z, z_m)
    force_stamps, read_forces_n = read_forces(bag)
    np.testing.assert_array_equal(force_stamps, stamps_ns)
    np.testing.assert_array_equal(read_forces_n, forces_n)
    storage_file = bag / ('bag.mcap' if storage == 'mcap' else 'bag.db3')
    assert storage_file.is_file()
    np.testing.assert_array_equal(read_irregularity(storage_file)[2], z_m)


def test_bare_mcap_written_by_rosbags(tmp_path):
    typestore = get_typestore(Stores.ROS2_JAZZY)
    types = typestore.types
    with Writer(tmp_path / 'plain', version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection('/track/irregularity',
                                           'geometry_msgs/msg/PointStamped', typestore=typestore)
        for k in range(3):
            message = types['geometry_msgs/msg/PointStamped'](
                header=types['std_msgs/msg/Header'](
                    stamp=types['builtin_interfaces/msg/Time'](sec=10 + k, nanosec=5),
                    frame_id='track'),
                point=types['geometry_msgs/msg/Point'](x=float(k), y=0.0, z=-0.5 * k))
            writer.write(connection, k, bytes(typestore.serialize_cdr(
                message, 'geometry_msgs/msg/PointStamped')))
    stamps_ns, chainage_m, z_m = read_irregularity(tmp_path / 'plain' / 'plain.mcap')
    assert stamps_ns.tolist() == [10_000_000_005, 11_000_000_005, 12_000_000_005]
    assert chainage_m.tolist() == [0.0, 1.0, 2.0]
    assert z_m.tolist() == [0.0, -0.5, -1.0]


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_metadata_consistent_with_data(tmp_path, storage):
    bag = _write_bag(tmp_path / 'bag', storage)
    info = YAML(typ='safe').load((bag / 'metadata.yaml').read_text())
    info = info['rosbag2_bagfile_information']
    assert info['version'] == 9
    assert info['storage_identifier'] == storage
    counts = {entry['topic_metadata']['name']: entry['message_count']
              for entry in info['topics_with_message_count']}
    types = {entry['topic_metadata']['name']: entry['topic_metadata']['type']
             for entry in info['topics_with_message_count']}
    assert counts == {'/track/irregularity': N_SAMPLES, **dict.fromkeys(FORCE_TOPICS, N_SAMPLES)}
    assert types['/track/irregularity'] == 'geometry_msgs/msg/PointStamped'
    assert types['/wheel_force/axle_3'] == 'geometry_msgs/msg/WrenchStamped'
    assert info['message_count'] == 5 * N_SAMPLES
    assert info['starting_time']['nanoseconds_since_epoch'] == T0_NS
    assert info['duration']['nanoseconds'] == (N_SAMPLES - 1) * DT_NS
    summary = bag_summary(bag)
    assert summary['message_count'] == 5 * N_SAMPLES
    assert summary['start_ns'] == T0_NS
    assert summary['end_ns'] == T0_NS + (N_SAMPLES - 1) * DT_NS
    assert summary['duration_s'] == pytest.approx((N_SAMPLES - 1) * DT_NS * 1e-9, abs=1e-12)
    assert {topic['name']: topic['count'] for topic in summary['topics']} == counts


def test_missing_path(tmp_path):
    with pytest.raises(BagError, match='does not exist'):
        read_irregularity(tmp_path / 'nothing')


def test_not_a_bag(tmp_path):
    (tmp_path / 'empty_folder').mkdir()
    with pytest.raises(BagError, match='cannot read bag'):
        read_irregularity(tmp_path / 'empty_folder')


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_truncated_storage_file(tmp_path, storage):
    bag = _write_bag(tmp_path / 'bag', storage)
    storage_file = bag / ('bag.mcap' if storage == 'mcap' else 'bag.db3')
    data = storage_file.read_bytes()
    storage_file.write_bytes(data[:len(data) // 2])
    with pytest.raises(BagError, match='cannot read bag') as error:
        read_irregularity(bag)
    assert '\n' not in str(error.value)
    with pytest.raises(BagError, match='cannot read bag'):
        read_irregularity(storage_file)


def test_corrupt_metadata(tmp_path):
    bag = _write_bag(tmp_path / 'bag')
    (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: [')
    with pytest.raises(BagError, match='cannot read bag'):
        bag_summary(bag)


def test_topic_not_in_bag_lists_topics(tmp_path):
    bag = _write_bag(tmp_path / 'bag')
    with pytest.raises(BagError, match=r"'/other' not in bag .*/track/irregularity"):
        read_irregularity(bag, topic='/other')


def test_topic_of_wrong_type(tmp_path):
    bag = _write_bag(tmp_path / 'bag')
    with pytest.raises(BagError, match=r"'/wheel_force/axle_1' has type "
                                       r"'geometry_msgs/msg/WrenchStamped', expected "
                                       r"'geometry_msgs/msg/PointStamped'"):
        read_irregularity(bag, topic='/wheel_force/axle_1')


def test_stamps_going_backwards(tmp_path):
    types = get_typestore(Stores.ROS2_JAZZY).types
    with BagWriter(tmp_path / 'bag') as bag:
        # Bag times increase; the header stamps (what read_irregularity returns) do not.
        for bag_time_ns, stamp_ns in enumerate([10, 20, 15, 30]):
            bag.write('/track/irregularity', bag_time_ns, types['geometry_msgs/msg/PointStamped'](
                header=types['std_msgs/msg/Header'](
                    stamp=types['builtin_interfaces/msg/Time'](sec=0, nanosec=stamp_ns),
                    frame_id='track'),
                point=types['geometry_msgs/msg/Point'](x=0.0, y=0.0, z=0.0)))
    with pytest.raises(BagError, match='backwards at index 2: 20 ns then 15 ns'):
        read_irregularity(tmp_path / 'bag')


def test_force_topics_with_different_stamps(tmp_path):
    with BagWriter(tmp_path / 'bag') as bag:
        write_forces(bag, [1, 2], np.zeros((2, 4)))
        write_forces(bag, [3], np.zeros((1, 1)), topics=['/wheel_force/axle_1'])
    with pytest.raises(BagError, match="'/wheel_force/axle_2' has 2 messages"):
        read_forces(tmp_path / 'bag')


def test_failed_write_leaves_nothing(tmp_path):
    with pytest.raises(RuntimeError):
        with BagWriter(tmp_path / 'bag') as bag:
            write_irregularity(bag, [1, 2], [0.0, 1.0], [0.0, 0.0])
            raise RuntimeError('interrupted')
    assert list(tmp_path.iterdir()) == []


def test_overwrite_rule(tmp_path):
    bag = _write_bag(tmp_path / 'bag')
    with pytest.raises(BagError, match='exists'):
        with BagWriter(bag):
            pass
    with pytest.raises(RuntimeError):
        with BagWriter(bag, overwrite=True) as writer:
            write_irregularity(writer, [1], [0.0], [9.0])
            raise RuntimeError('interrupted')
    assert read_irregularity(bag)[2].size == N_SAMPLES
    with BagWriter(bag, overwrite=True) as writer:
        write_irregularity(writer, [1], [0.0], [9.0])
    assert read_irregularity(bag)[2].tolist() == [9.0]
    assert sorted(path.name for path in tmp_path.iterdir()) == ['bag']


def test_storage_file_as_output_refused(tmp_path):
    with pytest.raises(BagError, match='folders'):
        BagWriter(tmp_path / 'bag.mcap')
    with pytest.raises(BagError, match="storage 'zip'"):
        BagWriter(tmp_path / 'bag', storage='zip')


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_recording_writer_readable_before_close(tmp_path, storage):
    source = _write_bag(tmp_path / 'source')
    messages = list(iter_raw_messages(source, ['/track/irregularity']))
    writer = RecordingWriter(tmp_path / 'rec', storage=storage)
    writer.add_topic('/track/irregularity', 'geometry_msgs/msg/PointStamped')
    for _, _, stamp_ns, data in messages[:30]:
        writer.write_raw('/track/irregularity', stamp_ns, data)
    writer.flush()
    for _, _, stamp_ns, data in messages[30:]:
        writer.write_raw('/track/irregularity', stamp_ns, data)
    # Not flushed, not closed (as after a SIGKILL): the first 30 are readable.
    assert read_irregularity(tmp_path / 'rec')[0].size == 30
    assert bag_summary(tmp_path / 'rec')['message_count'] == 30
    writer.close()
    np.testing.assert_array_equal(read_irregularity(tmp_path / 'rec')[0], _samples()[0])


def _rosbags_messages(path, topic):
    """Return the topic's (bag time, bytes) through rosbags' own reader: the reference."""
    return [(stamp_ns, data) for _, _, stamp_ns, data in iter_raw_messages(path, [topic])]


def _as_pairs(times, messages):
    rows = ([row.tobytes() for row in messages] if isinstance(messages, np.ndarray)
            else [bytes(message) for message in messages])
    return list(zip(times.tolist(), rows))


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_fast_topic_reading_equals_rosbags(tmp_path, storage):
    """Same messages, same order: one-topic chunks, interleaved topics, many chunks."""
    rng = np.random.default_rng(2)
    count = 12_000  # two 1 MiB chunks of the input topic, five of the force topics
    stamps_ns = T0_NS + DT_NS * np.arange(count, dtype=np.int64)
    forces_n = rng.standard_normal((count, 4)) * 1e3
    with BagWriter(tmp_path / 'bag', storage=storage) as bag:
        write_irregularity(bag, stamps_ns, 0.25 * np.arange(count), 1e-3 * rng.standard_normal(
            count))
        write_forces(bag, stamps_ns, forces_n)
        # A message of another size (frame id 'track_b') late on the input topic: its chunk
        # is walked record by record.
        bag.write_raw('/track/irregularity', int(stamps_ns[-1]) + 1, encode_point_stamped(
            int(stamps_ns[-1]) + 1, 1.0, 0.0, 0.0, frame_id='track_b'))
    for topic in ('/track/irregularity', FORCE_TOPICS[2]):
        times, messages = read_raw_topic(tmp_path / 'bag', topic, 'geometry_msgs/msg/'
                                         + ('PointStamped' if 'track' in topic
                                            else 'WrenchStamped'))
        assert _as_pairs(times, messages) == _rosbags_messages(tmp_path / 'bag', topic)
    # A recording closes its chunks at every flush: chunks of different lengths.
    messages = _rosbags_messages(tmp_path / 'bag', '/track/irregularity')
    writer = RecordingWriter(tmp_path / 'rec', storage=storage)
    writer.add_topic('/track/irregularity', 'geometry_msgs/msg/PointStamped')
    for index, (stamp_ns, data) in enumerate(messages):
        writer.write_raw('/track/irregularity', stamp_ns, data)
        if index % 997 == 0:
            writer.flush()
    writer.close()
    times, read = read_raw_topic(tmp_path / 'rec', '/track/irregularity',
                                 'geometry_msgs/msg/PointStamped')
    assert _as_pairs(times, read) == messages
