"""/diagnostics for diffbot's nodes: the core's Health as diagnostic_msgs/DiagnosticArray.

- ``load_config()``: the DiagnosticsConfig (diffbot.diagnostics) from the parameter server,
  every key not given there keeping its default.
- ``DiagnosticsPublisher``: publishes a node's statuses on /diagnostics every ``period`` seconds
  of wall time (so also while a simulated clock stands still) and at once when a level changes.
  Each status is named ``<node name>: <component>`` (``/robot_state_estimate/ekf: /imu/data``),
  its message is the Health's sentence and its key/values the Health's figures.
- ``MasterMonitor``: whether the ROS master is reachable and still knows this node. A master
  that was restarted has forgotten every registration: the connections that exist keep working,
  but nothing can reconnect (a lost link, a restarted node), so a node that finds itself
  forgotten should stop what moves the robot and say so. It also re-announces a publisher
  (``register_publisher``), which makes the master tell the topic's subscribers again where it is,
  and tells whether a topic's publisher can be reached (``publisher_reachable``).
- ``ReachableWatchdog``: the subscriber watchdog, subscribing again only once a publisher can be
  reached (see its docstring for why).
"""
from __future__ import annotations

import dataclasses
import re
import socket
import threading
import time
import xmlrpc.client
from typing import Optional, Sequence
from urllib.parse import urlsplit

import rosgraph
import rospy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from diffbot.config import from_mapping
from diffbot.diagnostics import DiagnosticsConfig, Health, Level
from diffbot.ros import params
from diffbot.ros.plant_convert import sec_to_stamp
from diffbot.ros.watchdog import SubscriberWatchdog, publisher

#: Where the configuration is read from on the parameter server (keys as DiagnosticsConfig).
PARAM_SECTION = 'diagnostics'
_FIGURES = re.compile(r'[-+]?[0-9][0-9.]*')     # the numbers in a status message
TOPIC = '/diagnostics'


