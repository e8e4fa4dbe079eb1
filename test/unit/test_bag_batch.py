"""
The batch bag writer (numpy-built mcap chunks) against the per-message rosbags path.

The batch path must write the file per-message writes give, byte for byte (the ``.mcap`` and
``metadata.yaml``), whatever falls on the chunk boundaries; the force bag it writes must read
in the mcap ROS 2 decoder (``mcap_ros2``) with the values, frames and stamps given; and the
one array encoder must give the bytes of the rosbags serialiser.
"""

from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest

from vt_dynamics import contract
from vt_dynamics.io.bags import BagError, BagWriter, iter_raw_messages, typestore
from vt_dynamics.io.bags import write_irregularity
from vt_dynamics.io.cdr import (encode_point_stamped, encode_wrench_stamped,
                                encode_wrench_stamped_array)
from vt_dynamics.io.cdr import WrenchTemplate
from vt_dynamics.io.processing import OutputSelection, write_force_bag

FRAMES = ('axle_1', 'a', 'carbody_front_pivot', 'axle_4_long_frame')


def _files(bag):
    """Return {file name: bytes} of a bag folder."""
    return {path.name: path.read_bytes() for path in sorted(Path(bag).iterdir())}


def _series(rows, seed=0):
    rng = np.random.default_rng(seed)
    stamps = 10**15 + np.cumsum(rng.integers(0, 2_000_000, rows))
    return stamps, rng.standard_normal((rows, len(FRAMES)))


def _write_both(tmp_path, write):
    """Write the same bag through ``write(bag, fast)`` both ways; return both folders."""
    bags = []
    for name in ('per_message', 'batch'):
        (tmp_path / name).mkdir()
        bags.append(tmp_path / name / 'bag')
        with BagWriter(bags[-1]) as bag:
            write(bag, name == 'batch')
    return bags


def test_batch_path_writes_the_bytes_of_per_message_writes(tmp_path):
    stamps, values = _series(9000)
    topics = [f'/column_{j}' for j in range(len(FRAMES))]
    points = [encode_point_stamped(10**15 - 1000 + i, 0.25 * i, 0.0, 1e-4 * i)
              for i in range(600)]

    def write(bag, fast):
        bag.add_topic('/points', contract.IRREGULARITY_TYPE)
        for topic in topics:
            bag.add_topic(topic, contract.FORCE_TYPE)
        # Per-message writes before (schemas and channels in the pending chunk) and after.
        for i, data in enumerate(points[:400]):
            bag.write_raw('/points', 10**15 - 1000 + i, data)
        # Batches of 1, 5 and thousands of rows: chunks close inside rows and inside batches.
        for start, stop in ((0, 5), (5, 6), (6, 4000), (4000, 9000)):
            rows = slice(start, stop)
            if fast:
                bag.write_columns(topics, stamps[rows], [
                    encode_wrench_stamped_array(stamps[rows], values[rows, j], frame)
                    for j, frame in enumerate(FRAMES)])
                continue
            encoded = [encode_wrench_stamped(stamps[rows], values[rows, j], frame)
                       for j, frame in enumerate(FRAMES)]
            for row, stamp_ns in enumerate(stamps[rows].tolist()):
                for column, topic in enumerate(topics):
                    bag.write_raw(topic, stamp_ns, encoded[column][row])
        for i, data in enumerate(points[400:]):
            bag.write_raw('/points', 2 * 10**15 + i, data)

    per_message, batch = _write_both(tmp_path, write)
    files = _files(batch)
    assert files == _files(per_message)
    assert len(files['bag.mcap']) > 3 * 2**20  # several chunks


def test_write_columns_checks_its_input_and_leaves_no_bag(tmp_path):
    for columns in ([np.zeros((3, 8), dtype=np.uint8)],
                    [np.zeros((2, 8), dtype=np.uint8), np.zeros((2, 8), dtype=np.uint8)]):
        with pytest.raises(ValueError):
            with BagWriter(tmp_path / 'bag') as bag:
                bag.add_topic('/a', contract.FORCE_TYPE)
                bag.write_columns(['/a'] * len(columns), [1, 2], columns)
    assert list(tmp_path.iterdir()) == []


def _per_message_force_bag(in_bag, out_bag, stamps, forces, accelerations):
    """Write the force bag as write_force_bag did before the batch path: a call per message."""
    topics = contract.BAG_FORCE_TOPICS + contract.BAG_ACCELERATION_TOPICS
    frames = contract.AXLE_FRAMES + contract.CARBODY_FRAMES
    with BagWriter(out_bag) as bag:
        bag.add_topic(contract.BAG_IRREGULARITY_TOPIC, contract.IRREGULARITY_TYPE)
        for _, _, bag_time_ns, data in iter_raw_messages(in_bag):
            bag.write_raw(contract.BAG_IRREGULARITY_TOPIC, bag_time_ns, data)
        for topic in topics:
            bag.add_topic(topic, contract.FORCE_TYPE if 'force' in topic
                          else contract.ACCELERATION_TYPE)
        values = np.column_stack([forces, accelerations])
        encoded = [encode_wrench_stamped(stamps, values[:, j], frame)
                   for j, frame in enumerate(frames)]
        for row, stamp_ns in enumerate(stamps.tolist()):
            for column, topic in enumerate(topics):
                bag.write_raw(topic, stamp_ns, encoded[column][row])


