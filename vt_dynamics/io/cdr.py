"""
The one CDR codec module: every message the project encodes or decodes (no ROS imports).

Decoding a ``raw=True`` subscription's bytes at fixed offsets costs a fraction of a typed
rclpy callback (which builds a Python message object per sample), and publishing a
pre-serialised template with the stamp and the force patched in place costs less than
serialising a ``WrenchStamped`` object (measured: doc/performance.md). Only the fields the
project's contract uses are read or written; the layout is the standard XCDR1 encoding that
ROS 2 writes (4-byte encapsulation header, then fields aligned to their size, relative to
the end of that header). Both byte orders are read; templates are little-endian, as rclpy
writes on x86.

PointStamped: header.stamp (int32 sec, uint32 nanosec), header.frame_id (uint32 length
incl. NUL, bytes), point (3 x float64, aligned to 8). WrenchStamped: the same header, then
force and torque (6 x float64). AccelStamped has the same layout (linear and angular, 6 x
float64): accel.linear.z sits where wrench.force.z does, so one encoder serves both:
:func:`encode_wrench_stamped_array` writes a whole series at once (the bag writer), and
:class:`WrenchTemplate` patches one message (the live node) in a buffer built by it,
:func:`encode_wrench_stamped` splits a series into one bytes object per message. The batched
force and acceleration messages (``trajectory_msgs/JointTrajectory``) are here too. Frame ids
are the contract's (:data:`vt_dynamics.contract.AXLE_FRAMES` and the others).
"""

import struct

import numpy as np

from vt_dynamics import contract
from vt_dynamics.contract import CARBODY_FRAMES, NANOSECONDS_PER_SECOND

_HEADER_SIZE = 4
#: Encapsulation identifiers (first two bytes): CDR big-endian, CDR little-endian.
_BIG, _LITTLE = b'\x00\x00', b'\x00\x01'
_STAMP = {_LITTLE: struct.Struct('<iII'), _BIG: struct.Struct('>iII')}
_VECTOR = {_LITTLE: struct.Struct('<ddd'), _BIG: struct.Struct('>ddd')}
_DOUBLE = {_LITTLE: struct.Struct('<d'), _BIG: struct.Struct('>d')}
_STAMP_LE = struct.Struct('<iI')


class CdrError(ValueError):
    """Bytes that are not a CDR message of the expected layout."""


def _header(data):
    """Return (byte order key, stamp [ns], offset of the first field after the header)."""
    kind = bytes(data[:2])
    stamp = _STAMP.get(kind)
    if stamp is None or len(data) < _HEADER_SIZE + 12:
        raise CdrError(f'not a CDR message (encapsulation {kind.hex()!r}, {len(data)} bytes)')
    sec, nanosec, name_length = stamp.unpack_from(data, _HEADER_SIZE)
    end = 12 + name_length
    aligned = (end + 7) & ~7
    return kind, sec * NANOSECONDS_PER_SECOND + nanosec, aligned


def decode_point_stamped(data):
    """
    Read a serialised ``geometry_msgs/PointStamped``.

    Returns
    -------
    tuple
        (stamp [ns] int, x [m], y [m], z [m]).

    Raises
    ------
    CdrError
        Too short or not CDR.

    """
    kind, stamp_ns, offset = _header(data)
    if len(data) < _HEADER_SIZE + offset + 24:
        raise CdrError(f'PointStamped too short ({len(data)} bytes)')
    x, y, z = _VECTOR[kind].unpack_from(data, _HEADER_SIZE + offset)
    return stamp_ns, x, y, z


