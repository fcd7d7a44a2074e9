"""The latency probe of ``python -m diffbot bench``: a rospy node that only notes when messages arrive.

    python -m diffbot.ros.latency_probe OUT DURATION [CMD_VEL_STAMPED]

Subscribes (tcp_nodelay, like the graph's own subscriptions) to the plant's sensor topics
(joint_states, imu), both estimates (dead_reckoning, ekf), /cmd_vel and the controller's
``cmd_vel_stamped`` (default /robot_controller/cmd_vel_stamped), and notes for every message its
receipt time on the wall clock (``time.time_ns``: the graph it measures runs on the wall clock,
so the stamps are that clock too) and the few fields the analysis needs. Messages
are taken as raw bytes (rospy.AnyMsg) and only those fields are unpacked, so that the probe
costs little and its own deserialising does not lengthen what it measures. Once the first
stamped command has come, it records for DURATION s of wall time more, writes OUT (.npz, the
arrays below) and ends.

  joint_states, imu,     (n, 2) int64: header stamp (ns of ROS time), receipt (ns)
  ekf, dead_reckoning,
  cmd_vel_stamped
  cmd_vel                (n,) int64: receipt (ns)
  cmd_vel_twist,         (n, 2) float64: linear.x (m/s), angular.z (rad/s) of each command
  cmd_vel_stamped_twist

Topic names come from /diffbot/ros (diffbot.ros.params), once the launch files have loaded it.
diffbot.ros.bench_graph starts the probe and reads the file.
"""
from __future__ import annotations

import os
import struct
import sys
import threading
import time

import numpy as np
import rospy

from diffbot.ros import params

#: A message's std_msgs/Header begins with seq (uint32), then the stamp: secs, nsecs (uint32).
HEADER_STAMP = struct.Struct('<4xII')
#: geometry_msgs/Twist: linear (x, y, z), angular (x, y, z), float64 each.
TWIST = struct.Struct('<6d')
DEFAULT_STAMPED_TOPIC = '/robot_controller/cmd_vel_stamped'


def _ns(secs: int, nsecs: int) -> int:
    return secs * 1_000_000_000 + nsecs


class LatencyProbe:
    def __init__(self, duration: float, stamped_topic: str):
        topics = params.load_ros_config().topics
        self.duration = duration
        self.records: dict[str, list] = {name: [] for name in (
            'joint_states', 'imu', 'ekf', 'dead_reckoning', 'cmd_vel', 'cmd_vel_stamped')}
        self.first_command = threading.Event()
        self._subscribers = [
            self._subscribe(topics.joint_states, self._stamped('joint_states')),
            self._subscribe(topics.imu, self._stamped('imu')),
            self._subscribe(topics.ekf, self._stamped('ekf')),
            self._subscribe(topics.dead_reckoning, self._stamped('dead_reckoning')),
            self._subscribe(topics.cmd_vel, self._on_cmd_vel),
            self._subscribe(stamped_topic, self._on_cmd_vel_stamped),
        ]

    @staticmethod
    def _subscribe(topic: str, callback) -> rospy.Subscriber:
        return rospy.Subscriber(topic, rospy.AnyMsg, callback, queue_size=500, tcp_nodelay=True)

    def _stamped(self, name: str):
        out = self.records[name]

        def on_message(msg) -> None:
            received = time.time_ns()
            out.append((_ns(*HEADER_STAMP.unpack_from(msg._buff)), received))
        return on_message

    def _on_cmd_vel(self, msg) -> None:
        received = time.time_ns()
        linear_x, _, _, _, _, angular_z = TWIST.unpack_from(msg._buff)
        self.records['cmd_vel'].append((received, linear_x, angular_z))

    def _on_cmd_vel_stamped(self, msg) -> None:
        """geometry_msgs/TwistStamped: the header (its frame_id a uint32 length and the
        characters), then the twist."""
        received = time.time_ns()
        secs, nsecs = HEADER_STAMP.unpack_from(msg._buff)
        frame_length, = struct.unpack_from('<I', msg._buff, HEADER_STAMP.size)
        linear_x, _, _, _, _, angular_z = TWIST.unpack_from(msg._buff, HEADER_STAMP.size + 4 + frame_length)
        self.records['cmd_vel_stamped'].append((_ns(secs, nsecs), received, linear_x, angular_z))
        self.first_command.set()

    def run(self, out: str) -> None:
        while not self.first_command.wait(0.2):
            if rospy.is_shutdown():
                return
        deadline = time.monotonic() + self.duration
        while time.monotonic() < deadline and not rospy.is_shutdown():
            time.sleep(0.1)
        for s in self._subscribers:
            s.unregister()
        self.save(out)

    def save(self, out: str) -> None:
        """Write OUT at once (through a temporary file: a reader never sees half of it)."""
        r = {name: list(rows) for name, rows in self.records.items()}
        arrays = {name: np.array(r[name], dtype=np.int64).reshape(-1, 2)
                  for name in ('joint_states', 'imu', 'ekf', 'dead_reckoning')}
        arrays['cmd_vel'] = np.array([row[0] for row in r['cmd_vel']], dtype=np.int64)
        arrays['cmd_vel_twist'] = np.array([row[1:] for row in r['cmd_vel']], dtype=float).reshape(-1, 2)
        arrays['cmd_vel_stamped'] = np.array([row[:2] for row in r['cmd_vel_stamped']],
                                             dtype=np.int64).reshape(-1, 2)
        arrays['cmd_vel_stamped_twist'] = np.array([row[2:] for row in r['cmd_vel_stamped']],
                                                   dtype=float).reshape(-1, 2)
        tmp = out + '.tmp.npz'
        np.savez(tmp, **arrays)
        os.replace(tmp, out)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) not in (2, 3):
        print(__doc__.split('\n\n')[1], file=sys.stderr)
        return 2
    out, duration = argv[0], float(argv[1])
    stamped_topic = argv[2] if len(argv) == 3 else DEFAULT_STAMPED_TOPIC
    rospy.init_node('bench_latency_probe', disable_signals=True)
    while not rospy.has_param(f'{params.NAMESPACE}/ros/topics'):   # the launch files load it
        time.sleep(0.1)
    probe = LatencyProbe(duration, stamped_topic)
    try:
        probe.run(out)
    finally:
        rospy.signal_shutdown('latency probe done')
    return 0


if __name__ == '__main__':
    sys.exit(main())