@pytest.fixture(scope='module')
def force_bags(tmp_path_factory):
    """Return an input bag and its force bag written both ways (several mcap chunks)."""
    folder = tmp_path_factory.mktemp('force_bags')
    samples = 3000
    in_stamps = 10**12 + 3_600_000 * np.arange(samples)
    with BagWriter(folder / 'in') as bag:
        write_irregularity(bag, in_stamps, 0.25 * np.arange(samples), 1e-3 * np.sin(
            np.arange(samples)))
    steps = 5000
    stamps = 10**12 + 1_000_000 * np.arange(steps)
    rng = np.random.default_rng(3)
    forces, accelerations = rng.standard_normal((steps, 4)), rng.standard_normal((steps, 3))
    (folder / 'new').mkdir()
    (folder / 'old').mkdir()
    write_force_bag(folder / 'in', folder / 'new' / 'out', stamps, forces, accelerations)
    _per_message_force_bag(folder / 'in', folder / 'old' / 'out', stamps, forces,
                           accelerations)
    return folder, stamps, forces, accelerations


def test_force_bag_has_the_bytes_of_the_per_message_path(force_bags):
    folder = force_bags[0]
    assert _files(folder / 'new' / 'out') == _files(folder / 'old' / 'out')


def test_force_bag_decodes_with_mcap_ros2(force_bags):
    folder, stamps, forces, accelerations = force_bags
    (path,) = (folder / 'new' / 'out').glob('*.mcap')
    values = {}
    with open(path, 'rb') as stream:
        reader = make_reader(stream, validate_crcs=True, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages():
            stamp = decoded.header.stamp.sec * contract.NANOSECONDS_PER_SECOND \
                + decoded.header.stamp.nanosec
            assert stamp == message.log_time == message.publish_time
            if channel.topic == contract.BAG_IRREGULARITY_TOPIC:
                value = decoded.point.z
            elif channel.topic in contract.BAG_FORCE_TOPICS:
                value = decoded.wrench.force.z
                assert decoded.wrench.force.x == decoded.wrench.torque.z == 0.0
            else:
                value = decoded.accel.linear.z
                assert decoded.accel.linear.x == decoded.accel.angular.z == 0.0
            values.setdefault(channel.topic, []).append((decoded.header.frame_id, stamp, value))
    for column, topic in enumerate(contract.BAG_FORCE_TOPICS):
        assert values[topic] == list(zip([contract.AXLE_FRAMES[column]] * len(stamps),
                                         stamps.tolist(), forces[:, column].tolist()))
    for column, topic in enumerate(contract.BAG_ACCELERATION_TOPICS):
        assert values[topic] == list(zip([contract.CARBODY_FRAMES[column]] * len(stamps),
                                         stamps.tolist(), accelerations[:, column].tolist()))
    assert len(values[contract.BAG_IRREGULARITY_TOPIC]) == 3000


def test_sqlite3_force_bag_takes_the_per_message_path(force_bags, tmp_path):
    folder, stamps, forces, accelerations = force_bags
    write_force_bag(folder / 'in', tmp_path / 'out', stamps, forces, accelerations,
                    outputs=OutputSelection(storage='sqlite3'))
    new = list(iter_raw_messages(tmp_path / 'out'))
    assert new == list(iter_raw_messages(folder / 'new' / 'out'))
    with pytest.raises(BagError, match='exists'):
        write_force_bag(folder / 'in', tmp_path / 'out', stamps, forces, accelerations)


@pytest.mark.parametrize('frame', ['', 'a', 'axle_1', 'abcd', 'abcdefghijk', 'carbody_centre'])
def test_array_encoder_gives_the_rosbags_serialiser_bytes(frame):
    stamps = np.array([0, 999_999_999, 1_700_000_000_123_456_789], dtype=np.int64)
    values = np.array([1.5, -2.0e3, 3.25])
    encoded = encode_wrench_stamped_array(stamps, values, frame)
    template = WrenchTemplate(frame)
    for row, (stamp_ns, value) in enumerate(zip(stamps.tolist(), values.tolist())):
        for msgtype in (contract.FORCE_TYPE, contract.ACCELERATION_TYPE):
            message = typestore().deserialize_cdr(encoded[row].tobytes(), msgtype)
            assert bytes(typestore().serialize_cdr(message, msgtype)) == encoded[row].tobytes()
            assert message.header.frame_id == frame
        assert template.encode(stamp_ns, value) == encoded[row].tobytes()