def decode_point_stamped_many(messages):
    """
    Read many serialised ``geometry_msgs/PointStamped`` into arrays, vectorised when it can.

    Messages of one writer share their layout (the same frame id, hence length and offsets),
    so they are read as one numpy table at fixed offsets; otherwise each is read by
    :func:`decode_point_stamped`. Both give the same values.

    Parameters
    ----------
    messages : sequence of bytes or numpy.ndarray
        The serialised messages, or a (n, size) uint8 table of same-size ones.

    Returns
    -------
    stamps_ns : numpy.ndarray
        Header stamps [ns], int64, shape (n,).
    x_m, z_m : numpy.ndarray
        ``point.x`` and ``point.z`` [m], shape (n,).

    Raises
    ------
    CdrError
        A message too short or not CDR (the first such message).

    """
    count = len(messages)
    if count == 0:
        return np.empty(0, dtype=np.int64), np.empty(0), np.empty(0)
    if isinstance(messages, np.ndarray):
        table = messages
    elif all(len(message) == len(messages[0]) for message in messages):
        table = np.frombuffer(b''.join(messages), dtype=np.uint8).reshape(count, -1)
    else:
        table = None
    decoded = None if table is None else _point_table(table)
    if decoded is not None:
        return decoded
    rows = [decode_point_stamped(bytes(message)) for message in messages]
    return (np.array([row[0] for row in rows], dtype=np.int64),
            np.array([row[1] for row in rows], dtype=float),
            np.array([row[3] for row in rows], dtype=float))


def _point_table(table):
    """(stamps, x, z) of a table of little-endian PointStamped of one layout, or None."""
    first = table[0].tobytes()
    kind, _, offset = _header(first)
    head = _HEADER_SIZE + offset
    if kind != _LITTLE or table.shape[1] != head + 24:
        return None
    layout = table[0]
    # The same encapsulation and frame id (length and text) in every message.
    if not ((table[:, :4] == layout[:4]).all() and (table[:, 12:head] == layout[12:head]).all()):
        return None
    stamp = np.ascontiguousarray(table[:, 4:12]).view('<i4')
    seconds = stamp[:, 0].astype(np.int64)
    nanoseconds = stamp[:, 1].view('<u4').astype(np.int64)
    values = np.ascontiguousarray(table[:, head:]).view('<f8')
    return seconds * NANOSECONDS_PER_SECOND + nanoseconds, values[:, 0].copy(), values[:, 2].copy()


def decode_wrench_force_z(data):
    """
    Read stamp and ``wrench.force.z`` of a serialised ``geometry_msgs/WrenchStamped``.

    Returns
    -------
    tuple
        (stamp [ns] int, force z [N]).

    """
    kind, stamp_ns, offset = _header(data)
    if len(data) < _HEADER_SIZE + offset + 48:
        raise CdrError(f'WrenchStamped too short ({len(data)} bytes)')
    return stamp_ns, _DOUBLE[kind].unpack_from(data, _HEADER_SIZE + offset + 16)[0]


def wrench_stamped_layout(frame_id):
    """
    Return (message size, offset of ``wrench.force.z``) [bytes] of a WrenchStamped.

    The same for an AccelStamped (``accel.linear.z``). The frame id's length (with its NUL)
    follows the stamp; the six float64 start at the next multiple of 8 after the
    encapsulation header.
    """
    name_length = len(frame_id.encode('utf-8')) + 1
    floats_at = _HEADER_SIZE + ((12 + name_length + 7) & ~7)
    return floats_at + 48, floats_at + 16


