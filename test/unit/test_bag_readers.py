"""
The project's bags read by an independent reader, and the rosbags range the recorder needs.

``mcap`` (the format's own Python library) reads every message of a bag written by
:class:`BagWriter` and of a live recording by :class:`RecordingWriter`, with its CRC checks on,
and both bags declare ``ros_distro: jazzy``. rosbags writes the CRC fields as 0, which the
format defines as "not computed": the reader then checks the structure (magic, records,
summary, statistics), not checksums; ``test_crc_fields_are_not_computed`` keeps that stated.
"""

import importlib.metadata
from pathlib import Path
import re

from mcap.reader import make_reader
import numpy as np
from ruamel.yaml import YAML

from vt_dynamics import contract
from vt_dynamics.io.bags import BagWriter, write_forces, write_irregularity
from vt_dynamics.io.cdr import encode_point_stamped
from vt_dynamics.io.recording import RecordingWriter

REPOSITORY = Path(__file__).resolve().parents[2]
N_SAMPLES = 500


def _metadata(bag):
    return YAML(typ='safe').load((bag / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']


def _read_with_mcap(bag):
    """Return {topic: [(log_time, data)]} of the bag's one .mcap file, CRCs checked."""
    (path,) = sorted(bag.glob('*.mcap'))
    messages = {}
    with open(path, 'rb') as stream:
        reader = make_reader(stream, validate_crcs=True)
        header = reader.get_header()
        assert header.profile == 'ros2'
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert schema.encoding == 'ros2msg' and channel.message_encoding == 'cdr'
            messages.setdefault(channel.topic, []).append((message.log_time, message.data))
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == sum(len(v) for v in messages.values())
    return messages


def test_bag_writer_bag_reads_with_mcap_and_declares_jazzy(tmp_path):
    stamps = 1_000 * contract.NANOSECONDS_PER_SECOND + 3_600_000 * np.arange(N_SAMPLES)
    forces = np.arange(N_SAMPLES * 4, dtype=float).reshape(N_SAMPLES, 4)
    with BagWriter(tmp_path / 'bag') as bag:
        write_irregularity(bag, stamps, 0.25 * np.arange(N_SAMPLES), np.zeros(N_SAMPLES))
        write_forces(bag, stamps, forces)
    messages = _read_with_mcap(tmp_path / 'bag')
    written = (contract.BAG_IRREGULARITY_TOPIC,) + contract.BAG_FORCE_TOPICS
    assert sorted(messages) == sorted(written)
    assert all(len(entries) == N_SAMPLES for entries in messages.values())
    assert [t for t, _ in messages[contract.BAG_IRREGULARITY_TOPIC]] == stamps.tolist()
    metadata = _metadata(tmp_path / 'bag')
    assert metadata['ros_distro'] == contract.ROS_DISTRO
    assert metadata['message_count'] == 5 * N_SAMPLES


def test_recording_reads_with_mcap_and_declares_jazzy(tmp_path):
    writer = RecordingWriter(tmp_path / 'rec')
    writer.add_topic(contract.BAG_IRREGULARITY_TOPIC, contract.IRREGULARITY_TYPE)
    payloads = [encode_point_stamped(10**12 + 4_000_000 * i, 0.25 * i, 0.0, 1e-4 * i)
                for i in range(N_SAMPLES)]
    for i, data in enumerate(payloads):
        writer.write_raw(contract.BAG_IRREGULARITY_TOPIC, 10**12 + 4_000_000 * i, data)
        if i % 100 == 99:
            writer.flush()
    writer.close()
    messages = _read_with_mcap(tmp_path / 'rec')
    assert [data for _, data in messages[contract.BAG_IRREGULARITY_TOPIC]] == payloads
    assert _metadata(tmp_path / 'rec')['ros_distro'] == contract.ROS_DISTRO


def test_crc_fields_are_not_computed(tmp_path):
    """Every CRC field is 0 in bags from rosbags ("not computed"); if that changes, check them."""
    from mcap.records import DataEnd, Footer
    from mcap.stream_reader import StreamReader
    with BagWriter(tmp_path / 'bag') as bag:
        write_irregularity(bag, 10**12 + 3_600_000 * np.arange(50), 0.25 * np.arange(50),
                           np.zeros(50))
    (path,) = sorted((tmp_path / 'bag').glob('*.mcap'))
    with open(path, 'rb') as stream:
        records = list(StreamReader(stream).records)
    crcs = [record.data_section_crc for record in records if isinstance(record, DataEnd)]
    crcs += [record.summary_crc for record in records if isinstance(record, Footer)]
    assert crcs == [0, 0]


def test_installed_rosbags_is_in_the_pinned_range():
    """The recorder drives rosbags internals: setup.py pins the range it was tested with."""
    setup_text = (REPOSITORY / 'setup.py').read_text(encoding='utf-8')
    pin = re.search(r"'rosbags>=([\d.]+),<([\d.]+)'", setup_text)
    assert pin, 'setup.py must pin rosbags to a range'
    version = tuple(int(part) for part in importlib.metadata.version('rosbags').split('.')[:3])
    low = tuple(int(part) for part in pin.group(1).split('.'))
    high = tuple(int(part) for part in pin.group(2).split('.'))
    assert low <= version < high, (version, low, high)
    # The internals io/recording.py uses, present in this version.
    from rosbags.rosbag2.storage_mcap import McapWriter
    for name in ('close_chunk', 'chunk', 'bio'):
        assert name in McapWriter.__dict__ or name in McapWriter.__init__.__code__.co_names \
            or hasattr(McapWriter, name), name
