"""Subscriptions that survive a long link loss, and publishers that never block.

Measured on these machines (docs/ros.md): a rospy subscriber whose TCP link is down for more
than about 150 s drops the connection and never reconnects, while the master still lists the
publisher. ``SubscriberWatchdog`` checks, on wall time (sim time stops with the link), every
subscription it made: when one has had no connection for ``checks`` checks in a row while the
master lists a publisher of its topic, it is unregistered and made again, which brings the data
back within seconds of the link's return. The master is asked only while some subscription has
no connection (an XML-RPC call a second cost each node 0.1-0.2 % of a core).

A publisher with ``queue_size=None`` blocks in publish() for the whole outage; ``publisher``
refuses to make one.
"""
from __future__ import annotations

import threading
from typing import Callable, Optional

import rosgraph
import rospy


def publisher(topic: str, data_class, queue_size: int, latch: bool = False) -> rospy.Publisher:
    """A rospy.Publisher with a bounded queue (queue_size >= 1, never None)."""
    if isinstance(queue_size, bool) or not isinstance(queue_size, int) or queue_size < 1:
        raise ValueError(f'{topic}: queue_size must be a positive integer, got {queue_size!r}')
    return rospy.Publisher(topic, data_class, queue_size=queue_size, latch=latch)


class WatchedSubscription:
    """One subscription the watchdog may make again. ``resubscribed`` counts how often."""

    def __init__(self, topic: str, data_class, callback: Callable, queue_size: int):
        if isinstance(queue_size, bool) or not isinstance(queue_size, int) or queue_size < 1:
            raise ValueError(f'{topic}: queue_size must be a positive integer, got {queue_size!r}')
        self.topic = topic
        self.data_class = data_class
        self.callback = callback
        self.queue_size = queue_size
        self.resubscribed = 0
        self.idle_checks = 0
        self._lock = threading.Lock()
        self.subscriber = self._make()

    @property
    def resolved_name(self) -> str:
        return self.subscriber.resolved_name

    def _make(self) -> rospy.Subscriber:
        return rospy.Subscriber(self.topic, self.data_class, self.callback,
                                queue_size=self.queue_size, tcp_nodelay=True)

    def connections(self) -> int:
        with self._lock:
            return self.subscriber.get_num_connections()

    def remake(self) -> None:
        with self._lock:
            self.subscriber.unregister()
            self.subscriber = self._make()
            self.resubscribed += 1
            self.idle_checks = 0

    def unregister(self) -> None:
        with self._lock:
            self.subscriber.unregister()


class SubscriberWatchdog:
    """Makes the node's subscriptions and keeps them connected; see the module docstring."""

    def __init__(self, period: float = 1.0, checks: int = 2):
        self.period = period
        self.checks = checks
        self.subscriptions: list[WatchedSubscription] = []
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None

    def subscribe(self, topic: str, data_class, callback: Callable, queue_size: int
                  ) -> WatchedSubscription:
        sub = WatchedSubscription(topic, data_class, callback, queue_size)
        self.subscriptions.append(sub)
        return sub

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name='subscriber-watchdog', daemon=True)
        self._thread.start()
        rospy.on_shutdown(self.stop)

    def stop(self) -> None:
        self._stop.set()

    def _run(self) -> None:
        master = rosgraph.Master(rospy.get_name())
        while not self._stop.wait(self.period) and not rospy.is_shutdown():
            self.tick(master)

    def tick(self, master) -> list[str]:
        """One check (the topics of the subscriptions made again), asking ``master``
        (rosgraph.Master) for the published topics only while a subscription has no connection."""
        if all(sub.connections() for sub in self.subscriptions):
            return self.check(set())                # nothing to compare: the counts start over
        try:
            published = {name for name, _ in master.getPublishedTopics('')}
        except Exception as exc:  # master unreachable: nothing to compare against
            rospy.logwarn_throttle(30.0, f'subscriber watchdog: cannot reach the master '
                                         f'({exc}); subscriptions are not checked')
            return []
        return self.check(published)

    def check(self, published: set) -> list[str]:
        """One check against the set of topics the master lists publishers for; the topics of
        the subscriptions made again."""
        remade = []
        for sub in self.subscriptions:
            if sub.resolved_name in published and sub.connections() == 0:
                sub.idle_checks += 1
                if sub.idle_checks >= self.checks:
                    rospy.logwarn(f'{sub.resolved_name}: no connection although the master lists a '
                                  f'publisher; subscribing again')
                    sub.remake()
                    remade.append(sub.resolved_name)
            else:
                sub.idle_checks = 0
        return remade