def encode_wrench_stamped_array(stamps_ns, force_z_n, frame_id):
    """
    Serialise WrenchStamped messages (only ``force.z`` non-zero) to CDR, vectorised.

    One Python call for the whole series: a serialiser object per message costs
    microseconds each, which dominates long routes. The bytes are those of the rosbags
    serialiser (little-endian, zero padding; checked in the tests). An AccelStamped with only
    ``accel.linear.z`` non-zero has the same bytes (:func:`encode_accel_stamped_array`).

    Parameters
    ----------
    stamps_ns : array_like of int
        Header stamps [ns], shape (n,), >= 0.
    force_z_n : array_like of float
        ``wrench.force.z`` [N], shape (n,).
    frame_id : str
        ``header.frame_id``.

    Returns
    -------
    numpy.ndarray of uint8
        Shape (n, size): row i is message i (``size`` from :func:`wrench_stamped_layout`).

    """
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    count = stamps.shape[0]
    size, force_z_at = wrench_stamped_layout(frame_id)
    name = frame_id.encode('utf-8') + b'\x00'
    floats_at = force_z_at - 16
    # Typed fields at their offsets: every byte stored once, one strided store per field (a
    # (count, k) uint8 slice would loop over the k bytes of each row, about twice as slow).
    fields = np.empty((count, size), dtype=np.uint8).view(np.dtype({
        'names': ['encapsulation', 'sec', 'nanosec', 'frame', 'before_z', 'z', 'after_z'],
        'formats': ['V4', '<i4', '<u4', f'V{floats_at - 12}', 'V16', '<f8', 'V24'],
        'offsets': [0, 4, 8, 12, floats_at, force_z_at, force_z_at + 8],
        'itemsize': size}))[:, 0]
    fields['encapsulation'] = np.void(_LITTLE + b'\x00\x00')
    fields['sec'], fields['nanosec'] = np.divmod(stamps, NANOSECONDS_PER_SECOND)
    # The name's length (with its NUL), the name, then zero padding to the floats.
    fields['frame'] = np.void(struct.pack('<I', len(name)) + name
                              + bytes(floats_at - 16 - len(name)))
    fields['before_z'] = np.void(bytes(16))
    fields['z'] = force_z_n
    fields['after_z'] = np.void(bytes(24))
    return fields.view(np.uint8).reshape(count, size)


def encode_accel_stamped_array(stamps_ns, linear_z_mps2, frame_id):
    """
    Serialise AccelStamped messages (only ``accel.linear.z`` [m/s^2] non-zero), vectorised.

    ``geometry_msgs/Accel`` (linear, angular) has the layout of ``Wrench`` (force, torque):
    the bytes are those of :func:`encode_wrench_stamped_array` with linear.z for force.z.
    """
    return encode_wrench_stamped_array(stamps_ns, linear_z_mps2, frame_id)


def encode_wrench_stamped(stamps_ns, force_z_n, frame_id):
    """
    Serialise WrenchStamped messages (only force.z non-zero) to CDR, one bytes object each.

    The bytes of :func:`encode_wrench_stamped_array` (the one encoder), split per message
    for callers that take messages one at a time.

    Parameters
    ----------
    stamps_ns : numpy.ndarray
        Header stamps [ns], int64, shape (n,).
    force_z_n : numpy.ndarray
        wrench.force.z [N], shape (n,).
    frame_id : str
        header.frame_id.

    Returns
    -------
    list of bytes
        One serialised message per stamp.

    """
    buffer = encode_wrench_stamped_array(stamps_ns, force_z_n, frame_id)
    raw, size = buffer.tobytes(), buffer.shape[1]
    return [raw[i * size:(i + 1) * size] for i in range(buffer.shape[0])]


def encode_accel_stamped(stamps_ns, linear_z_mps2, frame_id):
    """
    Serialise AccelStamped messages (only accel.linear.z non-zero) to CDR, one bytes each.

    ``geometry_msgs/Accel`` (linear, angular) has the layout of ``Wrench`` (force, torque):
    the bytes are those of :func:`encode_wrench_stamped` with linear.z in place of force.z.
    """
    return encode_wrench_stamped(stamps_ns, linear_z_mps2, frame_id)


