"""
Reading and writing rosbag2 bags of the project's topics (rosbags only, no rclpy).

Bags use the ROS 2 Jazzy typestore, rosbag2 format version 9, and either the ``mcap`` or the
``sqlite3`` storage. Output bags are always folders (``metadata.yaml`` plus one storage file);
an output path ending in ``.mcap`` or ``.db3`` is refused. Inputs may be a bag folder or a bare
``.mcap`` / ``.db3`` storage file.

Topics of the project contract:

* ``/track/irregularity``: geometry_msgs/msg/PointStamped, ``header.stamp``, ``point.x`` =
  chainage [m], ``point.z`` = vertical irregularity [m].
* ``/wheel_force/axle_1`` .. ``/wheel_force/axle_4``: geometry_msgs/msg/WrenchStamped,
  ``header.frame_id`` = ``axle_N``, ``wrench.force.z`` = dynamic wheel/rail force [N].

Every failure at this boundary is raised as :class:`BagError` (a ``ValueError``) with a
one-line message; rosbags' own exceptions are translated.
"""

import errno
import os
from pathlib import Path
import re
import shutil
import tempfile

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores

from vt_dynamics import contract
from vt_dynamics.contract import FORCE_TYPE, IRREGULARITY_TYPE  # noqa: F401 (re-exported)
from vt_dynamics.files import atomic_write
from vt_dynamics.io import mcap_batch
from vt_dynamics.io.cdr import (CdrError, decode_point_stamped_many, encode_point_stamped,
                                encode_wrench_stamped_array)

IRREGULARITY_TOPIC = contract.BAG_IRREGULARITY_TOPIC
FORCE_TOPICS = contract.BAG_FORCE_TOPICS
ACCELERATION_TOPICS = contract.BAG_ACCELERATION_TOPICS
STORAGES = ('mcap', 'sqlite3')
BAG_VERSION = 9

_TYPESTORE = None


#: errno values of a failed write to the output's filesystem (full, over quota, too large,
#: read-only): the OSError names no file, so the writers say which bag it was.
WRITE_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS)


class BagError(ValueError):
    """A bag that cannot be read or written as asked (one-line message)."""


