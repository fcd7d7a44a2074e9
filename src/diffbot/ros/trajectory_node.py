"""The trajectory node: the reference as a latched nav_msgs/Path, and world -> odom.

Parameters: /diffbot/trajectory (a config/trajectories/*.yaml file as loaded by the launch file),
/diffbot/ros (topics, frames, ``trajectory.path_step``).
Publishes: the reference path (latched, frame ``world``, one pose every path_step metres facing
along the path); the static transform world -> odom, the trajectory's start pose (the robot
starts there, and odom's origin is the robot's start; see diffbot.ros.frames).
"""
from __future__ import annotations

import rospy
import tf2_ros
from nav_msgs.msg import Path

from diffbot.ros import convert, params, plant_convert
from diffbot.ros.runner import run_node
from diffbot.ros.watchdog import publisher
from diffbot.trajectory import Trajectory, TrajectoryConfig, trajectory_from_config


def load_trajectory() -> Trajectory:
    """The trajectory under /diffbot/trajectory (the paper's by default)."""
    return trajectory_from_config(params.load(TrajectoryConfig, 'trajectory'))


class TrajectoryNode:
    def __init__(self):
        ros = params.load_ros_config()
        self.trajectory = load_trajectory()
        samples = self.trajectory.sampled(ros.trajectory.path_step)
        self.path_pub = publisher(ros.topics.reference_path, Path, queue_size=1, latch=True)
        self.path_pub.publish(convert.path_from_samples(samples, 0.0, ros.frames.world))
        self.static_tf = tf2_ros.StaticTransformBroadcaster()
        self.static_tf.sendTransform(plant_convert.transform_from_pose(
            0.0, self.trajectory.start_pose(), ros.frames.world, ros.frames.odom))
        rospy.loginfo(f'reference path: {self.trajectory.length:.3f} m, {len(samples.x)} poses, '
                      f'about {self.trajectory.duration:.1f} s at the speed profile; starts at '
                      f'{self.trajectory.start_pose()}')


def main() -> None:
    run_node('trajectory', TrajectoryNode)