class WrenchTemplate:
    """
    A serialised ``WrenchStamped`` with a fixed ``frame_id``; stamp and force.z patched in.

    The buffer is one message of :func:`encode_wrench_stamped_array`, so the live node and
    the bags share the bytes; :meth:`encode` patches the two fields per message because a
    numpy call per message would cost more than the ``struct`` packing.

    Parameters
    ----------
    frame_id : str
        Header frame id (``axle_N``).

    """

    def __init__(self, frame_id):
        self._force_z_offset = wrench_stamped_layout(frame_id)[1]
        self.buffer = bytearray(encode_wrench_stamped_array([0], [0.0], frame_id).tobytes())

    def encode(self, stamp_ns, force_z_n):
        """Return the message bytes for this stamp [ns] and force [N] (a new bytes object)."""
        buffer = self.buffer
        _STAMP_LE.pack_into(buffer, _HEADER_SIZE, *divmod(stamp_ns, NANOSECONDS_PER_SECOND))
        _DOUBLE[_LITTLE].pack_into(buffer, self._force_z_offset, force_z_n)
        return bytes(buffer)


class AccelTemplate(WrenchTemplate):
    """
    A serialised ``AccelStamped`` with a fixed ``frame_id``; stamp and accel.linear.z patched in.

    ``geometry_msgs/Accel`` (linear, angular) has the layout of ``Wrench`` (force, torque), so
    ``encode(stamp_ns, a_z)`` writes linear.z [m/s^2] where the wrench template writes force.z.
    """


def decode_accel_linear_z(data):
    """
    Read stamp and ``accel.linear.z`` of a serialised ``geometry_msgs/AccelStamped``.

    Returns
    -------
    tuple
        (stamp [ns] int, linear z [m/s^2]).

    """
    return decode_wrench_force_z(data)


def encode_point_stamped(stamp_ns, x_m, y_m, z_m, frame_id=contract.TRACK_FRAME):
    """Return a serialised ``geometry_msgs/PointStamped`` (little-endian)."""
    name = frame_id.encode('utf-8') + b'\x00'
    body = bytearray(_STAMP_LE.pack(*divmod(int(stamp_ns), NANOSECONDS_PER_SECOND))
                     + struct.pack('<I', len(name)) + name)
    body.extend(bytes(-len(body) % 8))
    body.extend(_VECTOR[_LITTLE].pack(x_m, y_m, z_m))
    return _LITTLE + b'\x00\x00' + bytes(body)


#: Joint names of the batched force message, one per axle.
BATCH_AXLE_NAMES = contract.AXLE_FRAMES
_UINT32 = struct.Struct('<I')
_FOUR_DOUBLES = struct.Struct('<dddd')


def _align(buffer, size):
    buffer.extend(bytes(-(len(buffer) - _HEADER_SIZE) % size))


def _put_string(buffer, text):
    _align(buffer, 4)
    data = text.encode('utf-8') + b'\x00'
    buffer.extend(_UINT32.pack(len(data)))
    buffer.extend(data)


def _encode_trajectory_batch_generic(stamps_ns, rows, names, field, values_struct, frame_id):
    """Serialise a batch field by field (the reference layout; see _BatchLayout)."""
    first = int(stamps_ns[0])
    buffer = bytearray(_LITTLE + b'\x00\x00')
    buffer.extend(_STAMP_LE.pack(*divmod(first, NANOSECONDS_PER_SECOND)))
    _put_string(buffer, frame_id)
    _align(buffer, 4)
    buffer.extend(_UINT32.pack(len(names)))
    for name in names:
        _put_string(buffer, name)
    _align(buffer, 4)
    buffer.extend(_UINT32.pack(len(stamps_ns)))
    empty_before = bytes(4 * field)  # the sequences before the values: length 0 each
    empty_after = bytes(4 * (3 - field))  # and after them
    count = _UINT32.pack(len(names))
    pack = values_struct.pack
    for stamp_ns, row in zip(stamps_ns, rows):
        _align(buffer, 4)
        buffer.extend(empty_before)
        buffer.extend(count)
        _align(buffer, 8)
        buffer.extend(pack(*row))
        buffer.extend(empty_after)
        buffer.extend(_STAMP_LE.pack(*divmod(int(stamp_ns) - first, NANOSECONDS_PER_SECOND)))
    return bytes(buffer)


