"""
Many fixed-size messages into a rosbags mcap bag at once: records and chunks built with numpy.

rosbags' ``McapWriter.write`` costs about 5 us per message (a ``BytesIO`` and five small writes
per record, a tuple per message index entry): 190,000 messages/s, far below the disk. When the
messages of a topic all have the same size (the wheel forces and accelerations: only the stamp
and one float differ), every record's place is known in advance, so the records, the chunk
boundaries and the message indexes are computed with numpy and written one chunk per call.

The file is the one rosbags writes for the same sequence of ``write`` calls, byte for byte:
the same message records in the same order, each chunk closed after the message that takes it
past 1 MiB, the same message index and chunk index records, CRC fields 0 ("not computed") and
no compression, as rosbags does for the project's bags. The writer's counters (messages per
channel, first and last time) are updated as ``write`` would, so rosbags' own ``close()``
writes the summary (schemas, channels, chunk indexes, statistics) and ``metadata.yaml``; the
tests compare the files with those of the per-message path.
"""

from collections import defaultdict
from io import BytesIO
import struct

import numpy as np
from rosbags.rosbag2.enums import CompressionMode
from rosbags.rosbag2.storage_mcap import decompress, McapReader, McapWriter, PendingChunk

#: rosbags closes a chunk as soon as its records exceed this size [bytes].
CHUNK_LIMIT_BYTES = 2**20
#: A message record without its data: opcode, record length, channel id, sequence, log time,
#: publish time [bytes].
MESSAGE_RECORD_OVERHEAD = 1 + 8 + 2 + 4 + 8 + 8
_OP_MESSAGE, _OP_CHUNK, _OP_MESSAGE_INDEX = 0x05, 0x06, 0x07
_EMPTY_START, _EMPTY_END = 2**63 - 1, 0


def supports(writer):
    """Return whether :func:`write_interleaved` can write to this open rosbags ``Writer``."""
    return (isinstance(writer.storage, McapWriter) and writer.storage.compression == ''
            and writer.compression_mode == CompressionMode.NONE)


def _u64(value):
    return int(value).to_bytes(8, 'little')


def _records(connections, stamps, columns):
    """Return the message records of all rows as one (rows, row bytes) uint8 array."""
    sizes = [MESSAGE_RECORD_OVERHEAD + column.shape[1] for column in columns]
    # Typed fields at their offsets in the row: one strided store of n items per field, where
    # uint8 slices would loop over the bytes of each row (about twice as slow). Every byte is
    # stored once: the constant head (opcode, length, channel id, sequence 0), both times,
    # the data.
    names, formats, offsets, at = [], [], [], 0
    for index, size in enumerate(sizes):
        names += [f'head_{index}', f'log_{index}', f'publish_{index}', f'data_{index}']
        formats += ['V15', '<u8', '<u8', f'V{size - MESSAGE_RECORD_OVERHEAD}']
        offsets += [at, at + 15, at + 23, at + MESSAGE_RECORD_OVERHEAD]
        at += size
    records = np.empty((stamps.shape[0], at), dtype=np.uint8)
    fields = records.view(np.dtype({'names': names, 'formats': formats, 'offsets': offsets,
                                    'itemsize': at}))[:, 0]
    for index, (connection, column) in enumerate(zip(connections, columns)):
        fields[f'head_{index}'] = np.void(
            bytes([_OP_MESSAGE]) + _u64(sizes[index] - 9) + connection.id.to_bytes(2, 'little')
            + bytes(4))
        # Log time and publish time are both the stamp, as rosbags writes them.
        fields[f'log_{index}'] = stamps
        fields[f'publish_{index}'] = stamps
        fields[f'data_{index}'] = np.ascontiguousarray(column).view(
            f'V{column.shape[1]}')[:, 0]
    return records, np.cumsum([0] + sizes)


