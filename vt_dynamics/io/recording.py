"""
The live recorder's bag writer: appends as messages arrive, readable at every flush.

``vt-dynamics record`` writes through this class. Unlike :class:`vt_dynamics.io.bags.BagWriter`
(a finished bag or none), a recording must survive being killed: every flush commits the
storage and rewrites ``metadata.yaml`` atomically, so a SIGKILL loses less than one flush
period and leaves a bag that reads.
"""

import contextlib
import errno
import io
import sqlite3

from rosbags.interfaces import ConnectionExtRosbag2
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.metadata import dump_qos_v9
from ruamel.yaml import YAML

from vt_dynamics import contract
from vt_dynamics.files import atomic_write
from vt_dynamics.io.bags import _check_output_path, _storage_plugin, BAG_VERSION, BagError
from vt_dynamics.io.bags import declare_ros_distro, one_line, typestore, WRITE_ERRNOS
from vt_dynamics.io.recording_stop import cut_back_mcap, discard_buffered
from vt_dynamics.io.recording_stop import MCAP_PROVISIONAL_FOOTER, RecordingStopped, stop_text

#: rosbags' mcap writer closes a chunk by itself above 1 MiB; the recording writer closes it
#: (and writes a footer) a little before, so that the file never lacks a footer between flushes.
_MCAP_CHUNK_LIMIT_BYTES = 2**20 - 2**16