#: Up to this many points a batch is packed by one cached ``struct.Struct`` (the live node's
#: 3-4 steps per input sample: about 3 us against 15-35 us field by field); longer ones
#: through a numpy record array (about 12 us for 50 points, against 100 us).
_STRUCT_MAX_POINTS = 16


def _point_layout(start, field, width):
    """
    Offsets of a point's length, values and time_from_start, and its size [bytes].

    ``start`` is the point's offset relative to the end of the encapsulation header (CDR
    aligns relative to it); the values' sequence is aligned to 8, the rest to 4.
    """
    count = start + 4 * field
    values = count + 4
    values += -values % 8
    duration = values + 8 * width + 4 * (3 - field)
    return count - start, values - start, duration - start, duration + 8 - start


class _BatchLayout:
    """
    The constant bytes of a batch message and the fixed layout of its points.

    Only the header stamp, the point count, the values and the points' time_from_start
    change from one message to the next; everything else (frame id, joint names, empty
    sequences, padding) is laid out once. The first point may have other padding than the
    rest (the alignment to 8 depends on where it starts); from the second on every point has
    the same size and padding when that size is a multiple of 8 (``uniform``), which holds
    for the force and acceleration batches. The bytes equal the field-by-field encoder's.
    """

    def __init__(self, names, field, frame_id):
        width = len(names)
        buffer = bytearray(_LITTLE + b'\x00\x00' + bytes(8))
        _put_string(buffer, frame_id)
        _align(buffer, 4)
        buffer.extend(_UINT32.pack(width))
        for name in names:
            _put_string(buffer, name)
        _align(buffer, 4)
        #: The bytes between the header stamp and the point count.
        self.middle = bytes(buffer[_HEADER_SIZE + 8:])
        # Encapsulation (2 bytes, 2 option bytes 0), stamp, the constant part, point count.
        self._head = f'2s2xiI{len(self.middle)}sI'
        self.width = width
        start = len(buffer) - _HEADER_SIZE + 4  # the first point, after the point count
        count, values, duration, size = _point_layout(start, field, width)
        self._first = (f'{count}xI{values - count - 4}x{width}d'
                       f'{duration - values - 8 * width}x8x')  # its time_from_start is 0
        count, values, duration, rest_size = _point_layout(start + size, field, width)
        self.uniform = rest_size % 8 == 0
        self._rest = f'{count}xI{values - count - 4}x{width}d{duration - values - 8 * width}xiI'
        self._rest_dtype = np.dtype({
            'names': ['count', 'values', 'sec', 'nanosec'],
            'formats': ['<u4', ('<f8', (width,)), '<i4', '<u4'],
            'offsets': [count, values, duration, duration + 4], 'itemsize': rest_size})
        self._structs = {}

    def _struct(self, n_points):
        packer = self._structs.get(n_points)
        if packer is None:
            packer = self._structs[n_points] = struct.Struct(
                f'<{self._head}{self._first}{self._rest * (n_points - 1)}')
        return packer

    def encode(self, stamps_ns, rows):
        """Return the message of ``stamps_ns`` [ns] and ``rows`` (lists or arrays)."""
        n_points = len(stamps_ns)
        if n_points <= _STRUCT_MAX_POINTS:
            return self._encode_struct(_as_list(stamps_ns), _as_list(rows))
        return self._encode_array(stamps_ns, rows)

    def _encode_struct(self, stamps, rows):
        first = int(stamps[0])
        width = self.width
        values = [_LITTLE, *divmod(first, NANOSECONDS_PER_SECOND), self.middle, len(stamps),
                  width, *rows[0]]
        for stamp_ns, row in zip(stamps[1:], rows[1:]):
            values += (width, *row, *divmod(int(stamp_ns) - first, NANOSECONDS_PER_SECOND))
        return self._struct(len(stamps)).pack(*values)

    def _encode_array(self, stamps_ns, rows):
        stamps = np.asarray(stamps_ns)
        values = np.asarray(rows, dtype=np.float64)
        if stamps.dtype.kind not in 'iu' or values.shape != (stamps.size, self.width):
            return None
        first = int(stamps[0])
        sec, nanosec = np.divmod(stamps[1:].astype(np.int64) - first, NANOSECONDS_PER_SECOND)
        if sec.size and (sec.min() < -2**31 or sec.max() >= 2**31):
            return None  # the field-by-field encoder raises struct.error for these
        points = np.zeros(stamps.size - 1, self._rest_dtype)
        points['count'] = self.width
        points['values'] = values[1:]
        points['sec'] = sec
        points['nanosec'] = nanosec
        head = struct.pack(f'<{self._head}{self._first}', _LITTLE,
                           *divmod(first, NANOSECONDS_PER_SECOND), self.middle, stamps.size,
                           self.width, *values[0].tolist())
        return head + points.tobytes()