def typestore():
    """Return the shared ROS 2 Jazzy typestore."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


def _storage_plugin(storage):
    if storage not in STORAGES:
        raise BagError(f'storage {storage!r} is not supported; valid: {", ".join(STORAGES)}')
    return StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3


def _check_output_path(path):
    path = Path(path)
    if path.suffix in ('.mcap', '.db3'):
        raise BagError(
            f'output {str(path)!r} looks like a storage file; rosbag2 bags are folders, '
            'give a folder name without .mcap/.db3')
    return path


def stamp_to_ns(stamp):
    """Convert a ``builtin_interfaces/Time`` to integer nanoseconds."""
    return contract.stamp_to_ns(stamp)


class BagWriter:
    """
    Write a rosbag2 bag atomically: into a hidden sibling folder, renamed on success.

    An exception inside the ``with`` block (or a killed process) leaves no folder at
    ``path``; with ``overwrite=True`` an existing bag is replaced only once the new one is
    complete.

    Parameters
    ----------
    path : str or pathlib.Path
        Output bag folder (not ``*.mcap`` / ``*.db3``).
    storage : str
        ``'mcap'`` (default) or ``'sqlite3'``.
    overwrite : bool
        Replace an existing ``path``; otherwise an existing ``path`` raises :class:`BagError`.

    Examples
    --------
    >>> with BagWriter(tmp_path / 'bag') as bag:          # doctest: +SKIP
    ...     write_irregularity(bag, stamps_ns, chainage_m, z_m)

    """

    def __init__(self, path, storage='mcap', overwrite=False):
        self.path = _check_output_path(path)
        self.storage = storage
        self.overwrite = overwrite
        self._plugin = _storage_plugin(storage)
        self._writer = None
        self._tmp_dir = None
        self._connections = {}

    def __enter__(self):
        if self.path.exists() and not self.overwrite:
            raise BagError(f'output {str(self.path)!r} exists (use overwrite)')
        parent = self.path.parent
        if not parent.is_dir():
            raise BagError(f'output folder {str(parent)!r} does not exist')
        self._tmp_dir = Path(tempfile.mkdtemp(prefix=f'.{self.path.name}.partial-', dir=parent))
        self._writer = Writer(
            self._tmp_dir / self.path.name, version=BAG_VERSION, storage_plugin=self._plugin)
        self._writer.open()
        return self

    def add_topic(self, topic, msgtype, offered_qos_profiles=()):
        """Register ``topic`` of ``msgtype`` (e.g. 'geometry_msgs/msg/PointStamped') once."""
        if topic in self._connections:
            connection = self._connections[topic]
            if connection.msgtype != msgtype:
                raise BagError(
                    f'topic {topic!r} already has type {connection.msgtype!r}, not {msgtype!r}')
            return connection
        connection = self._writer.add_connection(
            topic, msgtype, typestore=typestore(), offered_qos_profiles=offered_qos_profiles)
        self._connections[topic] = connection
        return connection

    def write_raw(self, topic, stamp_ns, data):
        """Write serialized CDR ``data`` (bytes) at bag time ``stamp_ns`` [ns]."""
        self._writer.write(self._connections[topic], int(stamp_ns), data)

    def write_columns(self, topics, stamps_ns, columns):
        """
        Write row i of each ``columns[j]`` (uint8, shape (n, size_j)) on ``topics[j]``.

        At bag time ``stamps_ns[i]`` [ns]: the bag of :meth:`write_raw` called row by row,
        the topics in order; built with numpy for mcap (:mod:`vt_dynamics.io.mcap_batch`).
        """
        mcap_batch.write_interleaved(self._writer, [self._connections[t] for t in topics],
                                     stamps_ns, columns)

    def write(self, topic, stamp_ns, message, msgtype=None):
        """Serialize a typestore ``message`` and write it on ``topic`` at ``stamp_ns`` [ns]."""
        msgtype = msgtype or message.__msgtype__
        self.add_topic(topic, msgtype)
        self.write_raw(topic, stamp_ns, bytes(typestore().serialize_cdr(message, msgtype)))

    def __exit__(self, exc_type, exc, traceback):
        try:
            self._finish(exc_type)
        except OSError as error:
            exc = error
        if isinstance(exc, OSError) and exc.errno in WRITE_ERRNOS:
            # A full disk (its OSError names no file): say which bag, and that none was left.
            raise BagError(f'cannot write bag {str(self.path)!r}: {one_line(exc)}; nothing '
                           'was left there') from None
        return False

    def _finish(self, exc_type):
        writer, self._writer = self._writer, None
        try:
            if exc_type is not None:
                writer.abort()
                return False
            writer.close()
            built = self._tmp_dir / self.path.name
            declare_ros_distro(built / 'metadata.yaml')
            if self.path.exists():
                # Keep the old bag until the new one is in place, so a failure here loses
                # neither.
                backup = self._tmp_dir / '.replaced'
                os.replace(self.path, backup)
                os.replace(built, self.path)
            else:
                os.replace(built, self.path)
            return False
        finally:
            shutil.rmtree(self._tmp_dir, ignore_errors=True)


def declare_ros_distro(metadata_path):
    """
    Set ``ros_distro`` of a bag's ``metadata.yaml`` to the distribution the bag is for.

    rosbags writes its own name there; ``ros2 bag`` and other readers take the field as the
    ROS distribution whose message definitions the bag holds: Jazzy's.
    """
    text = Path(metadata_path).read_text(encoding='utf-8')
    updated, count = re.subn(r'^(\s*ros_distro:).*$', rf'\1 {contract.ROS_DISTRO}', text,
                             count=1, flags=re.M)
    if count != 1:
        raise BagError(f'{metadata_path}: no ros_distro field to set')
    atomic_write(metadata_path, updated)


def _as_1d(name, values, dtype, length=None):
    array = np.asarray(values, dtype=dtype)
    if array.ndim != 1:
        raise BagError(f'{name} must be 1-D, got shape {array.shape!r}')
    if length is not None and array.shape[0] != length:
        raise BagError(f'{name} has {array.shape[0]} samples, expected {length}')
    return array


def write_irregularity_bag(path, stamps_ns, chainage_m, z_m, topic=IRREGULARITY_TOPIC,
                           storage='mcap', overwrite=False):
    """Write a bag of irregularity samples only (:func:`write_irregularity` into a new bag)."""
    with BagWriter(path, storage=storage, overwrite=overwrite) as bag:
        write_irregularity(bag, stamps_ns, chainage_m, z_m, topic=topic)


def write_irregularity(bag, stamps_ns, chainage_m, z_m, topic=IRREGULARITY_TOPIC,
                       frame_id=contract.TRACK_FRAME):
    """
    Write irregularity samples as PointStamped messages (bag time = header stamp).

    Parameters
    ----------
    bag : BagWriter
        Open writer.
    stamps_ns : array_like of int
        Header stamps [ns], shape (n,).
    chainage_m : array_like of float
        Chainage [m] into ``point.x``, shape (n,).
    z_m : array_like of float
        Vertical irregularity [m] into ``point.z``, shape (n,).
    topic : str
        Topic name.
    frame_id : str
        ``header.frame_id``.

    """
    stamps_ns = _as_1d('stamps_ns', stamps_ns, np.int64)
    chainage_m = _as_1d('chainage_m', chainage_m, float, len(stamps_ns))
    z_m = _as_1d('z_m', z_m, float, len(stamps_ns))
    bag.add_topic(topic, IRREGULARITY_TYPE)
    for stamp_ns, x_m, height_m in zip(stamps_ns.tolist(), chainage_m.tolist(), z_m.tolist()):
        bag.write_raw(topic, stamp_ns, encode_point_stamped(stamp_ns, x_m, 0.0, height_m,
                                                            frame_id))


def write_forces(bag, stamps_ns, forces_n, topics=FORCE_TOPICS):
    """
    Write per-axle wheel forces as WrenchStamped messages (bag time = header stamp).

    Parameters
    ----------
    bag, stamps_ns
        As for :func:`write_irregularity`.
    forces_n : array_like of float
        ``wrench.force.z`` per axle [N], shape (n, 4); column j goes to ``topics[j]`` with
        ``frame_id`` ``contract.AXLE_FRAMES[j]``.
    topics : sequence of str
        One topic per column.

    """
    stamps_ns = _as_1d('stamps_ns', stamps_ns, np.int64)
    forces_n = np.asarray(forces_n, dtype=float)
    if forces_n.shape != (len(stamps_ns), len(topics)):
        raise BagError(
            f'forces_n has shape {forces_n.shape!r}, expected {(len(stamps_ns), len(topics))!r}')
    for topic in topics:
        bag.add_topic(topic, FORCE_TYPE)
    bag.write_columns(topics, stamps_ns, [
        encode_wrench_stamped_array(stamps_ns, forces_n[:, column], frame)
        for column, frame in zip(range(len(topics)), contract.AXLE_FRAMES)])


class _Reading:
    """Open a bag (folder or bare storage file) and translate rosbags errors to BagError."""

    def __init__(self, path):
        self.path = Path(path)
        self.reader = None

    def __enter__(self):
        if not self.path.exists():
            raise BagError(f'bag {str(self.path)!r} does not exist')
        try:
            self.reader = AnyReader([self.path], default_typestore=typestore())
            self.reader.open()
        except BagError:
            raise
        except Exception as exc:
            raise BagError(f'cannot read bag {str(self.path)!r}: {one_line(exc)}') from None
        return self

    def __exit__(self, exc_type, exc, traceback):
        reader, self.reader = self.reader, None
        if reader is not None and reader.stack is not None:
            try:
                reader.close()
            except Exception:  # noqa: B902 - closing must not mask the original error
                pass
        if exc_type is not None and not issubclass(exc_type, BagError) \
                and issubclass(exc_type, Exception):
            raise BagError(f'cannot read bag {str(self.path)!r}: {one_line(exc)}') from None
        return False

    def topics(self):
        """Map topic name -> message type."""
        return {conn.topic: conn.msgtype for conn in self.reader.connections}

    def connections_of(self, topic, msgtype):
        """Return the connections of ``topic``, checking it exists with ``msgtype``."""
        topics = self.topics()
        if topic not in topics:
            present = ', '.join(sorted(topics)) or 'none'
            raise BagError(f'topic {topic!r} not in bag {str(self.path)!r}; topics: {present}')
        if topics[topic] != msgtype:
            raise BagError(
                f'topic {topic!r} has type {topics[topic]!r}, expected {msgtype!r}')
        return [conn for conn in self.reader.connections if conn.topic == topic]

    def messages(self, connections):
        """Yield (connection, bag time ns, deserialized message)."""
        for connection, stamp_ns, data in self.reader.messages(connections=connections):
            yield connection, stamp_ns, self.reader.deserialize(data, connection.msgtype)


def one_line(exc):
    """Return an exception's message on one line (its type name when it has none)."""
    return ' '.join(str(exc).split()) or type(exc).__name__


