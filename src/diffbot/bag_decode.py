"""Fast reading of the bag contract's messages, below rosbags' generic deserialiser.

``rosbags`` reads a message by walking its record header field by field and deserialises it
into Python objects; at the rates of the contract (IMU 250 Hz, encoders 100 Hz, commands 20 Hz)
that costs more than the estimators. Yet every message of the contract is fixed-layout once its
variable strings are skipped:

  sensor_msgs/Imu         Header, then 37 float64 (orientation, covariances, rates, accelerations)
  sensor_msgs/JointState  Header, names [left_wheel_joint, right_wheel_joint], 2 positions, then
                          velocities and efforts of any length
  geometry_msgs/Twist     6 float64 (48 bytes)
  nav_msgs/Odometry       Header, child_frame_id, then 85 float64 (pose, twist, covariances)

(Header: uint32 seq, int32 sec, uint32 nsec, frame_id string; a string is a uint32 length and
its bytes.) So the bag's index gives each wanted message's chunk and offset; each chunk is
decompressed once; the record headers of all its wanted messages are checked at once; and the
payloads of all messages of one topic in the chunk are gathered into one numpy array and
decoded together. Whatever does not fit the expected layout (another record-header layout,
joint names in another order or more joints, a length that does not add up, a topic type not
listed above) goes message by message to the generic path, so the result equals rosbags'
deserialiser followed by ``diffbot.bagio``'s decoders, field for field.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Callable, Iterator

import numpy as np
from rosbags.rosbag1.reader import Header, Reader, ReaderError, RecordType, read_uint32

from diffbot.bagio import (LEFT_WHEEL_JOINT, MSG_IMU, MSG_JOINT_STATE, MSG_ODOMETRY, MSG_TWIST,
                           RIGHT_WHEEL_JOINT, BagItem, yaw_from_quaternion)
from diffbot.types import BodyTwist, GroundTruth, ImuSample, Pose2D, WheelAngles

OP_MSG_DATA, OP_CONNECTION = 2, 7

#: JointState's name array as the contract writes it: count 2, then two length-prefixed strings.
_WHEEL_NAMES = b''.join([struct.pack('<I', 2)] + [struct.pack('<I', len(n)) + n.encode()
                                                   for n in (LEFT_WHEEL_JOINT, RIGHT_WHEEL_JOINT)])

#: Generic path for one message: (connection, bag_time, raw bytes) -> BagItems.
Generic = Callable[[object, float, bytes], list]


# --------------------------------------------------------------------------- byte gathering
def _take(arr: np.ndarray, starts: np.ndarray, width: int) -> np.ndarray:
    """(k, width) bytes of ``arr`` from each of ``starts`` (>= 0), gathered as rows of a sliding
    window over ``arr``. Starts too close to the end are moved back: the callers check each
    message's bounds and drop the rows that do not fit."""
    if width > len(arr):
        return np.zeros((len(starts), width), np.uint8)
    windows = np.lib.stride_tricks.sliding_window_view(arr, width)
    return windows[np.minimum(starts, len(arr) - width)]


def _ascii(arr: np.ndarray, starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Whether each string's bytes are ASCII (so rosbags' UTF-8 decoding cannot fail on them)."""
    ok = np.zeros(len(starts), bool)
    for n in np.unique(lengths).tolist():
        sel = np.flatnonzero(lengths == n)
        ok[sel] = np.all(_take(arr, starts[sel], n) < 128, axis=1) if n else True
    return ok


def _u32(arr: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Little-endian uint32 at each of ``starts``, as int64."""
    return _take(arr, starts, 4).view('<u4')[:, 0].astype(np.int64)


def _fields(header: bytes) -> dict:
    """A record header's fields, name -> value bytes (bag format 2.0)."""
    out, i = {}, 0
    while i < len(header):
        (n,) = struct.unpack_from('<I', header, i)
        name, _, value = header[i + 4:i + 4 + n].partition(b'=')
        out[name.decode('ascii', 'replace')] = value
        i += 4 + n
    return out


