"""Reading what is left of a ROS 1 bag whose index is missing (a recording cut off, a truncated copy).

``rosbags`` needs the index at the end of the file. A recorder that was killed leaves none, yet its
chunks hold every message written so far. This reader walks the records of the bag format 2.0
(http://wiki.ros.org/Bags/Format/2.0) from the start and yields each complete message, stopping
quietly where the file breaks off.
"""
from __future__ import annotations

import bz2
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

MAGIC = b'#ROSBAG V2.0\n'
OP_MSG_DATA, OP_BAG_HEADER, OP_INDEX_DATA, OP_CHUNK, OP_CHUNK_INFO, OP_CONNECTION = 2, 3, 4, 5, 6, 7


@dataclass(frozen=True)
class RecoveredConnection:
    """A connection record: topic, ROS 2 style type name (pkg/msg/Name), its definition text."""
    id: int
    topic: str
    msgtype: str
    msgdef: str


def _fields(header: bytes) -> dict:
    out, i = {}, 0
    while i + 4 <= len(header):
        (n,) = struct.unpack_from('<I', header, i)
        field = header[i + 4:i + 4 + n]
        i += 4 + n
        name, _, value = field.partition(b'=')
        out[name.decode('ascii', 'replace')] = value
    return out


def _records(buf: bytes, pos: int) -> Iterator[tuple[dict, bytes]]:
    """Complete records of buf from pos; stops at the first incomplete one."""
    end = len(buf)
    while pos + 4 <= end:
        (hlen,) = struct.unpack_from('<I', buf, pos)
        if pos + 4 + hlen + 4 > end:
            return
        header = _fields(buf[pos + 4:pos + 4 + hlen])
        (dlen,) = struct.unpack_from('<I', buf, pos + 4 + hlen)
        start = pos + 8 + hlen
        if start + dlen > end:
            return
        yield header, buf[start:start + dlen]
        pos = start + dlen


def _decompress(compression: bytes, data: bytes) -> bytes:
    if compression == b'none':
        return data
    if compression == b'bz2':
        return bz2.decompress(data)
    if compression == b'lz4':
        import lz4.frame
        return lz4.frame.decompress(data)
    raise ValueError(f'chunk compression {compression!r} is not supported')


def _ros2_type(name: str) -> str:
    pkg, _, msg = name.partition('/')
    return f'{pkg}/msg/{msg}'


def recover_messages(path: str | Path) -> Iterator[tuple[RecoveredConnection, int, bytes]]:
    """(connection, time in ns, raw message) for every complete message, in time order per chunk."""
    data = Path(path).read_bytes()
    if not data.startswith(MAGIC):
        raise ValueError('not a ROS 1 bag (format 2.0 magic missing)')
    connections: dict[int, RecoveredConnection] = {}

    def handle(header, body, pending):
        op = header.get('op', b'\0')[0]
        if op == OP_CONNECTION:
            conn_id = struct.unpack('<I', header['conn'])[0]
            info = _fields(body)
            connections[conn_id] = RecoveredConnection(
                conn_id, header['topic'].decode(), _ros2_type(info['type'].decode()),
                info.get('message_definition', b'').decode('utf-8', 'replace'))
        elif op == OP_MSG_DATA:
            conn_id = struct.unpack('<I', header['conn'])[0]
            sec, nsec = struct.unpack('<II', header['time'])
            if conn_id in connections:
                pending.append((sec * 1_000_000_000 + nsec, conn_id, body))

    for header, body in _records(data, len(MAGIC)):
        op = header.get('op', b'\0')[0]
        if op == OP_CHUNK:
            try:
                inner = _decompress(header.get('compression', b'none'), body)
            except (OSError, EOFError, RuntimeError):
                return                      # a cut-off compressed chunk: nothing more to read
            pending: list = []
            for h, b in _records(inner, 0):
                handle(h, b, pending)
            pending.sort(key=lambda p: p[0])
            for t, conn_id, raw in pending:
                yield connections[conn_id], t, raw
        elif op in (OP_CONNECTION, OP_MSG_DATA):
            pending = []
            handle(header, body, pending)
            for t, conn_id, raw in pending:
                yield connections[conn_id], t, raw