def _check_increasing(name, stamps_ns):
    if len(stamps_ns) > 1:
        steps = np.diff(stamps_ns)
        backwards = np.flatnonzero(steps < 0)
        if backwards.size:
            index = int(backwards[0]) + 1
            raise BagError(
                f'{name} stamps go backwards at index {index}: '
                f'{int(stamps_ns[index - 1])} ns then {int(stamps_ns[index])} ns')


def read_irregularity(path, topic=IRREGULARITY_TOPIC):
    """
    Read irregularity samples from a bag folder or a bare ``.mcap`` / ``.db3`` file.

    Parameters
    ----------
    path : str or pathlib.Path
        Bag.
    topic : str
        PointStamped topic.

    Returns
    -------
    stamps_ns : numpy.ndarray of int64
        Header stamps [ns], shape (n,), non-decreasing.
    chainage_m : numpy.ndarray
        ``point.x`` [m], shape (n,).
    z_m : numpy.ndarray
        ``point.z`` [m], shape (n,).

    Raises
    ------
    BagError
        Missing/unreadable bag, topic missing or of another type, stamps going backwards.

    """
    _, messages = read_raw_topic(path, topic, IRREGULARITY_TYPE)
    return decode_irregularity(path, topic, messages)


def decode_irregularity(path, topic, messages):
    """Decode the raw PointStamped ``messages`` of ``topic`` as :func:`read_irregularity`."""
    try:
        stamps_ns, chainage, height = decode_point_stamped_many(messages)
    except CdrError as exc:
        raise BagError(f'{topic} in {str(path)!r}: malformed message ({exc})') from None
    _check_increasing(topic, stamps_ns)
    return stamps_ns, chainage, height