# --------------------------------------------------------------------------- records in a chunk
def _record_data(buf: bytes, offset: int, time_ns: int) -> bytes:
    """The data of the message record at ``offset``, checked as rosbags checks it (slow path)."""
    pos = offset
    while True:
        (hl,) = struct.unpack_from('<I', buf, pos)
        header = _fields(buf[pos + 4:pos + 4 + hl])
        (dl,) = struct.unpack_from('<I', buf, pos + 4 + hl)
        start = pos + 8 + hl
        if header.get('op') != bytes([OP_CONNECTION]):
            break
        pos = start + dl
    if header.get('op') != bytes([OP_MSG_DATA]) or start + dl > len(buf) or len(header.get('time', b'')) != 8:
        raise ValueError('expected to find message data')
    sec, nsec = struct.unpack('<II', header['time'])
    if sec * 10 ** 9 + nsec != time_ns:
        raise ValueError('message time differs from the index')
    return buf[start:start + dl]


def _message_spans(arr: np.ndarray, offsets: np.ndarray, conn_ids: np.ndarray, times: np.ndarray):
    """Data start and length of each message record, checked for all of them at once.

    Returns (start, length, ok): ok is False where a record does not have the first record's
    header layout (op, conn, time fields) or disagrees with the index; those take the slow path.
    """
    hl = _u32(arr, offsets)
    ok = (offsets + 8 <= len(arr)) & (hl == hl[0])
    if not ok[0] or offsets[0] + 8 + hl[0] > len(arr):
        return np.zeros_like(offsets), np.zeros_like(offsets), np.zeros(len(offsets), bool)
    first = bytes(arr[offsets[0] + 4:offsets[0] + 4 + hl[0]])
    try:
        fields = _fields(first)
    except struct.error:
        fields = {}
    if set(fields) != {'op', 'conn', 'time'} or fields['op'] != bytes([OP_MSG_DATA]):
        return np.zeros_like(offsets), np.zeros_like(offsets), np.zeros(len(offsets), bool)
    n0 = int(hl[0])
    heads = _take(arr, np.where(ok, offsets, offsets[0]) + 4, n0)
    value_at = {}
    i = 0
    while i < n0:                          # where each field's value lies in the header
        (n,) = struct.unpack_from('<I', first, i)
        name = first[i + 4:i + 4 + n].split(b'=', 1)[0].decode()
        value_at[name] = i + 4 + len(name) + 1
        i += 4 + n
    layout = np.ones(n0, bool)             # bytes that must equal the first record's
    layout[value_at['conn']:value_at['conn'] + 4] = False
    layout[value_at['time']:value_at['time'] + 8] = False
    ok &= np.all(heads[:, layout] == heads[0, layout], axis=1)
    conn = heads[:, value_at['conn']:value_at['conn'] + 4].copy().view('<u4')[:, 0]
    sec_nsec = heads[:, value_at['time']:value_at['time'] + 8].copy().view('<u4')
    ok &= conn == conn_ids
    ok &= sec_nsec[:, 0].astype(np.int64) * 10 ** 9 + sec_nsec[:, 1] == times
    start = offsets + 8 + n0
    length = _u32(arr, offsets + 4 + n0)
    ok &= start + length <= len(arr)
    return start, length, ok


# --------------------------------------------------------------------------- payloads
def _header(arr: np.ndarray, start: np.ndarray, end: np.ndarray):
    """std_msgs/Header at each start: stamp (s, float), where the message body begins, and
    whether the header fits before ``end`` with an ASCII frame_id."""
    head = _take(arr, start, 16)
    sec = head[:, 4:8].copy().view('<i4')[:, 0]
    nsec = head[:, 8:12].copy().view('<u4')[:, 0]
    frame_len = head[:, 12:16].copy().view('<u4')[:, 0].astype(np.int64)
    body = start + 16 + frame_len
    fits = body <= end
    fits &= _ascii(arr, start + 16, np.where(fits, frame_len, 0))
    return sec.astype(float) + nsec.astype(float) * 1e-9, body, fits


