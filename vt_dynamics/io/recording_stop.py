"""
A recording that cannot write any more (full disk): cut it back to its last good flush.

When a write of :class:`vt_dynamics.io.recording.RecordingWriter` fails (``ENOSPC`` and the
like), the storage file may end in a partial chunk that no reader gets past. The last flush
whose ``metadata.yaml`` reached the disk marks a state known to read: for mcap, the file up to
the provisional footer of that flush. :func:`cut_back_mcap` truncates the file there and writes
that footer again (truncating frees the space it needs), without going through the abandoned
buffered writer, whose pending bytes must never reach the file. sqlite3 rolls a failed
transaction back by itself; the database then holds the last committed flush.
"""

import contextlib
import os

from vt_dynamics.contract import NANOSECONDS_PER_SECOND

#: An mcap footer without a summary (opcode, length, summary start 0, summary offset start 0,
#: summary crc 0) and the closing magic: readers then scan the records.
MCAP_PROVISIONAL_FOOTER = b'\x02' + (20).to_bytes(8, 'little') + bytes(20) + b'\x89MCAP\x30\r\n'


class RecordingStopped(RuntimeError):
    """The recording stopped writing; the message says what, where and how much was kept."""


def discard_buffered(stream):
    """Close ``stream``'s file descriptor first, so that closing it flushes nothing."""
    with contextlib.suppress(OSError, ValueError):
        os.close(stream.fileno())
    with contextlib.suppress(OSError, ValueError):
        stream.close()


def cut_back_mcap(path, length):
    """
    Truncate the mcap file ``path`` to ``length`` bytes and end it with a provisional footer.

    Parameters
    ----------
    path : pathlib.Path
        The storage file of the recording.
    length : int
        Where the provisional footer of the last good flush began [bytes].

    """
    handle = os.open(path, os.O_WRONLY)
    try:
        os.ftruncate(handle, length)
        os.pwrite(handle, MCAP_PROVISIONAL_FOOTER, length)
        os.fsync(handle)
    finally:
        os.close(handle)


def stop_text(error, storage_path, counts, size_bytes, last_stamp_ns):
    """
    Return the one line that says why the recording stopped and what the bag holds.

    Parameters
    ----------
    error : OSError
        The failed write.
    storage_path : pathlib.Path
        The bag's storage file.
    counts : dict
        ``{topic: messages kept}``.
    size_bytes : int
        Size of the storage file as kept [bytes].
    last_stamp_ns : int
        Bag time of the last message kept [ns] (0 when none).

    """
    kept = sum(counts.values())
    try:
        stat = os.statvfs(storage_path.parent)
        free = f', {stat.f_bavail * stat.f_frsize} bytes free there'
    except OSError:
        free = ''
    reason = error.strerror or str(error)
    seconds = last_stamp_ns / NANOSECONDS_PER_SECOND
    until = f' up to bag time {seconds:.3f} s' if kept else ''
    return (f'{reason} writing {storage_path}{free}: stopped recording; the bag keeps '
            f'{kept} messages ({size_bytes} bytes){until}, as of its last flush, and reads')
