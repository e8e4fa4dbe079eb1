"""
Property-based tests of the CDR decoders (:mod:`vt_dynamics.io.cdr`): bytes from outside.

Any bytes in -> a result of the documented shape or :class:`CdrError`, never another
exception; and whatever the encoders write decodes back to the same values.
"""

import math
import struct

from hypothesis import assume, given, strategies as st
import numpy as np
import pytest

from vt_dynamics.contract import NANOSECONDS_PER_SECOND
from vt_dynamics.io import cdr

#: Stamps the encoders can write: int32 seconds >= 0 (builtin_interfaces/Time), any ns.
STAMPS_NS = st.integers(0, (2 ** 31 - 1) * NANOSECONDS_PER_SECOND + NANOSECONDS_PER_SECOND - 1)
DOUBLES = st.floats(allow_nan=True, allow_infinity=True)
#: An encapsulation header (CDR big / little endian, or anything) then random bytes.
ENCAPSULATIONS = st.sampled_from([b'\x00\x00\x00\x00', b'\x00\x01\x00\x00']) | st.binary(
    min_size=0, max_size=4)
MESSAGES = st.builds(lambda head, body: head + body, ENCAPSULATIONS, st.binary(max_size=300))


def _same_double(a, b):
    return (math.isnan(a) and math.isnan(b)) or struct.pack('<d', a) == struct.pack('<d', b)


def _is_stamp(value):
    return type(value) is int


@given(MESSAGES)
def test_point_stamped_decoder_takes_any_bytes(data):
    try:
        stamp_ns, x, y, z = cdr.decode_point_stamped(data)
    except cdr.CdrError:
        return
    assert _is_stamp(stamp_ns)
    assert all(type(value) is float for value in (x, y, z))


@pytest.mark.parametrize('decode', [cdr.decode_wrench_force_z, cdr.decode_accel_linear_z])
@given(data=MESSAGES)
def test_wrench_and_accel_decoders_take_any_bytes(decode, data):
    try:
        stamp_ns, value = decode(data)
    except cdr.CdrError:
        return
    assert _is_stamp(stamp_ns) and type(value) is float


@pytest.mark.parametrize('decode, width', [(cdr.decode_force_batch, 4),
                                           (cdr.decode_acceleration_batch, 3)])
@given(data=MESSAGES)
def test_batch_decoders_take_any_bytes(decode, width, data):
    try:
        stamps, values = decode(data)
    except cdr.CdrError:
        return
    assert len(stamps) == len(values)
    assert all(_is_stamp(stamp) for stamp in stamps)
    assert all(len(row) == width and all(type(v) is float for v in row) for row in values)


def _batch_strategy(width):
    return st.integers(1, 6).flatmap(lambda n: st.tuples(
        st.lists(st.integers(0, 10 ** 6), min_size=n, max_size=n),
        st.lists(st.tuples(*[DOUBLES] * width), min_size=n, max_size=n),
        STAMPS_NS))


@pytest.mark.parametrize('encode, decode, width', [
    (cdr.encode_force_batch, cdr.decode_force_batch, 4),
    (cdr.encode_acceleration_batch, cdr.decode_acceleration_batch, 3)])
@given(data=st.data())
def test_batches_round_trip_and_any_cut_or_flip_is_handled(encode, decode, width, data):
    steps, rows, first = data.draw(_batch_strategy(width))
    stamps = [first + sum(steps[:k + 1]) - steps[0] for k in range(len(steps))]
    assume(stamps[-1] - first < 2 ** 31 * NANOSECONDS_PER_SECOND)
    message = encode(stamps, rows)
    got_stamps, got_rows = decode(message)
    assert got_stamps == stamps
    assert all(_same_double(a, b) for row, got in zip(rows, got_rows) for a, b in zip(row, got))
    # Truncated anywhere, or one byte changed: a valid result or CdrError, nothing else.
    cut = data.draw(st.integers(0, len(message) - 1))
    with pytest.raises(cdr.CdrError):
        decode(message[:cut])
    index = data.draw(st.integers(0, len(message) - 1))
    flipped = bytearray(message)
    flipped[index] ^= data.draw(st.integers(1, 255))
    try:
        decode(bytes(flipped))
    except cdr.CdrError:
        pass


@given(STAMPS_NS, DOUBLES, DOUBLES, DOUBLES, st.text(max_size=20))
def test_point_stamped_round_trip(stamp_ns, x, y, z, frame_id):
    message = cdr.encode_point_stamped(stamp_ns, x, y, z, frame_id=frame_id)
    got = cdr.decode_point_stamped(message)
    assert got[0] == stamp_ns
    assert all(_same_double(a, b) for a, b in zip((x, y, z), got[1:]))
    for cut in (len(message) - 1, 15, 3):
        with pytest.raises(cdr.CdrError):
            cdr.decode_point_stamped(message[:cut])


@pytest.mark.parametrize('template, decode', [
    (cdr.WrenchTemplate('axle_1'), cdr.decode_wrench_force_z),
    (cdr.AccelTemplate('carbody_centre'), cdr.decode_accel_linear_z)])
@given(stamp_ns=STAMPS_NS, value=DOUBLES)
def test_templates_round_trip(template, decode, stamp_ns, value):
    got_stamp, got_value = decode(template.encode(stamp_ns, value))
    assert got_stamp == stamp_ns and _same_double(got_value, value)


@pytest.mark.parametrize('encode, names, field, values_struct', [
    (cdr.encode_force_batch, cdr.BATCH_AXLE_NAMES, cdr.EFFORT, cdr._FOUR_DOUBLES),
    (cdr.encode_acceleration_batch, cdr.BATCH_CARBODY_NAMES, cdr.ACCELERATIONS,
     cdr._THREE_DOUBLES)])
@given(data=st.data())
def test_batch_layout_encoders_write_the_field_by_field_bytes(encode, names, field,
                                                              values_struct, data):
    # The precomputed layouts (one struct up to _STRUCT_MAX_POINTS points, a numpy record
    # array beyond) must give the reference encoder's bytes for lists and arrays alike, for
    # any frame id (it moves the points' alignment).
    n = data.draw(st.integers(1, 2 * cdr._STRUCT_MAX_POINTS + 3))
    steps = data.draw(st.lists(st.integers(0, 10 ** 10), min_size=n, max_size=n))
    first = data.draw(STAMPS_NS)
    stamps = [first + sum(steps[1:k + 1]) for k in range(n)]
    assume(stamps[-1] - first < 2 ** 31 * NANOSECONDS_PER_SECOND and stamps[-1] < 2 ** 63)
    rows = data.draw(st.lists(st.tuples(*[DOUBLES] * len(names)), min_size=n, max_size=n))
    frame_id = data.draw(st.text(max_size=12))
    expected = cdr._encode_trajectory_batch_generic(stamps, rows, names, field, values_struct,
                                                    frame_id)
    assert encode(stamps, rows, frame_id=frame_id) == expected
    assert encode(np.array(stamps, dtype=np.int64), np.array(rows, dtype=float),
                  frame_id=frame_id) == expected


def test_batch_encoders_refuse_a_stamp_span_beyond_int32_seconds_as_before():
    # time_from_start is int32 seconds: the numpy path must not wrap where struct raised.
    for n in (2, 3 * cdr._STRUCT_MAX_POINTS):
        stamps = np.zeros(n, dtype=np.int64)
        stamps[-1] = 2 ** 31 * NANOSECONDS_PER_SECOND
        with pytest.raises(struct.error):
            cdr.encode_force_batch(stamps, np.zeros((n, 4)))
