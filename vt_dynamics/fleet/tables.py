"""
Result tables that analysis tools read directly: Parquet (``pyarrow``) or CSV.

A table is a list of rows (dicts with the same keys, numbers or strings). The file is written
atomically (a reader never sees half a table), so a crashed run leaves the previous table or
none. ``.parquet`` needs the ``[parquet]`` extra; ``.csv`` needs nothing.
"""

import csv
import io

from vt_dynamics.files import atomic_output, atomic_write

#: Table formats by file suffix.
FORMATS = ('.parquet', '.csv')


class TableError(ValueError):
    """A table that cannot be written or read as asked; the message names the cause."""


def parquet_available():
    """Return True when ``pyarrow`` (the ``[parquet]`` extra) is importable."""
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        return False
    return True


def default_table_path(stem):
    """Return ``stem.parquet`` when pyarrow is installed, ``stem.csv`` otherwise."""
    return f'{stem}.parquet' if parquet_available() else f'{stem}.csv'


def _suffix(path):
    text = str(path)
    for suffix in FORMATS:
        if text.endswith(suffix):
            return suffix
    raise TableError(f'{path}: a table must end in .parquet or .csv')


def _columns(rows):
    columns = []
    for row in rows:
        for key in row:
            if key not in columns:
                columns.append(key)
    return columns


def _pyarrow(path, hint=''):
    """Return pyarrow with its parquet module (the optional [parquet] extra), or TableError."""
    try:
        import pyarrow
        import pyarrow.parquet  # noqa: F401 - loads pyarrow.parquet as an attribute
    except ImportError as exc:
        raise TableError(f"{path}: Parquet needs pyarrow: pip install 'vt_dynamics[parquet]'"
                         + hint) from exc
    return pyarrow


def write_table(rows, path):
    """Write ``rows`` (list of dicts) to ``path`` (.parquet or .csv), atomically."""
    suffix = _suffix(path)
    columns = _columns(rows)
    if suffix == '.parquet':
        pyarrow = _pyarrow(path, ' (or write .csv)')
        table = pyarrow.table({name: [row.get(name) for row in rows] for name in columns})
        buffer = pyarrow.BufferOutputStream()
        pyarrow.parquet.write_table(table, buffer)
        atomic_write(path, buffer.getvalue().to_pybytes(), encoding=None)
        return
    with atomic_output(path, mode='w', encoding='utf-8') as stream:
        writer = csv.DictWriter(stream, fieldnames=columns, lineterminator='\n')
        writer.writeheader()
        for row in rows:
            # repr() keeps every float exactly (17 significant digits), so CSV round-trips.
            writer.writerow({key: repr(value) if isinstance(value, float) else value
                             for key, value in row.items()})


def _csv_value(text):
    """Return a CSV cell as int, float or str (empty: None), as :func:`write_table` wrote it."""
    if text == '':
        return None
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def read_table(path):
    """Read a table written by :func:`write_table` back as a list of dicts."""
    suffix = _suffix(path)
    if suffix == '.parquet':
        pyarrow = _pyarrow(path)
        return pyarrow.parquet.read_table(str(path)).to_pylist()
    with open(path, encoding='utf-8', newline='') as stream:
        return [{key: _csv_value(value) for key, value in row.items()}
                for row in csv.DictReader(io.StringIO(stream.read()))]
