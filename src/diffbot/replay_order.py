"""The replay's feeding order over a whole bag at once, compiled with numba.

``replay.TopicInterleave`` (undoing the recorder's interleaving of the topics) followed by
``estimation.ordering.StampOrder`` (the nodes' stamp order) decide in which order a bag's items
reach the estimators. Those classes take one item at a time and hold Python objects, which costs
more per message than the EKF itself. ``feed_order`` runs the same two stages over arrays of the
whole bag and returns the order as indices; test/test_replay_batch.py holds it to the classes,
item for item, on random streams. The classes stay the reference (and the nodes' ordering).

Item codes are places in bagio.ITEM_KINDS: the sensor streams first, in ``SENSOR_STREAMS``
order (their tie-breaking ranks), then commands (held by their arrival) and mounts (applied as
they leave the interleave).
"""
from __future__ import annotations

import heapq
import math

import numpy as np
from diffbot.jit import njit

from diffbot.bagio import ITEM_KINDS
from diffbot.estimation.ordering import SENSOR_STREAMS

CODES = {kind: ITEM_KINDS.index(kind) for kind in ('wheels', 'imu', 'odometry', 'cmd_vel', 'mount')}
WHEELS, IMU, ODOMETRY, COMMAND, MOUNT = CODES.values()
assert ITEM_KINDS[:3] == SENSOR_STREAMS
_STREAMS = len(SENSOR_STREAMS)
_HELD_RANK = _STREAMS                    # StampOrder.held_rank


@njit
def _stamp_order_release(heap, watermark, state, max_wait, out, n_out):
    """StampOrder._release: pop what every live stream's watermark has reached. state: released,
    first (s). Returns the new length of ``out``."""
    newest = watermark.max()
    if newest == -math.inf:
        return n_out
    starting = newest - state[1] <= max_wait
    ready_until = math.inf
    for w in watermark:
        if w >= newest - max_wait or (starting and w == -math.inf):
            ready_until = min(ready_until, w)
    while len(heap) > 0 and heap[0][0] <= ready_until:
        n_out = _pop(heap, state, out, n_out)
    return n_out


@njit
def _pop(heap, state, out, n_out):
    """StampOrder._pop: the oldest held item to ``out``; returns the new length of ``out``."""
    key, _, _, i = heapq.heappop(heap)
    state[0] = max(state[0], key)
    out[n_out] = i
    return n_out + 1


@njit
def feed_order(codes, stamps, expected, lag, max_wait):
    """The order in which the replay feeds a bag's items, and what the stamp order drops.

    codes: (n,) item codes in bag order (no truth, no unused mounts). stamps: (n,) s, a sensor
    reading's stamp, a command's or a mount's arrival (bag time). expected: (3,) bool, the sensor
    streams the bag has (waited for from the start). lag: s, TopicInterleave's; max_wait: s,
    StampOrder's. Returns (order, dropped, first_dropped): indices of the items fed, in feeding
    order; how many readings came after newer ones had been fed (not fed); the oldest such stamp.
    """
    n = codes.size
    out = np.empty(n, np.int64)
    n_out = 0
    # TopicInterleave: each topic's queue is the part of its items pushed and not yet released
    topic_items = [np.flatnonzero(codes == k) for k in range(_STREAMS)]
    others = np.flatnonzero(codes >= _STREAMS)
    head = np.zeros(_STREAMS, np.int64)
    tail = np.zeros(_STREAMS, np.int64)
    exists = expected.copy()
    other_head = other_tail = 0
    newest = -math.inf
    # StampOrder
    heap = [(0.0, 0, 0, 0)]
    heap.pop()
    watermark = np.full(_STREAMS, -math.inf)
    state = np.array([-math.inf, math.inf])      # released, first
    count = 0
    dropped = 0
    first_dropped = math.inf

    for i in range(n + 1):
        at_end = i == n
        if not at_end:
            if codes[i] < _STREAMS:
                k = codes[i]
                exists[k] = True
                tail[k] += 1
                newest = max(newest, stamps[i])
            else:
                other_tail += 1
        older_than = math.inf if at_end else newest - lag
        while True:                                    # TopicInterleave._release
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
                j = others[other_head]
                other_head += 1
                if codes[j] == MOUNT:
                    out[n_out] = j
                    n_out += 1
                else:                                  # StampOrder.hold
                    heapq.heappush(heap, (max(stamps[j], state[0]), _HELD_RANK, count, j))
                    count += 1
                    n_out = _stamp_order_release(heap, watermark, state, max_wait, out, n_out)
            if heads == 0 or (heads < queues and stamps[best] > older_than):
                break
            head[best_topic] += 1
            stamp = stamps[best]                       # StampOrder.push, then advance
            if stamp < state[0]:
                dropped += 1
                first_dropped = min(first_dropped, stamp)
            else:
                heapq.heappush(heap, (stamp, best_topic, count, best))
                count += 1
            watermark[best_topic] = max(watermark[best_topic], stamp)
            state[1] = min(state[1], stamp)
            n_out = _stamp_order_release(heap, watermark, state, max_wait, out, n_out)
    while len(heap) > 0:                               # StampOrder.flush
        n_out = _pop(heap, state, out, n_out)
    return out[:n_out], dropped, first_dropped


def compile_all() -> None:
    """Compile (or load from numba's cache) the kernel (scripts/setup.sh runs it once)."""
    feed_order(np.array([WHEELS, IMU, COMMAND], np.int64), np.array([1.0, 1.0, 1.0]),
               np.ones(_STREAMS, np.bool_), 2.0, 0.1)