def read_raw_topic(path, topic, msgtype):
    """
    Read the serialised messages of one topic, checking it exists with ``msgtype``.

    Indexed mcap bags are read chunk by chunk with numpy (:func:`.mcap_batch.read_topic`:
    rosbags' per-message reading cost more than everything else ``process`` does with a
    sample); anything else through rosbags. Both give the same messages in the same order.

    Returns
    -------
    bag_times_ns : numpy.ndarray
        Bag (log) times [ns], int64, shape (n,).
    messages : numpy.ndarray or list of bytes
        The serialised messages: a (n, size) uint8 table when they are all one size.

    """
    with _Reading(path) as bag:
        connections = bag.connections_of(topic, msgtype)
        fast = None
        if len(bag.reader.readers) == 1:
            fast = mcap_batch.read_topic(bag.reader.readers[0], topic)
        if fast is not None:
            return fast
        times, messages = [], []
        for _, bag_time_ns, data in bag.reader.messages(connections=connections):
            times.append(bag_time_ns)
            messages.append(bytes(data))
    return np.array(times, dtype=np.int64), messages


def read_forces(path, topics=FORCE_TOPICS):
    """
    Read per-axle wheel forces.

    Parameters
    ----------
    path : str or pathlib.Path
        Bag folder or bare storage file.
    topics : sequence of str
        WrenchStamped topics, one per column.

    Returns
    -------
    stamps_ns : numpy.ndarray of int64
        Header stamps [ns], shape (n,).
    forces_n : numpy.ndarray
        ``wrench.force.z`` [N], shape (n, len(topics)).

    Raises
    ------
    BagError
        As :func:`read_irregularity`, and when the topics do not carry the same stamps.

    """
    return _read_columns(path, topics, FORCE_TYPE, lambda message: message.wrench.force.z)