def write_interleaved(writer, connections, stamps_ns, columns):
    """
    Write ``columns[j][i]`` on ``connections[j]`` at bag time ``stamps_ns[i]``, row by row.

    The same file as ``for i: for j: writer.write(connections[j], stamps_ns[i],
    columns[j][i].tobytes())`` (rows in order, within a row the columns in order), a pending
    chunk before and after included, so per-message writes may precede and follow.

    Parameters
    ----------
    writer : rosbags.rosbag2.Writer
        Open writer. With mcap storage and no compression (:func:`supports`) the batch path;
        otherwise (sqlite3) one ``writer.write`` per message.
    connections : sequence of rosbags.interfaces.Connection
        One per column, distinct, added to ``writer``.
    stamps_ns : array_like of int
        Bag (log and publish) time per row [ns], shape (n,), >= 0.
    columns : sequence of numpy.ndarray of uint8
        Serialised messages, shape (n, size_j) each: row i is the message of row i.

    """
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    columns = [np.asarray(column, dtype=np.uint8) for column in columns]
    if len({connection.id for connection in connections}) != len(connections) or \
            len(columns) != len(connections):
        raise ValueError('one distinct connection per column is needed')
    if any(connection not in writer.connections for connection in connections):
        raise ValueError('a connection is not added to this writer')
    if any(column.ndim != 2 or column.shape[0] != stamps.shape[0] for column in columns):
        raise ValueError(f'columns must have shape ({stamps.shape[0]}, size)')
    if not stamps.size or not columns:
        return
    if stamps.min() < 0:
        raise ValueError('bag times must be >= 0 ns')
    if not supports(writer):
        # sqlite3 (or a compressing writer): one call per message, as before.
        for row, stamp_ns in enumerate(stamps.tolist()):
            for connection, column in zip(connections, columns):
                writer.write(connection, stamp_ns, column[row].tobytes())
        return
    records, bounds = _records(connections, stamps, columns)
    _Batch(writer.storage, connections, stamps, records, bounds).write()
    storage = writer.storage
    for connection in connections:
        writer.counts[connection.id] += stamps.size
        storage.channel_stats[connection.id] += stamps.size
    first, last = int(stamps.min()), int(stamps.max())
    writer.min_timestamp = min(writer.min_timestamp, first)
    writer.max_timestamp = max(writer.max_timestamp, last)
    storage.message_start_time = min(storage.message_start_time, first)
    storage.message_end_time = max(storage.message_end_time, last)