def _as_list(values):
    return values.tolist() if isinstance(values, np.ndarray) else values


#: Batch layouts by (joint names, field, frame id); a few frame ids are expected.
_LAYOUTS = {}
_MAX_LAYOUTS = 64


def _encode_trajectory_batch(stamps_ns, rows, names, field, values_struct, frame_id):
    """
    Serialise steps as a ``JointTrajectory``: one point per step, the values in one sequence.

    ``field`` is the point's sequence that holds the values (0 positions, 1 velocities,
    2 accelerations, 3 effort); the others are empty. ``header.stamp`` is the first step's
    stamp, each point's ``time_from_start`` the step's stamp minus it (exact integer ns).
    Stamps and rows may be lists or numpy arrays (no conversion needed).
    """
    key = (names, field, frame_id)
    layout = _LAYOUTS.get(key)
    if layout is None:
        layout = _BatchLayout(names, field, frame_id)
        if len(_LAYOUTS) < _MAX_LAYOUTS:
            _LAYOUTS[key] = layout
    if layout.uniform and len(stamps_ns):
        data = layout.encode(stamps_ns, rows)
        if data is not None:
            return data
    return _encode_trajectory_batch_generic(_as_list(stamps_ns), _as_list(rows), names, field,
                                            values_struct, frame_id)


def encode_force_batch(stamps_ns, forces_n, frame_id=contract.VEHICLE_FRAME):
    """
    Serialise consecutive force steps of the four axles as ``trajectory_msgs/JointTrajectory``.

    ``header.stamp`` = the first step's stamp; ``joint_names`` = ``axle_1`` .. ``axle_4``;
    one point per step with ``effort`` = Delta Q_1..4 [N] and ``time_from_start`` = the step's
    stamp minus the first (exact integer ns); positions, velocities, accelerations empty.

    Parameters
    ----------
    stamps_ns : sequence of int
        Step stamps [ns], shape (n,), n >= 1, non-decreasing.
    forces_n : sequence of sequence of float
        Delta Q per step and axle [N], shape (n, 4).
    frame_id : str
        Header frame id.

    Returns
    -------
    bytes

    """
    return _encode_trajectory_batch(stamps_ns, forces_n, BATCH_AXLE_NAMES, 3, _FOUR_DOUBLES,
                                    frame_id)


#: Joint names of the batched acceleration message: the carbody frames (contract).
BATCH_CARBODY_NAMES = CARBODY_FRAMES
_THREE_DOUBLES = struct.Struct('<ddd')


def encode_acceleration_batch(stamps_ns, accelerations_mps2,
                              frame_id=contract.CARBODY_FRAME):
    """
    Serialise consecutive acceleration steps of the carbody points as ``JointTrajectory``.

    As :func:`encode_force_batch`, with ``joint_names`` = :data:`BATCH_CARBODY_NAMES` and
    each point's ``accelerations`` = the vertical accelerations [m/s^2, positive up];
    positions, velocities and effort empty.

    Parameters
    ----------
    stamps_ns : sequence of int
        Step stamps [ns], shape (n,), n >= 1, non-decreasing.
    accelerations_mps2 : sequence of sequence of float
        Per step and point [m/s^2], shape (n, 3).
    frame_id : str
        Header frame id.

    Returns
    -------
    bytes

    """
    return _encode_trajectory_batch(stamps_ns, accelerations_mps2, BATCH_CARBODY_NAMES, 2,
                                    _THREE_DOUBLES, frame_id)


