"""A bag's messages as one table per kind, for the compiled replay (diffbot.replay).

``BagReader`` makes one core object per message; at the contract's rates that costs more than
the compiled estimator that would consume them. ``read_columns`` keeps the decoded numbers as
arrays instead: the runs of messages the table decoders take whole come as blocks
(bag_decode.read_blocks), and every other message (a mount, a message in another layout, a bag
read by recovery) is read as BagReader reads it and put into its table row by row, so the tables
hold exactly what iterating the reader gives.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from diffbot.bag_decode import TABLE_COLUMNS, TableBlock
from diffbot.bagio import ITEM_KINDS, BagError, BagItem, BagReader, Topics

_CODE = {kind: code for code, kind in enumerate(ITEM_KINDS)}


@dataclass
class BagColumns:
    """The items of a bag in bag order, their numbers in one table per kind.

    code: (n,) each item's kind as its place in bagio.ITEM_KINDS. bag_time: (n,) s. row: (n,) the
    item's row in its kind's table. tables: kind -> (rows, len(TABLE_COLUMNS[kind])) float64.
    error: the reader's one-line BagError when the bag could not be read whole (the tables hold
    what was read before it). available, message_count, rejected: as BagReader's.
    """
    code: np.ndarray
    bag_time: np.ndarray
    row: np.ndarray
    tables: dict
    available: dict = field(default_factory=dict)
    message_count: int = 0
    rejected: dict = field(default_factory=dict)
    error: Optional[str] = None

    def stamps(self) -> np.ndarray:
        """(n,) s: a sensor reading's stamp, any other item's bag time (a command is stamped by
        its bag time, as bagio.decode_twist does)."""
        out = self.bag_time.copy()
        for kind in ('wheels', 'imu'):
            sel = self.code == _CODE[kind]
            out[sel] = self.tables[kind][self.row[sel], 0]
        return out


def item_row(item: BagItem) -> list:
    """One BagItem's row of its table (TABLE_COLUMNS)."""
    r = item.reading
    if item.kind == 'wheels':
        return [r.stamp, r.left, r.right]
    if item.kind == 'imu':
        cov = np.full(9, np.nan) if r.angular_velocity_cov is None else np.ravel(r.angular_velocity_cov)
        return [r.stamp, *np.ravel(r.angular_velocity).tolist(), *cov.tolist()]
    if item.kind == 'cmd_vel':
        return [r.stamp, r.v, r.omega]
    if item.kind == 'truth':
        return [r.stamp, r.pose.x, r.pose.y, r.pose.theta]
    if item.kind == 'mount':
        return [float(q) for q in r]
    raise ValueError(f'{item.kind} messages are not read into tables')


def _items_block(items: list) -> TableBlock:
    kinds = np.array([item.kind for item in items], dtype=object)
    tables = {}
    for kind in set(kinds.tolist()):
        rows = [item_row(item) for item in items if item.kind == kind]
        tables[kind] = np.array(rows, dtype=float).reshape(len(rows), len(TABLE_COLUMNS[kind]))
    return TableBlock(kinds, np.array([item.bag_time for item in items], dtype=float), tables)


def read_columns(path: str | Path, topics: Topics = Topics(), imu_frame: Optional[str] = None) -> BagColumns:
    """Read the bag into BagColumns; a bag that breaks off keeps what came before (``error``).
    topics.odometry must be None: another base's odometry has no table."""
    if topics.odometry is not None:
        raise ValueError('odometry messages are not read into tables')
    reader = BagReader(path, topics, imu_frame=imu_frame)
    blocks, items, error = [], [], None
    try:
        for block in reader.blocks():
            if isinstance(block, BagItem):
                items.append(block)
                continue
            if items:
                blocks.append(_items_block(items))
                items = []
            blocks.append(block)
    except BagError as exc:
        error = str(exc)
    if items:
        blocks.append(_items_block(items))
    code = np.concatenate([np.zeros(0, np.int64)] + [_codes(b.kinds) for b in blocks])
    bag_time = np.concatenate([np.zeros(0)] + [b.bag_time for b in blocks])
    tables = {kind: np.concatenate([np.zeros((0, len(columns)))] + [b.tables[kind] for b in blocks if kind in b.tables])
              for kind, columns in TABLE_COLUMNS.items()}
    row = np.zeros(len(code), np.int64)
    for kind in TABLE_COLUMNS:
        sel = np.flatnonzero(code == _CODE[kind])
        row[sel] = np.arange(len(sel))
    return BagColumns(code, bag_time, row, tables, dict(reader.available), reader.message_count,
                      dict(reader.rejected), error)


def _codes(kinds: np.ndarray) -> np.ndarray:
    out = np.empty(len(kinds), np.int64)
    for kind in set(kinds.tolist()):
        out[kinds == kind] = _CODE[kind]
    return out