def _floats(arr: np.ndarray, starts: np.ndarray, count: int) -> np.ndarray:
    """(k, count) float64 at each of ``starts``."""
    return _take(arr, starts, 8 * count).view('<f8')


def _cov3_mask(cov: np.ndarray) -> np.ndarray:
    """Which (k, 9) covariances bagio's _cov3 keeps (not marked -1, not all zero)."""
    return (cov[:, 0] != -1.0) & np.any(cov != 0.0, axis=1)


def _imu_floats(arr, start, length):
    """Each sensor_msgs/Imu's stamp (s), whether it has the layout, and its 37 float64."""
    stamp, body, fits = _header(arr, start, start + length)
    fits &= body + 8 * 37 == start + length
    return stamp, fits, _floats(arr, body, 37)


def decode_imu_batch(arr, start, length) -> list:
    """ImuSamples (or None where the layout does not fit), as bagio.decode_imu makes them."""
    stamp, fits, f = _imu_floats(arr, start, length)
    orientation, o_cov = f[:, 0:4], f[:, 4:13]
    rate, r_cov, accel = f[:, 13:16], f[:, 16:25].reshape(-1, 3, 3), f[:, 25:28]
    has_orientation = (o_cov[:, 0] != -1.0) & np.any(orientation != 0.0, axis=1)
    keep_r_cov = _cov3_mask(f[:, 16:25])
    keep_o_cov = _cov3_mask(o_cov)
    o_cov = o_cov.reshape(-1, 3, 3)
    out = []
    for ok, t, w, w_cov, keep_w_cov, o, c, has_o, keep_c, a in zip(
            fits.tolist(), stamp.tolist(), rate, r_cov, keep_r_cov.tolist(), orientation, o_cov,
            has_orientation.tolist(), keep_o_cov.tolist(), accel):
        out.append(ImuSample(t, w, w_cov if keep_w_cov else None, o if has_o else None,
                             c if has_o and keep_c else None, a) if ok else None)
    return out


def _wheel_positions(arr, start, length):
    """Each sensor_msgs/JointState's stamp (s), whether it is in the contract's layout (exactly
    the two wheel names, in its order), and its (left, right) positions, rad."""
    end = start + length
    stamp, body, fits = _header(arr, start, end)
    names = np.frombuffer(_WHEEL_NAMES, np.uint8)
    pos_at = body + len(names)
    fits &= (pos_at + 28 <= end) & np.all(_take(arr, body, len(names)) == names, axis=1)
    fits &= _u32(arr, pos_at) == 2
    positions = _floats(arr, pos_at + 4, 2)
    vel_at = pos_at + 20                   # velocities and efforts: any length, but they must add up
    eff_at = vel_at + 4 + 8 * _u32(arr, vel_at)
    fits &= eff_at + 4 <= end
    fits &= eff_at + 4 + 8 * _u32(arr, eff_at) == end
    return stamp, fits, positions


def decode_joint_state_batch(arr, start, length) -> list:
    """WheelAngles (or None where the names are not exactly the contract's two, in its order)."""
    stamp, fits, positions = _wheel_positions(arr, start, length)
    return [WheelAngles(t, left, right) if ok else None
            for ok, t, (left, right) in zip(fits.tolist(), stamp.tolist(), positions.tolist())]


def decode_twist_batch(arr, start, length, bag_time) -> list:
    """BodyTwists stamped by bag time, as bagio.decode_twist."""
    fits = length == 48
    f = _floats(arr, start, 6)
    return [BodyTwist(t, v, w) if ok else None
            for ok, t, v, w in zip(fits.tolist(), bag_time.tolist(), f[:, 0].tolist(), f[:, 5].tolist())]


def _odometry(arr, start, length):
    end = start + length
    stamp, body, fits = _header(arr, start, end)
    child_len = _u32(arr, body)
    at = body + 4 + child_len
    fits &= at + 8 * 85 == end
    fits &= _ascii(arr, body + 4, np.where(fits, child_len, 0))
    return stamp, fits, _floats(arr, at, 85)


