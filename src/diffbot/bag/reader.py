"""Reading a ROS 1 bag without ROS into readings (estimation.records.READING) and ground truth.

``read_bag`` opens the bag with ``rosbags`` (keeping its index as arrays: making one object per
message is most of rosbags' cost of opening a bag), decompresses each chunk once and decodes the
wanted messages of each chunk together (diffbot.bag.decode); a message that does not fit the
contract's fixed layout goes through rosbags' generic deserialiser. A bag whose index is
unreadable (a recording cut off) is read up to where it breaks off (diffbot.bag.recovery).
Whatever cannot be decoded is counted, by topic and reason.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np
from rosbags.rosbag1 import ReaderError
from rosbags.rosbag1.reader import Header, Reader, RecordType, read_uint32
from rosbags.typesys import Stores, get_typestore, get_types_from_msg

from diffbot.bag import decode
from diffbot.bag.contract import MESSAGE_TYPES, BagError, Topics
from diffbot.bag.recovery import recover_messages
from diffbot.estimation import records

OP_MSG_DATA, OP_CONNECTION = 2, 7
_OPEN_ERRORS = (ReaderError, OSError, ValueError, KeyError, AssertionError, EOFError)


@dataclass
class BagData:
    """What a bag holds for the estimators.

    readings: READINGs in bag order (wheels, imu, odometry, cmd_vel and mount kinds).
    bag_time: (n,) s, when the recorder received each. truth: (k, 4) stamp s, x, y m, theta rad
    of the ground truth. available: topic -> type of every topic in the bag. message_count: the
    wanted messages. rejected: 'topic/reason' -> messages that could not be decoded. error: the
    one-line BagError where the bag could not be read whole (the rest holds what was read).
    imu_frame_id: the frame_id of the first IMU message (None without one).
    """
    readings: np.ndarray
    bag_time: np.ndarray
    truth: np.ndarray
    available: dict = field(default_factory=dict)
    message_count: int = 0
    rejected: dict = field(default_factory=dict)
    error: Optional[str] = None
    imu_frame_id: Optional[str] = None


#: Bags of at least this many wanted messages are read with a progress bar, when one is asked for.
PROGRESS_FROM = 20000


def read_bag(path: str | Path, topics: Topics = Topics(), imu_frame: Optional[str] = None,
             progress: bool = False) -> BagData:
    """Read the bag at ``path``; imu_frame: the IMU's frame whose base_link transform in
    /tf_static is its mount (any frame when None). progress: a progress bar on stderr for a
    large bag."""
    return _Read(Path(path), topics, imu_frame, progress).run()


class ArrayIndexReader(Reader):
    """rosbags' Reader keeping each chunk's index records as arrays. ``index_arrays``: conn id ->
    [(chunk position, (k, 3) uint32 array of stamp sec, stamp nsec, offset in the chunk)]."""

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


class _Read:
    """One reading of a bag: the parts it gathers, in bag order."""

    def __init__(self, path: Path, topics: Topics, imu_frame: Optional[str], progress: bool):
        self.path, self.imu_frame, self.progress = path, imu_frame, progress
        self.wanted = topics.kinds()
        self.store = get_typestore(Stores.ROS1_NOETIC)
        self.readings = np.empty(0, records.READING)   # in bag order: the first n rows
        self.bag_time = np.empty(0)
        self.n = 0
        self.truth: list = []                  # (k, 4) arrays
        self.available: dict = {}
        self.rejected: dict = {}
        self.message_count = 0
        self.imu_frame_id: Optional[str] = None

    def run(self) -> BagData:
        error = None
        try:
            if not self.path.exists():
                raise BagError(f'{self.path}: no such file')
            if not self.path.is_file():
                raise BagError(f'{self.path}: not a file (a bag is one .bag file)')
            try:
                reader = ArrayIndexReader(self.path)
                reader.open()
            except _OPEN_ERRORS as exc:
                self._recover(exc)
            else:
                try:
                    self._indexed(reader)
                finally:
                    reader.close()
        except BagError as exc:
            error = str(exc)
        truth = np.concatenate([np.zeros((0, 4))] + self.truth)
        return BagData(self.readings[:self.n], self.bag_time[:self.n], truth, self.available, self.message_count,
                       self.rejected, error, self.imu_frame_id)

    def _append(self, bag_time: np.ndarray, readings: np.ndarray) -> None:
        """Readings at the end of those read (room for the bag's messages is made once)."""
        end = self.n + len(readings)
        if end > len(self.readings):
            grown = max(end, self.message_count, 2 * len(self.readings))
            self.readings = np.concatenate([self.readings[:self.n], np.empty(grown - self.n, records.READING)])
            self.bag_time = np.concatenate([self.bag_time[:self.n], np.empty(grown - self.n)])
        self.readings[self.n:end] = readings
        self.readings['arrival'][self.n:end] = bag_time      # the recorder's receipt, its ROS time
        self.bag_time[self.n:end] = bag_time
        self.n = end

    # ------------------------------------------------------------------------ the two ways in
    def _indexed(self, reader: ArrayIndexReader) -> None:
        self.available = {c.topic: c.msgtype for c in reader.connections}
        conns = [c for c in reader.connections if c.topic in self.wanted]
        for c in conns:
            self._check_type(c.topic, c.msgtype, c.msgdef.data)
        self.message_count = sum(c.msgcount for c in conns)
        times, ranks, chunk_pos, offsets = _index(reader, conns)
        if not len(times):
            return
        bar = None
        if self.progress and len(times) >= PROGRESS_FROM:
            from tqdm import tqdm                   # only for a bar: it takes a while to import
            bar = tqdm(total=len(times), unit='msg', desc='reading', leave=False)
        try:
            with open(self.path, 'rb') as f:
                bounds = np.flatnonzero(np.diff(chunk_pos)) + 1
                for lo, hi in zip(np.r_[0, bounds].tolist(), np.r_[bounds, len(times)].tolist()):
                    buf = _chunk(f, reader.chunks[int(chunk_pos[lo])], int(chunk_pos[lo]))
                    self._chunk(buf, conns, times[lo:hi], ranks[lo:hi], offsets[lo:hi])
                    if bar is not None:
                        bar.update(hi - lo)
        except (ReaderError, OSError, ValueError, KeyError, AssertionError, EOFError, struct.error) as exc:
            raise BagError(f'{self.path}: bag breaks off ({_one_line(exc)})') from None
        finally:
            if bar is not None:
                bar.close()

    def _recover(self, exc: BaseException) -> None:
        """The index is unreadable: read the complete records from the start, then say so."""
        reason = _one_line(exc)
        checked = set()
        count = 0
        try:
            for conn, t_ns, raw in recover_messages(self.path):
                self.available[conn.topic] = conn.msgtype
                kind = self.wanted.get(conn.topic)
                if kind is None:
                    continue
                if conn.topic not in checked:
                    self._check_type(conn.topic, conn.msgtype, conn.msgdef)
                    checked.add(conn.topic)
                count += 1
                self._one(kind, conn.topic, conn.msgtype, t_ns * 1e-9, raw)
        except (ValueError, KeyError, struct.error, UnicodeDecodeError) as scan_exc:
            raise BagError(f'{self.path}: not a readable ROS 1 bag ({reason}; {_one_line(scan_exc)})') from None
        self.message_count = count
        raise BagError(f'{self.path}: bag is truncated or its index is damaged ({reason}); '
                       f'recovered {count} messages')

    def _check_type(self, topic, msgtype, msgdef) -> None:
        expected = MESSAGE_TYPES[self.wanted[topic]]
        if msgtype != expected:
            raise BagError(f'{self.path}: topic {topic} has type {msgtype}, expected {expected}')
        if msgtype not in self.store.types:
            self.store.register(get_types_from_msg(msgdef, msgtype))

    # ------------------------------------------------------------------------ decoding
    def _chunk(self, buf: bytes, conns, times, ranks, offsets) -> None:
        """The wanted messages of one chunk, decoded kind by kind, in bag order."""
        arr = np.frombuffer(buf, np.uint8)
        conn_ids = np.array([c.id for c in conns], np.int64)[ranks]
        start, length, ok = _message_spans(arr, offsets, conn_ids, times)
        bag_time = times * 1e-9
        out = records.readings(len(times))
        decoded = np.zeros(len(times), bool)
        is_truth = np.zeros(len(times), bool)
        for rank, conn in enumerate(conns):
            kind = self.wanted[conn.topic]
            sel = np.flatnonzero(ok & (ranks == rank))
            if kind == 'truth':
                is_truth[ranks == rank] = True
                if conn.msgtype == decode.MSG_ODOMETRY and len(sel):
                    fits, table = decode.truth_batch(arr, start[sel], length[sel])
                    self.truth.append(table[fits])
                    decoded[sel[fits]] = True
                continue
            if kind == 'imu' and self.imu_frame_id is None and len(sel):
                self.imu_frame_id = decode.frame_id(arr, int(start[sel[0]]))
            if kind != 'mount' and conn.msgtype in decode.BATCH and len(sel):
                rows = out[sel]
                fits = decode.decode_batch(kind, rows, arr, start[sel], length[sel], bag_time[sel])
                out[sel] = rows
                decoded[sel[fits]] = True
        keep = decoded & ~is_truth
        if keep.all():
            self._append(bag_time, out)
            return
        # the rest one by one, in bag order, between the runs decoded together
        run_start = 0
        for i in np.flatnonzero(~decoded).tolist():
            sel = np.flatnonzero(keep[run_start:i]) + run_start
            self._append(bag_time[sel], out[sel])
            try:
                raw = _record_data(buf, int(offsets[i]), int(times[i]))
            except (struct.error, KeyError, IndexError) as exc:
                raise ValueError(f'unreadable message record ({type(exc).__name__})') from None
            conn = conns[int(ranks[i])]
            self._one(self.wanted[conn.topic], conn.topic, conn.msgtype, float(bag_time[i]), raw)
            run_start = i + 1
        sel = np.flatnonzero(keep[run_start:]) + run_start
        self._append(bag_time[sel], out[sel])

    def _one(self, kind: str, topic: str, msgtype: str, bag_time: float, raw: bytes) -> None:
        """One message through rosbags' generic deserialiser; a corrupt one is counted."""
        try:
            msg = self.store.deserialize_ros1(raw, msgtype)
        except Exception as exc:  # a corrupt message: count it, keep going
            self._reject(topic, f'undecodable ({type(exc).__name__})')
            return
        try:
            if kind == 'truth':
                self.truth.append(np.array([decode.decode_truth(msg)]))
                return
            if kind == 'imu' and self.imu_frame_id is None:
                self.imu_frame_id = msg.header.frame_id
            rows = decode.decode_message(kind, msg, bag_time, lambda: records.readings(1)[0], self.imu_frame)
        except ValueError as exc:
            self._reject(topic, str(exc))
            return
        if rows:
            self._append(np.full(len(rows), bag_time), np.array(rows, dtype=records.READING))

    def _reject(self, topic: str, reason: str) -> None:
        key = f'{topic}/{reason}'
        self.rejected[key] = self.rejected.get(key, 0) + 1


# --------------------------------------------------------------------------- the bag's records
def _index(reader, connections) -> tuple[np.ndarray, ...]:
    """(time ns, connection position, chunk position, offset) of every wanted message, in the
    order rosbags' Reader.messages yields them: by time, ties by the order of ``connections``,
    then by chunk and offset."""
    parts = []
    for rank, conn in enumerate(connections):
        for pos, a in reader.index_arrays.get(conn.id, []):
            time_ns = a[:, 0].astype(np.int64) * 10 ** 9 + a[:, 1]
            parts.append(np.column_stack([time_ns, np.full(len(a), rank), np.full(len(a), pos), a[:, 2].astype(np.int64)]))
    table = np.concatenate(parts) if parts else np.zeros((0, 4), np.int64)
    order = np.lexsort((table[:, 3], table[:, 2], table[:, 1], table[:, 0]))
    return tuple(table[order].T)


def _chunk(f, chunk, pos: int) -> bytes:
    """One chunk's decompressed bytes."""
    f.seek(chunk.datapos)
    raw = f.read(chunk.datasize)
    if len(raw) < chunk.datasize:
        raise ValueError(f'chunk at {pos} is cut off')
    try:
        return chunk.decompressor(raw)
    except Exception as exc:
        raise ValueError(f'chunk at {pos} cannot be decompressed ({type(exc).__name__})') from None


def _fields(header: bytes) -> dict:
    """A record header's fields, name -> value bytes (bag format 2.0)."""
    out, i = {}, 0
    while i < len(header):
        (n,) = struct.unpack_from('<I', header, i)
        name, _, value = header[i + 4:i + 4 + n].partition(b'=')
        out[name.decode('ascii', 'replace')] = value
        i += 4 + n
    return out


def _record_data(buf: bytes, offset: int, time_ns: int) -> bytes:
    """The data of the message record at ``offset``, checked as rosbags checks it."""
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
    hl = decode.u32(arr, offsets)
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
    heads = decode.take(arr, np.where(ok, offsets, offsets[0]) + 4, n0)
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
    length = decode.u32(arr, offsets + 4 + n0)
    ok &= start + length <= len(arr)
    return start, length, ok


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__