class RecordingWriter:
    """
    Write a bag in place, durable against kills: always a readable bag on disk.

    Used by ``vt-dynamics record``. Unlike :class:`BagWriter` the folder exists from the start:
    :meth:`flush` (call it about once a second) commits the storage (sqlite3 transaction /
    closed mcap chunk followed by a provisional footer) and then replaces ``metadata.yaml``
    atomically, so a SIGKILL loses only what arrived after the last flush. A kill landing
    inside the flush itself (a few milliseconds) can still tear the storage file.

    Parameters
    ----------
    path : str or pathlib.Path
        Output bag folder; must not exist.
    storage : str
        ``'mcap'`` or ``'sqlite3'``.

    """

    def __init__(self, path, storage='mcap'):
        self.path = _check_output_path(path)
        self.storage = storage
        plugin = _storage_plugin(storage)
        if self.path.exists():
            raise BagError(f'output {str(self.path)!r} exists')
        try:
            self._writer = Writer(self.path, version=BAG_VERSION, storage_plugin=plugin)
            self._writer.open()
        except Exception as exc:
            raise BagError(f'cannot create bag {str(self.path)!r}: {one_line(exc)}') from None
        self._connections = {}
        self._last_stamp_ns = 0
        #: The last flush whose metadata.yaml reached the disk: (mcap footer position,
        #: {topic: count}, last bag time [ns]); what a full disk cuts the bag back to.
        self._committed = (0, {}, 0)
        #: Set once a write failed for good: the line that says so (no write after it).
        self.stopped = None
        self._committed_text = ''
        storage_writer = self._writer.storage
        if storage == 'sqlite3':
            # A transaction larger than the page cache spills into the database file before
            # commit; readers open it immutable (ignoring the journal), so keep it in memory.
            storage_writer.conn.execute('PRAGMA cache_size = -262144')
        self.flush()

    def add_topic(self, topic, msgtype, offered_qos_profiles=()):
        """Register ``topic``; ``offered_qos_profiles`` is a sequence of rosbags ``Qos``."""
        if topic not in self._connections:
            self._connections[topic] = self._writer.add_connection(
                topic, msgtype, typestore=typestore(),
                offered_qos_profiles=list(offered_qos_profiles))
        return self._connections[topic]

    def has_topic(self, topic):
        """Return whether ``topic`` is registered."""
        return topic in self._connections

    def set_custom_data(self, custom_data):
        """Set ``custom_data`` of ``metadata.yaml`` (``{str: str}``), written at each flush."""
        for key, value in custom_data.items():
            self._writer.set_custom_data(str(key), str(value))

    def write_raw(self, topic, stamp_ns, data):
        """
        Write serialized ``data`` at bag time ``stamp_ns`` [ns].

        Bag times are forced non-decreasing (a clock step back would make an unindexed mcap
        unreadable).
        """
        if self.stopped:
            raise RecordingStopped(self.stopped)
        stamp_ns = max(int(stamp_ns), self._last_stamp_ns)
        self._last_stamp_ns = stamp_ns
        storage_writer = self._writer.storage
        if self.storage == 'mcap' and \
                storage_writer.chunk.bio.tell() + len(data) > _MCAP_CHUNK_LIMIT_BYTES:
            self._guarded(self._flush_storage)
        self._writer.write(self._connections[topic], stamp_ns, data)

    def counts(self):
        """Return ``{topic: messages written}`` (those the bag keeps, once stopped)."""
        if self.stopped:
            return dict(self._committed[1])
        return {topic: self._writer.counts[conn.id] for topic, conn in self._connections.items()}

    def _flush_storage(self):
        storage_writer = self._writer.storage
        if self.storage == 'sqlite3':
            storage_writer.conn.commit()
            return
        if storage_writer.chunk.bio.tell():
            storage_writer.close_chunk()
        # A provisional footer without summary: readers then scan the records. The next chunk
        # (or the final summary written by close()) overwrites it.
        footer_at = storage_writer.bio.tell()
        footer = io.BytesIO()
        footer.write(b'\x02')
        footer.write((20).to_bytes(8, 'little'))
        footer.write(bytes(20))
        footer.write(b'\x89MCAP\x30\r\n')
        storage_writer.bio.write(footer.getvalue())
        storage_writer.bio.flush()
        storage_writer.bio.seek(footer_at)

    def _metadata_text(self):
        writer = self._writer
        count = sum(writer.counts.values())
        start = writer.min_timestamp if count else 0
        duration = max(0, writer.max_timestamp - writer.min_timestamp) if count else 0
        file_name = writer.storage.path.name
        metadata = {'rosbag2_bagfile_information': {
            'version': BAG_VERSION,
            'storage_identifier': self.storage,
            'relative_file_paths': [file_name],
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': count,
            'topics_with_message_count': [
                {'topic_metadata': {
                    'name': conn.topic,
                    'type': conn.msgtype,
                    'serialization_format': conn.ext.serialization_format,
                    'offered_qos_profiles': dump_qos_v9(conn.ext.offered_qos_profiles),
                    'type_description_hash': conn.digest},
                 'message_count': writer.counts[conn.id]}
                for conn in writer.connections if isinstance(conn.ext, ConnectionExtRosbag2)],
            'compression_format': '',
            'compression_mode': '',
            'files': [{'path': file_name,
                       'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration},
                       'message_count': count}],
            'custom_data': writer.custom_data or None,
            'ros_distro': contract.ROS_DISTRO,
        }}
        stream = io.StringIO()
        yaml = YAML(typ='safe')
        yaml.default_flow_style = False
        yaml.dump(metadata, stream)
        return stream.getvalue()

    def flush(self):
        """
        Commit what was written so far and rewrite ``metadata.yaml`` atomically.

        Raises
        ------
        RecordingStopped
            A write failed for lack of space (or quota, or a read-only filesystem): the bag
            was cut back to the last good flush, and the message says what it keeps.

        """
        if self.stopped:
            raise RecordingStopped(self.stopped)

        text = self._metadata_text()

        def commit():
            self._flush_storage()
            atomic_write(self.path / 'metadata.yaml', text, durable=True)
        self._guarded(commit)
        footer_at = self._writer.storage.bio.tell() if self.storage == 'mcap' else 0
        self._committed = (footer_at, self.counts(), self._last_stamp_ns)
        self._committed_text = text

    def _guarded(self, write):
        try:
            write()
        except OSError as exc:
            if exc.errno not in WRITE_ERRNOS:
                raise
            self._stop(exc)
        except sqlite3.OperationalError as exc:
            # sqlite3 reports a full disk as SQLITE_FULL, not as an OSError.
            if 'full' not in str(exc):
                raise
            self._stop(OSError(errno.ENOSPC, f'No space left on device (sqlite3: {exc})'))

    def _stop(self, error):
        """Cut the bag back to the last good flush and raise :class:`RecordingStopped`."""
        storage_writer = self._writer.storage
        footer_at, counts, last_stamp_ns = self._committed
        path = storage_writer.path
        if self.storage == 'mcap':
            discard_buffered(storage_writer.bio)
            cut_back_mcap(path, footer_at)
            size_bytes = footer_at + len(MCAP_PROVISIONAL_FOOTER)
        else:
            # sqlite3 rolled the failed transaction back: the database is the last commit.
            with contextlib.suppress(Exception):
                storage_writer.conn.rollback()
            with contextlib.suppress(Exception):
                storage_writer.conn.close()
            size_bytes = path.stat().st_size
        # Again: a failed close() may have left rosbags' own metadata.yaml half-written.
        with contextlib.suppress(OSError):
            atomic_write(self.path / 'metadata.yaml', self._committed_text, durable=True)
        self.stopped = stop_text(error, path, counts, size_bytes, last_stamp_ns)
        raise RecordingStopped(self.stopped) from None

    def close(self):
        """Finish the bag (mcap summary / sqlite3 commit and final ``metadata.yaml``)."""
        if self.stopped:
            return  # cut back to its last good flush, which already reads
        if self._writer.storage is not None:
            storage_writer = self._writer.storage
            # rosbags writes the final metadata.yaml itself, with its own name as the distro.
            try:
                self._writer.close()
                declare_ros_distro(self.path / 'metadata.yaml')
            except OSError as exc:
                if exc.errno not in WRITE_ERRNOS:
                    raise
                self._writer.storage = storage_writer
                self._stop(exc)