class _Reader:
    """Sequential CDR reader with alignment relative to the end of the encapsulation."""

    def __init__(self, data):
        kind = bytes(data[:2])
        if kind not in _STAMP:
            raise CdrError(f'not a CDR message (encapsulation {kind.hex()!r})')
        self.data = data
        self.order = '<' if kind == _LITTLE else '>'
        self.offset = _HEADER_SIZE

    def read(self, code, size, count=1):
        self.offset += -(self.offset - _HEADER_SIZE) % size
        end = self.offset + size * count
        if end > len(self.data):
            raise CdrError(f'message too short ({len(self.data)} bytes)')
        values = struct.unpack_from(f'{self.order}{count}{code}', self.data, self.offset)
        self.offset = end
        return values

    def string(self):
        (length,) = self.read('I', 4)
        end = self.offset + length
        if end > len(self.data):
            raise CdrError(f'message too short ({len(self.data)} bytes)')
        text = bytes(self.data[self.offset:end - 1]).decode('utf-8', 'replace')
        self.offset = end
        return text


#: Sequences of a trajectory_msgs/JointTrajectoryPoint, in order (then time_from_start).
POSITIONS, VELOCITIES, ACCELERATIONS, EFFORT = range(4)


def _decode_trajectory_batch(data, expected_names, field, field_name):
    """
    Read a batch (a JointTrajectory, one point per step) whose values are in one sequence.

    Returns (stamps [ns] list of int, values list of tuples, one per joint name); raises
    :class:`CdrError` for other joint names or a ``field`` sequence of another length.
    """
    reader = _Reader(data)
    sec, nanosec = reader.read('i', 4)[0], reader.read('I', 4)[0]
    first = sec * NANOSECONDS_PER_SECOND + nanosec
    reader.string()
    (n_names,) = reader.read('I', 4)
    names = tuple(reader.string() for _ in range(n_names))
    if names != expected_names:
        raise CdrError(f'joint names {names!r}, expected {expected_names!r}')
    count = len(expected_names)
    (n_points,) = reader.read('I', 4)
    stamps, values = [], []
    for _ in range(n_points):
        for sequence in range(EFFORT + 1):
            (length,) = reader.read('I', 4)
            if sequence == field:
                if length != count:
                    raise CdrError(f'{field_name} of {length} values, expected {count}')
                values.append(reader.read('d', 8, count))
            elif length:
                reader.read('d', 8, length)
        offset_sec, offset_nanosec = reader.read('i', 4)[0], reader.read('I', 4)[0]
        stamps.append(first + offset_sec * NANOSECONDS_PER_SECOND + offset_nanosec)
    return stamps, values


def decode_force_batch(data):
    """
    Read a batched force message (:func:`encode_force_batch`).

    Returns
    -------
    tuple
        (stamps [ns] list of int, forces [N] list of 4-tuples in ``axle_1..4`` order).

    Raises
    ------
    CdrError
        Not CDR, too short, or joint names other than ``axle_1`` .. ``axle_4``.

    """
    return _decode_trajectory_batch(data, BATCH_AXLE_NAMES, EFFORT, 'effort')


def decode_acceleration_batch(data):
    """
    Read a batched acceleration message (:func:`encode_acceleration_batch`).

    Returns
    -------
    tuple
        (stamps [ns] list of int, accelerations [m/s^2] list of 3-tuples in
        :data:`BATCH_CARBODY_NAMES` order).

    Raises
    ------
    CdrError
        Not CDR, too short, other joint names or not three accelerations per point.

    """
    return _decode_trajectory_batch(data, BATCH_CARBODY_NAMES, ACCELERATIONS,
                                    'accelerations')
