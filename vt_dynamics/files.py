"""
The one way the package writes a file: atomically, with the permissions the umask gives.

A file is written to a hidden temporary sibling and renamed over the target only once it is
complete, so a crash, a full disk or Ctrl-C never leaves a half-written file that looks
complete, and never destroys the previous good one. The temporary file is created mode 0600
(``tempfile.mkstemp``); before the rename it gets ``0666 & ~umask``, what a plain ``open()``
would have given, so outputs are readable by the group and others as the user chose.
"""

import contextlib
import os
import tempfile


def current_umask():
    """Return the process umask (reading it means setting it; it is set straight back)."""
    umask = os.umask(0o022)
    os.umask(umask)
    return umask


@contextlib.contextmanager
def atomic_output(path, mode='w', encoding='utf-8', durable=False):
    """
    Open a temporary sibling of ``path`` for writing; rename it over ``path`` on success.

    Parameters
    ----------
    path : str or os.PathLike
        Target file.
    mode : str
        ``'w'`` (text) or ``'wb'`` (bytes).
    encoding : str
        Text encoding (text mode only).
    durable : bool
        ``fsync`` the data before the rename (survives a power cut, costs a disk flush).

    Yields
    ------
    file object

    """
    if mode not in ('w', 'wb'):
        raise ValueError(f"mode = {mode!r} must be 'w' or 'wb'")
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    handle, temporary = tempfile.mkstemp(prefix=f'.{os.path.basename(path)}.',
                                         suffix='.partial', dir=directory)
    try:
        with os.fdopen(handle, mode, encoding=None if 'b' in mode else encoding) as stream:
            yield stream
            stream.flush()
            if durable:
                os.fsync(stream.fileno())
        os.chmod(temporary, 0o666 & ~current_umask())
        os.replace(temporary, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(temporary)
        raise


def atomic_write(path, data, encoding='utf-8', durable=False):
    """Write ``data`` (str or bytes) to ``path`` atomically (see :func:`atomic_output`)."""
    mode = 'wb' if isinstance(data, (bytes, bytearray, memoryview)) else 'w'
    with atomic_output(path, mode, encoding, durable) as stream:
        stream.write(data)
