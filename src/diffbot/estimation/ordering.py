"""Readings of several sensors handed on in stamp order, whatever order they were received in.

rospy runs each subscription's callbacks in its own thread, so an estimator sees the encoders and
the IMU interleaved by thread scheduling; a recorder sees another interleaving. Feeding a filter
in the order of the messages' stamps instead makes its result a function of the data alone: the
node online and ``python -m diffbot replay`` offline compute the same estimates.

Each sensor stream arrives in its own stamp order (one TCP connection). The stamp order keeps,
per stream, the stamp of its latest reading (its watermark) and releases a waiting reading once
every live stream's watermark has reached the reading's stamp: nothing older can still come. (The
latest, not the largest: a reading of a second publisher stamped ahead of the others does not
stand for its stream once the genuine next one comes.) A stream is live while its watermark is
within ``max_wait`` of the newest stamp of all, or, for readings of known arrival (the node's ROS
time on receipt, a bag's record time), while it has been heard from within ``max_wait`` of arrival
time, whatever its stamps; one neither is silent (a dropout, a sensor that is not there) and is
not waited for. A stream not heard from yet is waited for during the first ``max_wait`` after the
first reading. Ties go in the order of the streams (records.KINDS), then of arrival.

A pause of the node's own process (a loaded machine, a garbage-collection stall, a suspended
terminal) leaves every stream's backlog in its socket; after it, the streams' threads read their
backlogs side by side, one possibly well ahead of the others in stamps and heard from first. The
streams heard from are waited for, and when a reading arrives more than ``max_wait`` after the
last one of any stream, every stream that had readings is waited for during the next
``max_wait`` of arrival time, until its own thread delivers: the backlogs are merged in stamp
order, not dropped. A command, stamped on arrival (nothing older can follow it), waits and is
released between the streams' readings by its stamp without being waited for. A reading older
than one already released is dropped and counted.

``recorder_interleave`` is the replay's step before it: a bag's sensor topics as the recorder
interleaved them, re-interleaved by stamp (see its docstring).

Compiled; the order's state is an ``ORDER`` record and the readings it holds wait in a READING
array of ``CAPACITY`` rows beside it (``Ordering`` makes both).
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np

from diffbot.estimation.records import COMMAND, READING, SENSOR_KINDS
from diffbot.jit import njit

#: Readings the order holds at the most: when it is full, the oldest is released early.
CAPACITY = 4096
_STREAMS = len(SENSOR_KINDS)
_COMMAND_RANK = _STREAMS            # a waiting command goes after the streams' readings on a tie

ORDER = np.dtype([
    ('max_wait', np.float64),                   # s
    ('watermark', np.float64, _STREAMS),        # s, the stamp of each stream's latest reading
    ('released', np.float64),                   # s, the newest stamp released
    ('first', np.float64),                      # s, the oldest stamp seen
    ('arrivals', np.int64),                     # readings taken so far (their arrival order)
    ('count', np.int64),                        # readings waiting now (rows 0 .. count - 1)
    ('dropped', np.int64),                      # readings dropped: older than one released
    ('first_dropped', np.float64),              # s, the oldest stamp dropped
    ('dropped_from', np.int64, _STREAMS),       # readings dropped, by stream
    ('heard', np.float64),                      # s, the newest arrival (ROS time of receipt)
    ('heard_from', np.float64, _STREAMS),       # s, each stream's newest arrival
    ('resumed', np.float64),                    # s, the arrival that ended the last gap of all
    ('key_stamp', np.float64, CAPACITY),        # each waiting reading's place: stamp,
    ('key_rank', np.int64, CAPACITY),           # its stream's rank,
    ('key_arrival', np.int64, CAPACITY),        # and its arrival
])


class Ordering:
    """A stamp order's state (``order``, an ORDER record in an array of one) and the readings
    it holds (``waiting``: a READING array)."""

    def __init__(self, max_wait: float):
        if not max_wait > 0.0:
            raise ValueError(f'reorder_wait must be positive, got {max_wait!r}')
        self.order = np.zeros(1, ORDER)
        o = self.order[0]
        o['max_wait'] = max_wait
        o['watermark'] = -math.inf
        o['released'] = -math.inf
        o['first'] = math.inf
        o['first_dropped'] = math.inf
        o['heard'] = o['resumed'] = -math.inf
        o['heard_from'] = -math.inf
        self.waiting = np.zeros(CAPACITY, READING)

    @property
    def dropped(self) -> int:
        """Readings that came after newer ones had been released (counted, not fed)."""
        return int(self.order[0]['dropped'])

    @property
    def dropped_from(self) -> dict:
        """The readings dropped so, by stream (records.KINDS names; streams with none left out)."""
        counts = self.order[0]['dropped_from'].tolist()
        return {SENSOR_KINDS[k]: n for k, n in enumerate(counts) if n}

    @property
    def first_dropped(self) -> float:
        """The stamp (s) of the oldest reading dropped that way; inf when none was."""
        return float(self.order[0]['first_dropped'])

    def __len__(self) -> int:
        return int(self.order[0]['count'])

    def push(self, reading: np.ndarray) -> Optional[np.ndarray]:
        """Take one reading (a READING array of one; ``push``); when the order is full, the
        oldest reading waiting, released early to make room (an array of one), else None."""
        early = self.release(any_held=True) if full(self.order[0]) else None
        push(self.order[0], self.waiting, reading[0])
        return early

    def release(self, any_held: bool = False) -> Optional[np.ndarray]:
        """The next reading in stamp order (an array of one), if it may go (``release``; with
        ``any_held``, whatever the streams: ``release_any``); None otherwise."""
        out = np.zeros(1, READING)
        go = release_any if any_held else release
        return out if go(self.order[0], self.waiting, out) else None


@njit
def full(o):
    """Whether the order holds CAPACITY readings: the oldest must be released before the next
    reading is pushed."""
    return o.count >= CAPACITY


@njit
def push(o, waiting, r):
    """Take reading r (not a mount; the order not ``full``): hold it, or drop it (counted) when
    it is older than what was released already. A command waits at its arrival stamp and is not
    waited for. Its arrival (if known) is heard (one more than max_wait after the newest: every
    stream is waited for a while, the module docstring); its stamp becomes its stream's
    watermark."""
    stamp = r.stamp
    _hear(o, r)
    if r.kind == COMMAND:
        _insert(o, waiting, r, max(stamp, o.released), _COMMAND_RANK)
        return
    if stamp < o.released:
        o.dropped += 1
        o.dropped_from[r.kind] += 1
        o.first_dropped = min(o.first_dropped, stamp)
    else:
        _insert(o, waiting, r, stamp, r.kind)
    o.watermark[r.kind] = stamp
    o.first = min(o.first, stamp)


@njit
def _hear(o, r):
    """Note the arrival of reading r (s; NaN: unknown), and a gap in all arrivals."""
    arrival = r.arrival
    if not math.isfinite(arrival):
        return
    if arrival - o.heard > o.max_wait and o.heard > -math.inf:     # a gap in everything
        o.resumed = arrival
    o.heard = max(o.heard, arrival)
    if r.kind != COMMAND:
        o.heard_from[r.kind] = max(o.heard_from[r.kind], arrival)


@njit
def _live(o, k, newest, starting):
    """Whether stream k is waited for (the module docstring); newest: the newest watermark, s;
    starting: within max_wait of the first stamp."""
    w = o.watermark[k]
    if w == -math.inf:
        return starting
    return (w >= newest - o.max_wait or o.heard - o.heard_from[k] <= o.max_wait
            or o.heard - o.resumed <= o.max_wait)


@njit
def release(o, waiting, out):
    """Move the waiting reading that is next in stamp order into out[0] (a READING array) if every
    live stream has reached its stamp; False when none may go yet."""
    if o.count == 0:
        return False
    newest = -math.inf
    for w in o.watermark:
        newest = max(newest, w)
    if newest == -math.inf:
        return False
    starting = newest - o.first <= o.max_wait
    ready_until = math.inf
    for k in range(_STREAMS):
        if _live(o, k, newest, starting):
            ready_until = min(ready_until, o.watermark[k])
    i = _oldest(o)
    if o.key_stamp[i] > ready_until:
        return False
    _take(o, waiting, i, out)
    return True


@njit
def release_any(o, waiting, out):
    """Move the oldest waiting reading into out[0], whatever the streams (the end of a bag, a
    shutdown); False when none is waiting."""
    if o.count == 0:
        return False
    _take(o, waiting, _oldest(o), out)
    return True


@njit
def _take(o, waiting, i, out):
    o.released = max(o.released, o.key_stamp[i])
    out[0] = waiting[i]
    _remove(o, waiting, i)


@njit
def _oldest(o):
    """The row of the waiting reading first in order: (stamp, rank, arrival) smallest."""
    best = 0
    for i in range(1, o.count):
        if (o.key_stamp[i] < o.key_stamp[best] or (o.key_stamp[i] == o.key_stamp[best] and (
                o.key_rank[i] < o.key_rank[best] or (o.key_rank[i] == o.key_rank[best]
                                                     and o.key_arrival[i] < o.key_arrival[best])))):
            best = i
    return best


@njit
def _insert(o, waiting, r, stamp, rank):
    i = o.count
    waiting[i] = r
    o.key_stamp[i], o.key_rank[i], o.key_arrival[i] = stamp, rank, o.arrivals
    o.arrivals += 1
    o.count += 1


@njit
def _remove(o, waiting, i):
    """Remove waiting row i: the last row takes its place."""
    last = o.count - 1
    if i != last:
        waiting[i] = waiting[last]
        o.key_stamp[i], o.key_rank[i], o.key_arrival[i] = o.key_stamp[last], o.key_rank[last], o.key_arrival[last]
    o.count = last


@njit
def recorder_interleave(kinds, stamps, expected, lag):
    """The order (indices) in which the replay hands a bag's readings to the stamp order.

    A recorder waiting up for a moment (a loaded machine, a stalled link) writes one topic's
    readings after newer ones of another. This re-interleaves the sensor topics by stamp, each
    kept in its own order (a stamp going back within a topic is left to the stamp order, which
    drops it as a node does). A reading waits until every sensor topic expected or seen has one
    waiting (the oldest of those goes; on a tie the first in the bag), or until it is ``lag`` s
    older than the newest stamp read: a topic silent that long is not waited for. Commands and
    mounts go right after the sensor readings that came before them in the bag, so that where
    the recorder kept up they reach the stamp order in bag order.

    kinds, stamps: (n,) of the bag's readings in bag order (stamps: a sensor reading's, a
    command's or a mount's arrival). expected: (len(SENSOR_KINDS),) bool, the topics the bag has.
    """
    n = kinds.size
    out = np.empty(n, np.int64)
    n_out = 0
    topic_items = [np.flatnonzero(kinds == k) for k in range(_STREAMS)]
    others = np.flatnonzero(kinds >= _STREAMS)
    head = np.zeros(_STREAMS, np.int64)
    tail = np.zeros(_STREAMS, np.int64)
    exists = expected.copy()
    other_head = other_tail = 0
    newest = -math.inf
    for i in range(n + 1):
        at_end = i == n
        if not at_end:
            if kinds[i] < _STREAMS:
                k = kinds[i]
                exists[k] = True
                tail[k] += 1
                newest = max(newest, stamps[i])
            else:
                other_tail += 1
        older_than = math.inf if at_end else newest - lag
        while True:
            first_place = n
            best = -1
            best_topic = -1
            heads = 0
            queues = 0
            for k in range(_STREAMS):
                if exists[k]:
                    queues += 1
                if head[k] < tail[k]:
                    heads += 1
                    j = topic_items[k][head[k]]
                    first_place = min(first_place, j)
                    if best < 0 or stamps[j] < stamps[best] or (stamps[j] == stamps[best] and j < best):
                        best, best_topic = j, k
            while other_head < other_tail and others[other_head] < first_place:
                out[n_out] = others[other_head]
                n_out += 1
                other_head += 1
            if heads == 0 or (heads < queues and stamps[best] > older_than):
                break
            head[best_topic] += 1
            out[n_out] = best
            n_out += 1
    return out[:n_out]