class _Batch:
    """The rows of one :func:`write_interleaved` call, cut into chunks as rosbags cuts them."""

    def __init__(self, storage, connections, stamps, records, bounds):
        self.storage, self.connections, self.stamps = storage, connections, stamps
        self.flat = records.reshape(-1)
        self.row_bytes = records.shape[1]
        #: Start of each column's record within a row, and the row's size [bytes].
        self.bounds = bounds
        self.columns = len(connections)
        self.messages = stamps.size * self.columns

    def _end_of(self, message):
        row, column = divmod(message, self.columns)
        return row * self.row_bytes + int(self.bounds[column + 1])

    def _first_ending_after(self, position):
        """Index of the first message whose record ends after byte ``position`` of the batch."""
        row, rest = divmod(position, self.row_bytes)
        column = int(np.searchsorted(self.bounds[1:], rest, side='right'))
        return row * self.columns + column

    def write(self):
        message, position = 0, 0
        while message < self.messages:
            pending = self.storage.chunk
            held = pending.bio.tell()
            # rosbags checks the size after each message: the chunk closes with the first
            # message whose record ends past the limit.
            last = self._first_ending_after(position + CHUNK_LIMIT_BYTES - held)
            if last >= self.messages:
                self._keep_pending(message, position)
                return
            end = self._end_of(last)
            self._close_chunk(message, last, position, end)
            message, position = last + 1, end

    def _entries(self, first, last, position, held):
        """Yield (column, index entries) of messages first..last, in order of appearance."""
        found = []
        for column in range(self.columns):
            row_first = -(-(first - column) // self.columns)
            row_last = (last - column) // self.columns
            if row_last >= row_first:
                rows = np.arange(row_first, row_last + 1)
                entries = np.empty((rows.size, 2), dtype='<u8')
                entries[:, 0] = self.stamps[rows]
                entries[:, 1] = rows * self.row_bytes + (int(self.bounds[column]) + held
                                                         - position)
                found.append((row_first * self.columns + column, column, entries))
        return [(column, entries) for _, column, entries in sorted(found)]

    def _times(self, first, last, pending):
        stamps = self.stamps[first // self.columns:last // self.columns + 1]
        return (min(pending.message_start_time, int(stamps.min())),
                max(pending.message_end_time, int(stamps.max())))

    def _indexes(self, first, last, position, pending):
        """Return {channel id: index entries} in rosbags' order: pending channels first."""
        held = pending.bio.tell()
        indexes = {cid: np.array(entries, dtype='<u8').reshape(-1, 2)
                   for cid, entries in pending.msgs.items()}
        for column, entries in self._entries(first, last, position, held):
            cid = self.connections[column].id
            indexes[cid] = np.concatenate([indexes[cid], entries]) if cid in indexes \
                else entries
        return indexes

    def _close_chunk(self, first, last, position, end):
        """Write messages first..last (bytes position..end) and the pending chunk as a chunk."""
        storage, pending = self.storage, self.storage.chunk
        start_time, end_time = self._times(first, last, pending)
        held = pending.bio.getbuffer()
        size = len(held) + end - position
        compression = storage.compression.encode()
        head = (bytes([_OP_CHUNK])
                + _u64(8 + 8 + 8 + 4 + 4 + len(compression) + 8 + size)
                + _u64(start_time) + _u64(end_time) + _u64(size) + bytes(4)
                + len(compression).to_bytes(4, 'little') + compression + _u64(size))
        indexes = self._indexes(first, last, position, pending)
        bio = storage.bio
        chunk_start = bio.tell()
        bio.write(head)
        bio.write(held)
        bio.write(memoryview(self.flat)[position:end])
        chunk_end = bio.tell()
        del held  # a BytesIO cannot be replaced while its buffer is exported
        # The message indexes in one write: one each would be a system call per index (each
        # larger than the file's buffer), a third of the time of writing the records.
        offsets, parts, at = [], [], chunk_end
        for cid, entries in indexes.items():
            offsets.append((cid, at))
            parts += [bytes([_OP_MESSAGE_INDEX]) + _u64(2 + 4 + entries.nbytes)
                      + cid.to_bytes(2, 'little') + entries.nbytes.to_bytes(4, 'little'),
                      entries.tobytes()]
            at += 15 + entries.nbytes
        bio.write(b''.join(parts))
        index = BytesIO()
        index.write(_u64(start_time) + _u64(end_time) + _u64(chunk_start)
                    + _u64(chunk_end - chunk_start)
                    + (len(offsets) * 10).to_bytes(4, 'little'))
        for cid, offset in offsets:
            index.write(cid.to_bytes(2, 'little') + _u64(offset))
        index.write(_u64(bio.tell() - chunk_end) + len(compression).to_bytes(4, 'little')
                    + compression + _u64(size) + _u64(size))
        storage.chunks.append(index)
        storage.chunk = PendingChunk(_EMPTY_START, _EMPTY_END, BytesIO(), defaultdict(list))

    def _keep_pending(self, first, position):
        """Append messages first.. to rosbags' pending chunk, as its write() would."""
        pending = self.storage.chunk
        last = self.messages - 1
        pending.message_start_time, pending.message_end_time = self._times(first, last,
                                                                           pending)
        held = pending.bio.tell()
        for column, entries in self._entries(first, last, position, held):
            pending.msgs[self.connections[column].id].extend(map(tuple, entries.tolist()))
        pending.bio.write(memoryview(self.flat)[position:])


# ---- reading ----

_RECORD_HEAD = struct.Struct('<BQ')
_MESSAGE_HEAD = struct.Struct('<HIQQ')


def _chunk_messages(raw, channel_ids):
    """
    Return the messages of ``channel_ids`` in one decompressed chunk: (log times, data).

    A chunk of one topic's same-size messages (what the project's writers and rosbag2's
    recorder produce for a fixed-layout topic) is read as one strided table; any other is
    walked record by record. Data come back as a (n, size) uint8 table or a list of bytes.
    """
    # Records before the first message (a writer puts its schemas and channels there).
    begin = 0
    while begin + 9 <= len(raw) and raw[begin] != _OP_MESSAGE:
        begin += 9 + _RECORD_HEAD.unpack_from(raw, begin)[1]
    if begin + 9 <= len(raw):
        size = 9 + int.from_bytes(raw[begin + 1:begin + 9], 'little')
        if size > MESSAGE_RECORD_OVERHEAD and (len(raw) - begin) % size == 0:
            table = np.frombuffer(raw, dtype=np.uint8, offset=begin).reshape(-1, size)
            if (table[:, 0] == _OP_MESSAGE).all() and (table[:, 1:9] == table[0, 1:9]).all():
                channels = np.ascontiguousarray(table[:, 9:11]).view('<u2')[:, 0]
                times = np.ascontiguousarray(table[:, 15:23]).view('<u8')[:, 0]
                keep = np.isin(channels, list(channel_ids))
                return times[keep].astype(np.int64), table[keep, MESSAGE_RECORD_OVERHEAD:]
    times, data, position = [], [], 0
    while position < len(raw):
        opcode, length = _RECORD_HEAD.unpack_from(raw, position)
        start = position + 9
        if opcode == _OP_MESSAGE:
            channel, _, log_time, _ = _MESSAGE_HEAD.unpack_from(raw, start)
            if channel in channel_ids:
                times.append(log_time)
                data.append(raw[start + 22:start + length])
        position = start + length
    if data and all(len(item) == len(data[0]) for item in data):
        data = np.frombuffer(b''.join(data), dtype=np.uint8).reshape(len(data), -1)
    return np.array(times, dtype=np.int64), data


def read_topic(reader, topic):
    """
    Read one topic's raw messages of an opened rosbags bag in its order, fast; or None.

    The same messages in the same order as rosbags' ``messages()`` (storages one after
    another; within one, chunks merged by log time, then chunk offset, each chunk sorted by
    log time), without a Python object per message where a chunk holds same-size messages.
    Chunks are decompressed and checked by rosbags' own ``decompress``.

    Parameters
    ----------
    reader : rosbags.rosbag2.Reader
        An opened rosbags reader of one bag (a folder or a bare ``.mcap`` file).
    topic : str
        The topic.

    Returns
    -------
    tuple or None
        (bag times [ns], int64 (n,); data: a (n, size) uint8 table or a list of bytes), or
        None when the bag is not indexed mcap without per-message compression (then read it
        with rosbags).

    """
    inner = getattr(reader, 'storage', reader)  # a bag folder's files, or one bare file
    storages = getattr(inner, 'storages', None) or [inner]
    if getattr(reader, 'compression_mode', None) == 'message' or any(
            not isinstance(storage, McapReader) or not storage.chunks for storage in storages):
        return None
    times, parts = [], []
    for storage in storages:
        channel_ids = {conn.id for conn in storage.connections if conn.topic == topic}
        chunk_times, chunk_parts, offsets = [], [], []
        for chunk in storage.chunks:
            if not channel_ids & set(chunk.channel_count):
                continue
            stamps, data = _chunk_messages(_chunk_bytes(storage, chunk), channel_ids)
            order = np.argsort(stamps, kind='stable')
            chunk_times.append(stamps[order])
            chunk_parts.append(_rows(data, order))
            offsets.append(np.full(order.size, chunk.chunk_start_offset, dtype=np.int64))
        if not chunk_times:
            continue
        storage_times = np.concatenate(chunk_times)
        # rosbags merges a storage's chunks by (log time, chunk offset), stable.
        order = np.lexsort((np.concatenate(offsets), storage_times))
        times.append(storage_times[order])
        parts.append(_rows(_join(chunk_parts), order))
    if not times:
        return np.empty(0, dtype=np.int64), []
    return np.concatenate(times), _join(parts)


def _chunk_bytes(storage, chunk):
    """Return the decompressed, checked records of one chunk of a rosbags ``McapReader``."""
    storage.bio.seek(chunk.chunk_start_offset + 9 + 24)
    crc = int.from_bytes(storage.bio.read(4), 'little')
    storage.bio.seek(chunk.chunk_start_offset + 9 + 40 + len(chunk.compression))
    return decompress(storage.bio.read(chunk.compressed_size), chunk.compression,
                      chunk.uncompressed_size, crc)


def _rows(data, order):
    """Rows ``order`` of a table or a list of bytes."""
    if isinstance(data, np.ndarray):
        return data[order]
    return [data[i] for i in order.tolist()]


def _join(parts):
    """Concatenate tables of one width into a table, anything else into a list of bytes."""
    if all(isinstance(part, np.ndarray) for part in parts) and len(
            {part.shape[1] for part in parts}) == 1:
        return np.concatenate(parts)
    joined = []
    for part in parts:
        if isinstance(part, np.ndarray):
            joined.extend(row.tobytes() for row in part)
        else:
            joined.extend(bytes(item) for item in part)
    return joined