def decode_truth_batch(arr, start, length) -> list:
    """GroundTruths, as bagio.decode_ground_truth."""
    stamp, fits, f = _odometry(arr, start, length)
    out = []
    for ok, t, (px, py, _, qx, qy, qz, qw), v, w in zip(fits.tolist(), stamp.tolist(), f[:, 0:7].tolist(),
                                                       f[:, 43].tolist(), f[:, 48].tolist()):
        out.append(GroundTruth(t, Pose2D(px, py, yaw_from_quaternion(qx, qy, qz, qw)), v=v, omega=w)
                   if ok else None)
    return out


def decode_odometry_batch(arr, start, length) -> list:
    """Odometry twists with their (v, omega) covariance, as bagio.decode_odometry_twist."""
    stamp, fits, f = _odometry(arr, start, length)
    c = f[:, 49:85]
    cov = np.stack([c[:, [0, 5]], c[:, [30, 35]]], axis=1)      # entries (x,x) (x,yaw) / (yaw,x) (yaw,yaw)
    return [BodyTwist(t, v, w, cov[i]) if ok else None
            for i, (ok, t, v, w) in enumerate(zip(fits.tolist(), stamp.tolist(), f[:, 43].tolist(),
                                                  f[:, 48].tolist()))]


# --------------------------------------------------------------------------- tables
#: The columns of each kind's table (``read_blocks``); units as the core types'.
#: imu: the angular velocity in imu_link (rad/s) and its covariance row by row, all NaN where
#: the message gives none (bagio's _cov3). truth: the pose in odom (m, m, rad). mount: the
#: base_link -> imu frame rotation (x, y, z, w).
TABLE_COLUMNS = {
    'wheels': ('stamp', 'left', 'right'),
    'imu': ('stamp', 'wx', 'wy', 'wz') + tuple(f'cov{i}' for i in range(9)),
    'cmd_vel': ('stamp', 'v', 'omega'),
    'truth': ('stamp', 'x', 'y', 'theta'),
    'mount': ('qx', 'qy', 'qz', 'qw'),
}


def _imu_table(arr, start, length, bag_time):
    stamp, fits, f = _imu_floats(arr, start, length)
    cov = np.where(_cov3_mask(f[:, 16:25])[:, None], f[:, 16:25], np.nan)
    return fits, np.column_stack([stamp, f[:, 13:16], cov])


def _wheels_table(arr, start, length, bag_time):
    stamp, fits, positions = _wheel_positions(arr, start, length)
    return fits, np.column_stack([stamp, positions])


def _twist_table(arr, start, length, bag_time):
    f = _floats(arr, start, 6)
    return length == 48, np.column_stack([bag_time, f[:, 0], f[:, 5]])


def _truth_table(arr, start, length, bag_time):
    stamp, fits, f = _odometry(arr, start, length)
    yaw = [yaw_from_quaternion(*q) for q in f[:, 3:7].tolist()]
    return fits, np.column_stack([stamp, f[:, 0], f[:, 1], np.array(yaw, dtype=float).reshape(-1)])


#: kind -> (message type it needs, table decoder (arr, start, length, bag_time) -> (fits, table)).
TABLE_DECODERS = {
    'wheels': (MSG_JOINT_STATE, _wheels_table),
    'imu': (MSG_IMU, _imu_table),
    'cmd_vel': (MSG_TWIST, _twist_table),
    'truth': (MSG_ODOMETRY, _truth_table),
}


@dataclass
class TableBlock:
    """A run of messages of one chunk as tables. kinds: (n,) each message's kind (a BagItem kind),
    in bag order; bag_time: (n,) s; tables: kind -> its messages' rows in order (TABLE_COLUMNS)."""
    kinds: np.ndarray
    bag_time: np.ndarray
    tables: dict


