"""Readings of several sensors handed on in stamp order, whatever order they were received in.

rospy runs each subscription's callbacks in its own thread, so an estimator sees the encoders and
the IMU interleaved by thread scheduling; a recorder sees another interleaving. Feeding a filter
in the order of the messages' stamps instead makes its result a function of the data alone: the
node online and ``python -m diffbot replay`` offline compute the same estimates.

Each topic arrives in its own stamp order (one TCP connection). ``StampOrder`` keeps, per stream,
the newest stamp seen (its watermark) and releases a held item once every live stream's
watermark has reached the item's stamp: nothing older can still come. A stream whose watermark
trails the newest stamp of all by more than ``max_wait`` counts as silent (a dropout, a sensor
that is not there) and is not waited for; a stream not heard from yet is waited for during the
first ``max_wait`` after the first item. Ties go in the order the streams were named.
Items stamped on arrival (a command: its stamp is the receiver's present time, so nothing older
can follow it) are held with ``hold`` and released between the streams' items by stamp, without
being waited for.
"""
from __future__ import annotations

import heapq
import itertools
import math
from typing import Any, Sequence


class StampOrder:
    """Merge of streams by stamp (s). streams: names, in tie-breaking order. max_wait: s."""

    def __init__(self, streams: Sequence[str], max_wait: float):
        if not max_wait > 0.0:
            raise ValueError(f'max_wait must be positive, got {max_wait!r}')
        self.rank = {name: i for i, name in enumerate(streams)}
        self.held_rank = len(streams)          # items of ``hold`` go after streams on a tie
        self.max_wait = max_wait
        self.watermark = {name: -math.inf for name in streams}
        self.dropped_old = 0                  # items older than what was already released
        self.first_dropped = math.inf         # s, the stamp of the oldest item dropped
        self._heap: list = []
        self._count = itertools.count()
        self._released = -math.inf
        self._first = math.inf

    def __len__(self) -> int:
        return len(self._heap)

    def hold(self, name: str, stamp: float, item: Any) -> list[tuple[str, Any]]:
        """Hold an item stamped on arrival until the streams have reached its stamp."""
        heapq.heappush(self._heap, (max(stamp, self._released), self.held_rank, next(self._count),
                                    name, item))
        return self._release()

    def advance(self, stream: str, stamp: float) -> list[tuple[str, Any]]:
        """Stream ``stream`` has nothing older than ``stamp`` still to come; releases items."""
        if stamp > self.watermark[stream]:
            self.watermark[stream] = stamp
        self._first = min(self._first, stamp)
        return self._release()

    def push(self, stream: str, stamp: float, item: Any) -> list[tuple[str, Any]]:
        """Hold ``item`` of ``stream`` stamped ``stamp``; return the (stream, item) pairs that can
        now go, oldest first. An item older than one already released is dropped (counted)."""
        if stamp < self._released:
            self.dropped_old += 1
            self.first_dropped = min(self.first_dropped, stamp)
            return self.advance(stream, stamp)
        heapq.heappush(self._heap, (stamp, self.rank[stream], next(self._count), stream, item))
        return self.advance(stream, stamp)

    def flush(self) -> list[tuple[str, Any]]:
        """Release everything held (at shutdown)."""
        out = []
        while self._heap:
            out.append(self._pop())
        return out

    def _release(self) -> list[tuple[str, Any]]:
        newest = max(self.watermark.values())
        if newest == -math.inf:
            return []
        starting = newest - self._first <= self.max_wait
        live = [w for w in self.watermark.values()
                if w >= newest - self.max_wait or (starting and w == -math.inf)]
        ready_until = min(live)
        out = []
        while self._heap and self._heap[0][0] <= ready_until:
            out.append(self._pop())
        return out

    def _pop(self) -> tuple[str, Any]:
        stamp, _, _, stream, item = heapq.heappop(self._heap)
        self._released = max(self._released, stamp)
        return stream, item


#: The sensor streams, in tie-breaking order; commands (stamped on arrival) go after them.
SENSOR_STREAMS = ('wheels', 'imu', 'odometry')
#: The rejection reason of a reading that came after newer ones had been fed.
OUT_OF_ORDER = 'order/out_of_order'


class OrderedInput:
    """Readings of every sensor fed to pipelines in stamp order, online and offline alike.

    push(kind, reading) takes 'wheels' (WheelAngles), 'imu' (ImuSample), 'odometry' (BodyTwist)
    by the reading's stamp and 'cmd_vel' (BodyTwist) by the given arrival time, and returns the
    (pipeline name, estimate) pairs that the released readings produced, pipeline by pipeline
    (each pipeline's ``feed`` takes the released readings at once).
    """

    def __init__(self, pipelines, max_wait: float):
        self.pipelines = list(pipelines)
        self.order = StampOrder(SENSOR_STREAMS, max_wait)

    def push(self, kind: str, reading, arrival: float | None = None, due=None) -> list:
        """due: which estimates to return, as Pipeline.feed's (all without it)."""
        if kind == 'cmd_vel':
            ready = self.order.hold(kind, reading.stamp if arrival is None else arrival, reading)
        elif kind in SENSOR_STREAMS:
            ready = self.order.push(kind, reading.stamp, reading)
        else:
            raise ValueError(f'unknown reading kind {kind!r}')
        return self._feed(ready, due)

    def flush(self) -> list:
        """Release and feed everything still held (end of a bag, shutdown)."""
        return self._feed(self.order.flush())

    @property
    def dropped_old(self) -> int:
        """Readings that came after newer ones had been released (counted, not fed)."""
        return self.order.dropped_old

    @property
    def first_dropped(self) -> float:
        """The stamp (s) of the oldest reading dropped that way; inf when none was."""
        return self.order.first_dropped

    @property
    def rejections(self) -> dict[str, int]:
        """The drops as a rejection count under OUT_OF_ORDER (the nodes' and the replay's key),
        empty when there were none."""
        return {OUT_OF_ORDER: self.order.dropped_old} if self.order.dropped_old else {}

    def _feed(self, ready, due=None) -> list:
        if not ready:
            return []
        return [(p.name, estimate) for p in self.pipelines for estimate in p.feed(ready, due)]
