"""
Property-based tests of the bag readers (:mod:`vt_dynamics.io.bags`) on damaged files.

Garbage, truncated or bit-flipped storage files and metadata, as a bare file or a bag
folder: every read function returns a result of its documented shape or raises
:class:`BagError` (one line), never another exception.
"""

import itertools
import shutil

from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
import pytest

from vt_dynamics.io.bags import (bag_summary, bag_topics, BagError, BagWriter,
                                 iter_raw_messages, read_accelerations, read_forces,
                                 read_irregularity, write_forces, write_irregularity)

N_SAMPLES = 20
STORAGE_FILES = {'mcap': 'bag.mcap', 'sqlite3': 'bag.db3'}
#: Hypothesis examples write into the module's folder (function-scoped tmp_path is not reset
#: between examples).
SETTINGS = settings(suppress_health_check=[HealthCheck.function_scoped_fixture])
_counter = itertools.count()


class GoodBag(tuple):
    """(bag folder, its storage file's bytes, metadata.yaml text), with a short repr."""

    def __repr__(self):
        return f'GoodBag({str(self[0])!r})'


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    """Map storage -> GoodBag."""
    root = tmp_path_factory.mktemp('good')
    stamps_ns = 1_700_000_000_000_000_000 + 2_000_000 * np.arange(N_SAMPLES, dtype=np.int64)
    found = {}
    for storage, name in STORAGE_FILES.items():
        path = root / storage / 'bag'  # its storage file: bag.mcap / bag.db3
        path.parent.mkdir()
        with BagWriter(path, storage=storage) as bag:
            write_irregularity(bag, stamps_ns, 0.25 * np.arange(N_SAMPLES),
                               1e-3 * np.sin(np.arange(N_SAMPLES)))
            write_forces(bag, stamps_ns, np.ones((N_SAMPLES, 4)))
        found[storage] = GoodBag((path, (path / name).read_bytes(),
                                  (path / 'metadata.yaml').read_text(encoding='utf-8')))
    return found


@pytest.fixture(scope='module')
def scratch(tmp_path_factory):
    return tmp_path_factory.mktemp('damaged')


def _fresh(scratch):
    path = scratch / str(next(_counter))
    path.mkdir()
    return path


def _check_every_reader(path):
    """Call every read function on ``path``: a valid result or BagError."""
    results = []
    for read in (read_irregularity, read_forces, read_accelerations, bag_summary, bag_topics,
                 lambda p: list(iter_raw_messages(p))):
        try:
            results.append(read(path))
        except BagError as error:
            assert '\n' not in str(error), str(error)
            results.append(error)
    irregularity, forces = results[0], results[1]
    if not isinstance(irregularity, BagError):
        stamps, chainage, z = irregularity
        assert stamps.dtype == np.int64 and stamps.ndim == 1
        assert chainage.shape == z.shape == stamps.shape
        assert np.all(np.diff(stamps) >= 0)
    if not isinstance(forces, BagError):
        stamps, values = forces
        assert stamps.dtype == np.int64 and values.shape == (stamps.size, 4)
    summary = results[3]
    if not isinstance(summary, BagError):
        assert summary['message_count'] == sum(t['count'] for t in summary['topics'])
    return results


@SETTINGS
@given(data=st.binary(max_size=2000), storage=st.sampled_from(sorted(STORAGE_FILES)))
def test_garbage_storage_files_raise_bag_error(scratch, data, storage):
    path = _fresh(scratch) / STORAGE_FILES[storage]
    path.write_bytes(data)
    results = _check_every_reader(path)
    assert all(isinstance(result, BagError) for result in results[:3]), results


@SETTINGS
@given(storage=st.sampled_from(sorted(STORAGE_FILES)), cut=st.floats(0.0, 1.0),
       flips=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(1, 255)), max_size=3),
       folder=st.booleans())
def test_truncated_or_flipped_storage_files(bags, scratch, storage, cut, flips, folder):
    good, data, _ = bags[storage]
    damaged = bytearray(data[:int(cut * len(data))])
    for where, mask in flips:
        if damaged:
            damaged[min(int(where * len(damaged)), len(damaged) - 1)] ^= mask
    target = _fresh(scratch)
    if folder:
        shutil.copytree(good, target / 'bag')
        (target / 'bag' / STORAGE_FILES[storage]).write_bytes(bytes(damaged))
        _check_every_reader(target / 'bag')
    else:
        (target / STORAGE_FILES[storage]).write_bytes(bytes(damaged))
        _check_every_reader(target / STORAGE_FILES[storage])


@SETTINGS
@given(storage=st.sampled_from(sorted(STORAGE_FILES)), data=st.data())
def test_damaged_metadata(bags, scratch, storage, data):
    good, _, metadata = bags[storage]
    start = data.draw(st.integers(0, len(metadata)))
    end = data.draw(st.integers(start, len(metadata)))
    text = metadata[:start] + data.draw(st.text(max_size=40)) + metadata[end:]
    target = _fresh(scratch) / 'bag'
    shutil.copytree(good, target)
    (target / 'metadata.yaml').write_text(text, encoding='utf-8')
    _check_every_reader(target)