# --------------------------------------------------------------------------- one message
#: sensor_msgs/Imu's float64 after its header, in message order: orientation (x, y, z, w), its
#: covariance (9), angular velocity (x, y, z), its covariance (9), linear acceleration (x, y, z),
#: its covariance (9).
IMU_FLOATS = 37
_IMU_BODY = struct.Struct(f'<{IMU_FLOATS}d')
_HEADER = struct.Struct('<3I')             # seq, stamp sec, stamp nsec; then frame_id's length
_U32 = struct.Struct('<I')
_TWO = struct.Struct('<2d')


def _one_header(buf: bytes) -> tuple[float, str, int]:
    """One message's std_msgs/Header: stamp (s), frame_id, where the body begins. struct.error
    or UnicodeDecodeError where the bytes do not hold one."""
    _, sec, nsec = _HEADER.unpack_from(buf, 0)
    if nsec >= 10 ** 9:                    # genpy would carry it into the seconds first
        raise struct.error('stamp nsec out of range')
    (n,) = _U32.unpack_from(buf, 12)
    body = 16 + n
    if body > len(buf):
        raise struct.error('frame_id runs past the message')
    return sec + nsec * 1e-9, buf[16:body].decode('utf-8'), body


def header_stamp(buf: bytes) -> float:
    """The stamp (s) of one serialised message that starts with a std_msgs/Header; NaN where the
    bytes are too short to hold one (the message's own decoding says what is wrong with it)."""
    if len(buf) < _HEADER.size:
        return math.nan
    _, sec, nsec = _HEADER.unpack_from(buf, 0)
    return sec + nsec * 1e-9


def imu_fields(buf: bytes):
    """One sensor_msgs/Imu's serialised bytes -> (stamp s, frame_id, its IMU_FLOATS float64 in
    message order), or None where the bytes do not have exactly that layout."""
    try:
        stamp, frame_id, body = _one_header(buf)
    except (struct.error, UnicodeDecodeError):
        return None
    if body + _IMU_BODY.size != len(buf):
        return None
    return stamp, frame_id, _IMU_BODY.unpack_from(buf, body)


#: nav_msgs/Odometry's float64 after its child_frame_id, in message order: pose position (x, y,
#: z), orientation (x, y, z, w), its covariance (36), twist linear (x, y, z), angular (x, y, z),
#: its covariance (36).
ODOMETRY_FLOATS = 85
_ODOMETRY_BODY = struct.Struct(f'<{ODOMETRY_FLOATS}d')


def odometry_fields(buf: bytes):
    """One nav_msgs/Odometry's serialised bytes -> (stamp s, frame_id, child_frame_id, its
    ODOMETRY_FLOATS float64 in message order), or None where the bytes do not have that layout."""
    try:
        stamp, frame_id, body = _one_header(buf)
        (n,) = _U32.unpack_from(buf, body)
        at = body + 4 + n
        child_frame_id = buf[body + 4:at].decode('utf-8')
    except (struct.error, UnicodeDecodeError):
        return None
    if at + _ODOMETRY_BODY.size != len(buf):
        return None
    return stamp, frame_id, child_frame_id, _ODOMETRY_BODY.unpack_from(buf, at)


def joint_state_wheels(buf: bytes):
    """One sensor_msgs/JointState's serialised bytes -> WheelAngles, or None where they are not
    in the contract's layout (the two wheel names in its order, two positions, velocities and
    efforts of any length adding up to the end)."""
    try:
        stamp, _, body = _one_header(buf)
        pos_at = body + len(_WHEEL_NAMES)
        if buf[body:pos_at] != _WHEEL_NAMES or _U32.unpack_from(buf, pos_at)[0] != 2:
            return None
        left, right = _TWO.unpack_from(buf, pos_at + 4)
        vel_at = pos_at + 20
        eff_at = vel_at + 4 + 8 * _U32.unpack_from(buf, vel_at)[0]
        end = eff_at + 4 + 8 * _U32.unpack_from(buf, eff_at)[0]
    except (struct.error, UnicodeDecodeError):
        return None
    return WheelAngles(stamp, left, right) if end == len(buf) else None