def _merged(base: dict, override: dict) -> dict:
    out = dict(base)
    for key, value in override.items():
        out[key] = _merged(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def load_config() -> DiagnosticsConfig:
    """DiagnosticsConfig from /diffbot/diagnostics; keys not set there keep their defaults
    (the per-stream defaults of DiagnosticsConfig, not those of a bare SensorHealthConfig)."""
    given = params.section(PARAM_SECTION)
    return from_mapping(DiagnosticsConfig, _merged(dataclasses.asdict(DiagnosticsConfig()), given),
                        f'{params.NAMESPACE}/{PARAM_SECTION}')


def status_msg(health: Health, node: str = '', hardware_id: str = '') -> DiagnosticStatus:
    """A Health as a DiagnosticStatus named ``<node>: <health.name>`` (the Health's name alone
    when ``node`` is empty)."""
    status = DiagnosticStatus()
    status.level = int(health.level)
    status.name = f'{node}: {health.name}' if node else health.name
    status.message = health.message
    status.hardware_id = hardware_id
    status.values = [KeyValue(key=k, value=v) for k, v in health.values]
    return status


class DiagnosticsPublisher:
    """A node's /diagnostics; ``update`` decides when to publish. Thread-safe."""

    def __init__(self, period: float, hardware_id: str = ''):
        self.period = period
        self.hardware_id = hardware_id
        self.node = rospy.get_name()
        self.pub = publisher(TOPIC, DiagnosticArray, queue_size=10)
        self._lock = threading.Lock()
        self._levels: dict = {}
        self._next = 0.0

    def update(self, stamp: float, healths: Sequence[Health], force: bool = False) -> bool:
        """Publish ``healths`` stamped ``stamp`` (s, ROS time) when the period (wall time) is
        over, a level changed, what a status that is not OK says changed (its message but for
        its figures: a new problem at the same level), or ``force``; True when published."""
        levels = {h.name: (h.level, _FIGURES.sub('', h.message) if h.level != Level.OK else '')
                  for h in healths}
        wall = time.monotonic()
        with self._lock:
            if not (force or wall >= self._next or levels != self._levels):
                return False
            self._levels = levels
            self._next = wall + self.period
        msg = DiagnosticArray()
        msg.header.stamp = sec_to_stamp(max(stamp, 0.0))
        msg.status = [status_msg(h, self.node, self.hardware_id) for h in healths]
        self.pub.publish(msg)
        return True


class _TimeoutTransport(xmlrpc.client.Transport):
    """An XML-RPC transport whose connections give up after ``timeout`` seconds."""

    def __init__(self, timeout: float):
        super().__init__()
        self.timeout = timeout

    def make_connection(self, host):
        conn = super().make_connection(host)
        conn.timeout = self.timeout
        return conn


class MasterMonitor:
    """Asks the master, with a timeout, whether it still knows ``node`` (its lookupNode).

    ``check()`` (one XML-RPC round trip) returns the master's Health: OK; ERROR when it has not
    answered ``failures`` times in a row; ERROR, for good, once it answers without knowing the
    node (it was restarted: latched in ``restarted``). Not thread-safe: call from one thread.
    """

    def __init__(self, node: str, uri: Optional[str] = None, timeout: float = 2.0, failures: int = 2):
        self.node = node
        self.uri = uri or rosgraph.get_master_uri()
        self.failures = failures
        self.restarted = False
        self._failed = 0
        self._proxy = xmlrpc.client.ServerProxy(self.uri, transport=_TimeoutTransport(timeout))
        self._pid: Optional[int] = None
        self._last = Health('master', Level.OK, f'ROS master {self.uri} not asked yet')

    def check(self) -> Health:
        if self.restarted:
            return self._last
        try:
            code, _, pid = self._proxy.getPid(self.node)
            known, _, _ = self._proxy.lookupNode(self.node, self.node)
        except (OSError, xmlrpc.client.Error) as exc:
            self._failed += 1
            if self._failed >= self.failures:
                self._last = Health('master', Level.ERROR,
                                    f'cannot reach the ROS master {self.uri} ({exc}): the graph '
                                    f'runs on its existing connections but cannot heal; start '
                                    f'roscore again, then restart both launch files',
                                    (('uri', self.uri), ('failed_calls', str(self._failed))))
            return self._last
        self._failed = 0
        values = (('uri', self.uri), ('pid', str(pid)))
        if known != 1:
            self.restarted = True
            self._last = Health('master', Level.ERROR,
                                f'the ROS master {self.uri} was restarted (pid {self._pid} -> '
                                f'{pid}) and no longer knows {self.node}: nothing can reconnect '
                                f'(a lost link, a restarted node); stop both launch files and '
                                f'start them again, the master first', values)
            return self._last
        self._pid = pid if code == 1 else self._pid
        self._last = Health('master', Level.OK, f'ROS master {self.uri} knows {self.node}', values)
        return self._last

    def register_publisher(self, topic: str, topic_type: str, node_uri: str) -> bool:
        """registerPublisher again for a topic this node publishes (with the timeout): the master
        then sends every subscriber of the topic the list of its publishers, and a subscriber
        that lost its connection (a long link loss) connects again. False when not done."""
        if self.restarted:
            return False
        try:
            code, _, _ = self._proxy.registerPublisher(self.node, topic, topic_type, node_uri)
        except (OSError, xmlrpc.client.Error):
            return False
        return code == 1

    def publisher_reachable(self, topic: str, timeout: float = 1.0) -> bool:
        """Whether a node the master lists as a publisher of ``topic`` accepts a TCP connection
        on its XML-RPC port within ``timeout`` s (False when the master cannot be asked)."""
        try:
            _, _, (publishers, _, _) = self._proxy.getSystemState(self.node)
            nodes = next((names for name, names in publishers if name == topic), [])
            for name in nodes:
                code, _, uri = self._proxy.lookupNode(self.node, name)
                if code != 1:
                    continue
                address = urlsplit(uri)
                try:
                    socket.create_connection((address.hostname, address.port), timeout).close()
                    return True
                except OSError:
                    continue
        except (OSError, xmlrpc.client.Error, ValueError):
            return False
        return False

    def set_param(self, key: str, value) -> bool:
        """setParam on the master with the timeout; False when it could not be done."""
        if self.restarted:
            return False
        try:
            code, _, _ = self._proxy.setParam(self.node, key, value)
        except (OSError, xmlrpc.client.Error):
            return False
        return code == 1


class ReachableWatchdog(SubscriberWatchdog):
    """diffbot.ros.watchdog.SubscriberWatchdog that subscribes again only once a publisher of
    the topic can be reached.

    Each new subscription makes rospy ask the publisher's node for the topic (requestTopic),
    and rospy retries that, with a back-off of up to 32 s, for as long as the node lives, even
    after the subscription was replaced. Subscribing again every couple of seconds while the
    link is down (measured: once every 2 s for the last 50 s of a 200 s cut) leaves that many
    retrying threads, which connect one after the other when the link returns, each
    replacing the connection the last one made, until the subscription is left with a
    connection that carries nothing (seen in one of four runs of the 200 s cut). Waiting until the publisher's
    node accepts a connection makes one new subscription, which connects at once.
    """

    def __init__(self, period: float = 1.0, checks: int = 2):
        super().__init__(period, checks)
        self._master: Optional[MasterMonitor] = None

    def check(self, published: set) -> list[str]:
        if self._master is None:
            self._master = MasterMonitor(rospy.get_name(), timeout=self.period)
        idle = {sub.resolved_name for sub in self.subscriptions if sub.connections() == 0}
        reachable = {topic for topic in idle & published if self._master.publisher_reachable(topic)}
        return super().check((published - idle) | reachable)

