"""The simulated or emulated robot's ground truth: /ground_truth/odom, its TF and
/ground_truth/path (the simulated plant and the emulated hardware publish it; the robot has none)."""
from __future__ import annotations


import tf2_ros
from nav_msgs.msg import Odometry, Path

from diffbot.ros import frames
from diffbot.ros.plant_convert import odometry_from_ground_truth, transform_from_pose
from diffbot.ros.path_trail import PathTrail
from diffbot.ros.watchdog import publisher
from diffbot.types import GroundTruth, Pose2D


class GroundTruthPublisher:
    """/ground_truth/odom (and TF odom -> base_link_truth) at ground_truth_rate, and
    /ground_truth/path twice a second, of a simulated robot started at ``start`` (world)."""

    PATH_PERIOD = 0.5      # s between path messages

    def __init__(self, ros, start: Pose2D):
        plant = ros.plant
        self.frames = ros.frames
        self.start = start
        self.period = 1.0 / plant.ground_truth_rate
        self.pub = publisher(ros.topics.ground_truth, Odometry, queue_size=plant.queue_size)
        self.path_pub = publisher(ros.topics.ground_truth_path, Path, queue_size=2)
        self.tf = tf2_ros.TransformBroadcaster()
        self._path = PathTrail(plant.path_spacing, plant.path_poses)
        self._next = 0.0
        self._next_path = 0.0

    def maybe_publish(self, truth: GroundTruth, offset: float) -> None:
        """Publish if due; truth in the simulator's world and time, offset: ROS time of t = 0."""
        if truth.stamp < self._next:
            return
        self._next += self.period
        if self._next <= truth.stamp:          # fell behind: no burst to catch up
            self._next = truth.stamp + self.period
        truth = frames.truth_in(self.start, truth)
        stamp = truth.stamp + offset
        f = self.frames
        self.pub.publish(odometry_from_ground_truth(
            GroundTruth(stamp, truth.pose, truth.v, truth.omega, truth.v_left, truth.v_right),
            f.odom, f.ground_truth))
        self.tf.sendTransform(transform_from_pose(stamp, truth.pose, f.odom, f.ground_truth))
        self._path.add(truth.pose)
        if truth.stamp >= self._next_path:
            self._next_path = truth.stamp + self.PATH_PERIOD
            self.path_pub.publish(self._path.message(stamp, f.odom))