#: kind -> (message type it needs, batch decoder); decoders take (arr, start, length, bag_time).
DECODERS = {
    'imu': (MSG_IMU, lambda a, s, n, t: decode_imu_batch(a, s, n)),
    'wheels': (MSG_JOINT_STATE, lambda a, s, n, t: decode_joint_state_batch(a, s, n)),
    'cmd_vel': (MSG_TWIST, decode_twist_batch),
    'truth': (MSG_ODOMETRY, lambda a, s, n, t: decode_truth_batch(a, s, n)),
    'odometry': (MSG_ODOMETRY, lambda a, s, n, t: decode_odometry_batch(a, s, n)),
}


# --------------------------------------------------------------------------- reading a bag
class ArrayIndexReader(Reader):
    """rosbags' Reader keeping each chunk's index records as arrays rather than one ``IndexData``
    object per message, whose making is most of the cost of opening a bag (about 1.5 us a
    message). ``index_arrays``: conn id -> [(chunk position, (k, 3) uint32 array of stamp sec,
    stamp nsec, offset in the chunk)]. ``indexes`` stays empty; the connections' msgcount is
    counted from the arrays."""

    def open(self) -> None:
        self.index_arrays: dict = {}
        super().open()
        counts = {cid: sum(len(a) for _, a in parts) for cid, parts in self.index_arrays.items()}
        self.connections = [c._replace(msgcount=counts.get(c.id, 0)) for c in self.connections]

    def read_index_data(self, pos: int, indexes) -> None:
        header = Header.read(self.bio, RecordType.IDXDATA)
        if header.get_uint32('ver') != 1:
            raise ReaderError(f'IDXDATA version {header.get_uint32("ver")} is not supported.')
        conn, count = header.get_uint32('conn'), header.get_uint32('count')
        size = read_uint32(self.bio)
        data = self.bio.read(size)
        if size != 12 * count or len(data) != size:
            raise ReaderError('index data does not add up')
        self.index_arrays.setdefault(conn, []).append((pos, np.frombuffer(data, '<u4').reshape(-1, 3)))


def _index(reader, connections) -> tuple[np.ndarray, ...]:
    """(time ns, connection position, chunk position, offset) of every wanted message, in the
    order rosbags' Reader.messages yields them: by time, ties by the order of ``connections``,
    then by chunk and offset (rosbags' order of one connection's index entries)."""
    parts = []
    for rank, conn in enumerate(connections):
        for pos, a in reader.index_arrays.get(conn.id, []):
            time_ns = a[:, 0].astype(np.int64) * 10 ** 9 + a[:, 1]
            parts.append(np.column_stack([time_ns, np.full(len(a), rank), np.full(len(a), pos), a[:, 2].astype(np.int64)]))
    table = np.concatenate(parts) if parts else np.zeros((0, 4), np.int64)
    order = np.lexsort((table[:, 3], table[:, 2], table[:, 1], table[:, 0]))
    return tuple(table[order].T)


class _Chunks:
    """Decompressed chunks, the last few kept (messages of one chunk are usually consecutive)."""

    def __init__(self, path, reader, keep: int = 3):
        self._file = open(path, 'rb')
        self._chunks = reader.chunks
        self._cache: dict = {}
        self._keep = keep

    def get(self, pos: int) -> bytes:
        if pos not in self._cache:
            chunk = self._chunks[pos]
            self._file.seek(chunk.datapos)
            raw = self._file.read(chunk.datasize)
            if len(raw) < chunk.datasize:
                raise ValueError(f'chunk at {pos} is cut off')
            try:
                data = chunk.decompressor(raw)
            except Exception as exc:
                raise ValueError(f'chunk at {pos} cannot be decompressed ({type(exc).__name__})') from None
            if len(self._cache) >= self._keep:
                self._cache.pop(next(iter(self._cache)))
            self._cache[pos] = data
        return self._cache[pos]

    def close(self) -> None:
        self._file.close()