def read_accelerations(path, topics=ACCELERATION_TOPICS):
    """Read stamps [ns] and ``accel.linear.z`` [m/s^2, up] per topic, as :func:`read_forces`."""
    return _read_columns(path, topics, contract.ACCELERATION_TYPE,
                         lambda message: message.accel.linear.z)


def _read_columns(path, topics, type_name, value_of):
    columns = []
    with _Reading(path) as bag:
        for topic in topics:
            stamps, forces = [], []
            for _, _, message in bag.messages(bag.connections_of(topic, type_name)):
                stamps.append(stamp_to_ns(message.header.stamp))
                forces.append(value_of(message))
            stamps_ns = np.asarray(stamps, dtype=np.int64)
            _check_increasing(topic, stamps_ns)
            columns.append((topic, stamps_ns, np.asarray(forces, dtype=float)))
    first_topic, stamps_ns, _ = columns[0]
    for topic, other_ns, _ in columns[1:]:
        if other_ns.shape != stamps_ns.shape or not np.array_equal(other_ns, stamps_ns):
            raise BagError(
                f'topic {topic!r} has {len(other_ns)} messages with stamps differing from '
                f'{first_topic!r} ({len(stamps_ns)} messages)')
    forces_n = np.column_stack([column[2] for column in columns]) if columns[0][2].size \
        else np.zeros((0, len(topics)))
    return stamps_ns, forces_n


def bag_summary(path):
    """
    Summarise a bag.

    Returns
    -------
    dict
        ``topics`` (list of dicts ``name``, ``type``, ``count``), ``message_count``,
        ``start_ns`` and ``end_ns`` (first and last bag time [ns], None when empty),
        ``duration_s`` (last - first [s]).

    """
    with _Reading(path) as bag:
        reader = bag.reader
        counts = {}
        for conn in reader.connections:
            name_type = (conn.topic, conn.msgtype)
            counts[name_type] = counts.get(name_type, 0) + conn.msgcount
        message_count = sum(counts.values())
        start_ns = reader.start_time if message_count else None
        end_ns = reader.end_time - 1 if message_count else None
    return {
        'path': str(path),
        'topics': [{'name': name, 'type': msgtype, 'count': count}
                   for (name, msgtype), count in sorted(counts.items())],
        'message_count': message_count,
        'start_ns': start_ns,
        'end_ns': end_ns,
        'duration_s': (end_ns - start_ns) * 1e-9 if message_count else 0.0,
    }


def iter_raw_messages(path, topics=None, start_ns=None):
    """
    Yield ``(topic, msgtype, bag time ns, serialized bytes)`` in bag-time order.

    Parameters
    ----------
    path : str or pathlib.Path
        Bag folder or bare storage file.
    topics : sequence of str, optional
        Restrict to these topics (each must exist in the bag).
    start_ns : int, optional
        Skip messages before this bag time [ns].

    """
    with _Reading(path) as bag:
        present = bag.topics()
        if topics:
            missing = [topic for topic in topics if topic not in present]
            if missing:
                raise BagError(f'topic {missing[0]!r} not in bag {str(path)!r}; topics: '
                               f'{", ".join(sorted(present)) or "none"}')
            connections = [c for c in bag.reader.connections if c.topic in topics]
        else:
            connections = list(bag.reader.connections)
        for connection, stamp_ns, data in bag.reader.messages(
                connections=connections, start=start_ns):
            yield connection.topic, connection.msgtype, stamp_ns, bytes(data)


def bag_topics(path):
    """Return ``{topic: msgtype}`` of a bag, and its first bag time [ns] (None if empty)."""
    with _Reading(path) as bag:
        count = sum(conn.msgcount for conn in bag.reader.connections)
        return bag.topics(), (bag.reader.start_time if count else None)
