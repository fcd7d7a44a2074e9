"""Publishing from a thread of its own, so that a sensor loop never waits on rospy.

rospy's queued publisher (``QueuedConnection.write_data``) ends every publication, once per
subscriber, with ``time.sleep(0)``: it hands the GIL to the connection's writer thread and then
waits to get it back behind every other thread of the process that is ready to run. Measured
in the emulated robot (the world, the plant and the IMU node in one interpreter;
docs/hardware.md, section 5): one /imu/data publication to one subscriber took 0.4-0.8 ms at
the median and 10-15 ms at p99, enough to make a 250 Hz read loop miss its ticks; without that
wait it took 0.04 ms.

``Outbox`` takes messages from the loop at once (a deque append and a notify) and publishes
them in order from its own thread. It holds at most ``capacity`` messages; when full it drops
the oldest and counts it in ``dropped`` (the newest readings are the ones worth sending).
"""
from __future__ import annotations

import collections
import threading

import rospy

JOIN_TIMEOUT = 1.0          # s of wall time ``close`` waits for the queue to be sent


class Outbox:
    """A bounded queue of (publisher, message) sent in order by a daemon thread named ``name``.

    ``put`` never blocks. ``published`` and ``dropped`` count messages (dropped: no room, put
    after the end, or not sent when rospy shut down); ``close`` sends what is queued (within
    JOIN_TIMEOUT) and ends the thread. Publishing while rospy shuts down ends it too.
    """

    def __init__(self, name: str, capacity: int):
        if isinstance(capacity, bool) or not isinstance(capacity, int) or capacity < 1:
            raise ValueError(f'{name}: capacity must be a positive integer, got {capacity!r}')
        self.published = 0
        self.dropped = 0
        self._queue: collections.deque = collections.deque()
        self._capacity = capacity
        self._ready = threading.Condition()
        self._closed = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def put(self, pub: rospy.Publisher, msg) -> None:
        with self._ready:
            if self._closed:                    # after close or rospy's shutdown
                self.dropped += 1
                return
            if len(self._queue) >= self._capacity:
                self._queue.popleft()
                self.dropped += 1
            self._queue.append((pub, msg))
            self._ready.notify()

    def close(self) -> None:
        with self._ready:
            self._closed = True
            self._ready.notify()
        if threading.current_thread() is not self._thread:
            self._thread.join(JOIN_TIMEOUT)

    def _run(self) -> None:
        while True:
            with self._ready:
                while not self._queue and not self._closed:
                    self._ready.wait()
                if not self._queue:
                    return
                pub, msg = self._queue.popleft()
            try:
                pub.publish(msg)
            except rospy.ROSException:          # rospy is shutting down: nothing gets out now
                with self._ready:
                    self.dropped += 1 + len(self._queue)
                    self._queue.clear()
                    self._closed = True
                return
            self.published += 1