def read_items(path, reader, connections, kinds: dict, generic: Generic,
               as_tables: bool = False) -> Iterator[BagItem]:
    """BagItems of ``connections`` (rosbags Connections of an open Reader) in bag order.

    kinds: connection id -> BagItem kind. generic(conn, bag_time, raw) decodes one message the
    slow way (used for anything the batch decoders do not take). Raises ValueError where the bag
    is damaged; the items before that have been yielded. as_tables: see ``read_blocks``.
    """
    times, ranks, chunk_pos, offsets = _index(reader, connections)
    if not len(times):
        return
    chunks = _Chunks(path, reader)
    try:
        bounds = np.flatnonzero(np.diff(chunk_pos)) + 1
        for lo, hi in zip(np.r_[0, bounds].tolist(), np.r_[bounds, len(times)].tolist()):
            run = chunks.get(int(chunk_pos[lo])), connections, kinds
            block = _chunk_tables(*run, times[lo:hi], ranks[lo:hi], offsets[lo:hi]) if as_tables else None
            if block is None:
                yield from _chunk_items(*run, generic, times[lo:hi], ranks[lo:hi], offsets[lo:hi])
            else:
                yield block
    finally:
        chunks.close()


def read_blocks(path, reader, connections, kinds: dict, generic: Generic) -> Iterator:
    """As ``read_items``, but each run of messages of one chunk that the table decoders take
    whole comes as one TableBlock; the others come as BagItems, as ``read_items`` gives them."""
    return read_items(path, reader, connections, kinds, generic, as_tables=True)


def _chunk_tables(buf: bytes, connections, kinds, times, ranks, offsets):
    """The TableBlock of one run of messages in one chunk, or None unless every message in it has
    its table's layout (the run then goes message by message)."""
    arr = np.frombuffer(buf, np.uint8)
    conn_ids = np.array([c.id for c in connections], np.int64)[ranks]
    start, length, ok = _message_spans(arr, offsets, conn_ids, times)
    if not ok.all():
        return None
    bag_time = times * 1e-9
    kind_of = np.array([kinds[c.id] for c in connections], dtype=object)
    tables = {}
    for kind in set(kind_of.tolist()):
        decoder = TABLE_DECODERS.get(kind)
        of_kind = np.flatnonzero(kind_of == kind)
        if decoder is None or any(connections[r].msgtype != decoder[0] for r in of_kind.tolist()):
            return None
        sel = np.flatnonzero(np.isin(ranks, of_kind))
        if len(sel):
            fits, table = decoder[1](arr, start[sel], length[sel], bag_time[sel])
            if not fits.all():
                return None
            tables[kind] = table
    return TableBlock(kind_of[ranks], bag_time, tables)


def _chunk_items(buf: bytes, connections, kinds, generic, times, ranks, offsets) -> Iterator[BagItem]:
    """The items of one run of messages in one chunk, in order; a damaged record raises
    ValueError after the items before it."""
    arr = np.frombuffer(buf, np.uint8)
    conn_ids = np.array([c.id for c in connections], np.int64)[ranks]
    start, length, ok = _message_spans(arr, offsets, conn_ids, times)
    bag_time = times * 1e-9
    readings: list = [None] * len(times)
    for rank, conn in enumerate(connections):
        kind = kinds[conn.id]
        decoder = DECODERS.get(kind)
        sel = np.flatnonzero(ok & (ranks == rank))
        if decoder is None or conn.msgtype != decoder[0] or not len(sel):
            continue
        for i, r in zip(sel.tolist(), decoder[1](arr, start[sel], length[sel], bag_time[sel])):
            readings[i] = r
    kind_of = [kinds[c.id] for c in connections]
    for i, (reading, rank, t) in enumerate(zip(readings, ranks.tolist(), bag_time.tolist())):
        if reading is not None:
            yield BagItem(t, kind_of[rank], reading)
            continue
        try:
            raw = _record_data(buf, int(offsets[i]), int(times[i]))
        except (struct.error, KeyError, IndexError) as exc:
            raise ValueError(f'unreadable message record ({type(exc).__name__})') from None
        yield from generic(connections[rank], t, raw)
