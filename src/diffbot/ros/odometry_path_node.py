"""The odometry path node: nav_msgs/Odometry topics drawn as nav_msgs/Path, for rviz.

Private parameter ``~topics`` (a list of nav_msgs/Odometry topics; default both estimates and
the ground truth of /diffbot/ros/topics). Each is drawn on ``<topic>/path`` in the frame of its
messages (odom), a pose every ``paths.spacing`` m (config/ros.yaml), published every
``paths.period`` s of ROS time while someone listens. A stamp that jumps back by more than
CLOCK_JUMP s (a bag played again) starts that path over. playback.launch runs it.
"""
from __future__ import annotations

import threading

import rospy
from nav_msgs.msg import Odometry, Path

from diffbot.ros import convert, params
from diffbot.ros.path_trail import PathTrail
from diffbot.ros.runner import run_node
from diffbot.ros.watchdog import publisher

CLOCK_JUMP = 1.0           # s


class OdometryPath:
    """One topic's path: ``add`` each message, ``publish`` it when someone listens."""

    def __init__(self, topic: str, config: params.PathNodeConfig):
        self.trail = PathTrail(config.spacing, config.poses)
        self.pub = publisher(f'{topic}/path', Path, queue_size=2)
        self.frame = ''
        self.stamp = -float('inf')
        self.changed = False
        self.lock = threading.Lock()
        rospy.Subscriber(topic, Odometry, self.add, queue_size=50)

    def add(self, msg: Odometry) -> None:
        est = convert.estimate_from_odometry(msg)
        with self.lock:
            if est.stamp < self.stamp - CLOCK_JUMP:
                self.trail.clear()
            self.stamp = est.stamp
            self.frame = msg.header.frame_id
            self.changed = self.trail.add(est.pose) or self.changed

    def publish(self, now: float) -> None:
        with self.lock:
            if not (self.changed and self.pub.get_num_connections()):
                return
            self.changed = False
            msg = self.trail.message(now, self.frame)
        self.pub.publish(msg)


class OdometryPathNode:
    def __init__(self):
        ros = params.load_ros_config()
        t = ros.topics
        topics = rospy.get_param('~topics', [t.ekf, t.dead_reckoning, t.ground_truth])
        if not (isinstance(topics, list) and all(isinstance(x, str) and x for x in topics)):
            raise ValueError(f'{rospy.resolve_name("~topics")}: expected a list of topic names, got {topics!r}')
        self.paths = [OdometryPath(rospy.resolve_name(topic), ros.paths) for topic in topics]
        self.timer = rospy.Timer(rospy.Duration(ros.paths.period), self.on_timer)
        rospy.loginfo(f'drawing {", ".join(p.pub.resolved_name for p in self.paths)}')

    def on_timer(self, event) -> None:
        try:
            for path in self.paths:
                path.publish(rospy.get_time())
        except rospy.ROSException:           # publishing while shutting down
            pass


def main() -> None:
    run_node('odometry_path', OdometryPathNode)
