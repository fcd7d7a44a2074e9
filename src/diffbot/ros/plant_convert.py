"""Messages <-> core types on the plant's side: what the robot (and the simulated or emulated
plant) publishes and takes, with stamps and planar rotations.

Frames and conventions (REP-103, REP-105, REP-145):
- Joint states name the wheels ``left_wheel_joint`` and ``right_wheel_joint``; position in rad,
  velocity in rad/s.
- IMU messages are in the IMU's own frame (imu_link); a -1 in a covariance's first element
  marks the quantity as absent, an all-zero covariance as unknown.
- cmd_vel is an unstamped geometry_msgs/Twist: linear.x (m/s) and angular.z (rad/s).
- The ground truth is nav_msgs/Odometry with the pose in ``odom`` and the twist in its child
  frame, zero covariance; planar poses fill x, y and the yaw quaternion.

The controller side's conversions (sensor messages into readings, estimates, paths, the
tracking error) are diffbot.ros.convert, which builds on these. This module imports nothing
beyond rospy, numpy (which rospy loads anyway) and the message packages, so that the Raspberry
Pi's nodes stay small.
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np
import rospy
from geometry_msgs.msg import PoseStamped, TransformStamped, Twist
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu, JointState

from diffbot.kinematics import yaw_from_quaternion
from diffbot.types import BodyTwist, GroundTruth, ImuSample, Pose2D, WheelAngles

LEFT_WHEEL_JOINT = 'left_wheel_joint'
RIGHT_WHEEL_JOINT = 'right_wheel_joint'


# ----------------------------------------------------------------------------- time and angles
def stamp_to_sec(stamp) -> float:
    """rospy.Time (or Duration) -> float seconds."""
    return stamp.secs + stamp.nsecs * 1e-9


def sec_to_stamp(t: float) -> rospy.Time:
    """Float seconds -> rospy.Time; rejects negative or non-finite times."""
    if not (math.isfinite(t) and t >= 0.0):
        raise ValueError(f'a ROS time must be finite and not negative, got {t!r}')
    return rospy.Time.from_sec(t)


def yaw_to_quaternion(theta: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by theta (rad) about z."""
    return 0.0, 0.0, math.sin(0.5 * theta), math.cos(0.5 * theta)


def quaternion_to_yaw(q) -> float:
    """Heading (rad, about z) of a geometry_msgs/Quaternion."""
    return yaw_from_quaternion(q.x, q.y, q.z, q.w)


# ----------------------------------------------------------------------------- sensors
def joint_state_from_wheels(angles: WheelAngles,
                            velocities: Optional[tuple[float, float]] = None) -> JointState:
    """WheelAngles (rad) and optional wheel rates (left, right; rad/s) -> sensor_msgs/JointState."""
    msg = JointState()
    msg.header.stamp = sec_to_stamp(angles.stamp)
    msg.name = [LEFT_WHEEL_JOINT, RIGHT_WHEEL_JOINT]
    msg.position = [angles.left, angles.right]
    msg.velocity = list(velocities) if velocities is not None else []
    return msg


def _cov3_to_msg(cov: Optional[np.ndarray], absent: bool = False) -> list:
    """A 3x3 covariance as a REP-145 field: row-major, [-1, 0, ...] when ``absent``, zeros when
    None (unknown)."""
    if absent:
        return [-1.0] + [0.0] * 8
    return [0.0] * 9 if cov is None else [float(c) for c in np.asarray(cov, dtype=float).reshape(9)]


def imu_msg_from_sample(sample: ImuSample, frame_id: str = 'imu_link') -> Imu:
    """ImuSample -> sensor_msgs/Imu (REP-145: absent orientation and acceleration marked -1)."""
    msg = Imu()
    msg.header.stamp = sec_to_stamp(sample.stamp)
    msg.header.frame_id = frame_id
    w = sample.angular_velocity
    msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = (float(v) for v in w)
    msg.angular_velocity_covariance = _cov3_to_msg(sample.angular_velocity_cov)
    if sample.orientation is None:
        msg.orientation_covariance = _cov3_to_msg(None, absent=True)
    else:
        o = msg.orientation
        o.x, o.y, o.z, o.w = (float(v) for v in sample.orientation)
        msg.orientation_covariance = _cov3_to_msg(sample.orientation_cov)
    if sample.linear_acceleration is None:
        msg.linear_acceleration_covariance = _cov3_to_msg(None, absent=True)
    else:
        a = msg.linear_acceleration
        a.x, a.y, a.z = (float(v) for v in sample.linear_acceleration)
    return msg


# ----------------------------------------------------------------------------- commands
def body_twist_from_twist(msg: Twist, stamp: float) -> BodyTwist:
    """geometry_msgs/Twist (cmd_vel, unstamped) -> BodyTwist stamped with the receiver's ``stamp``.

    Only linear.x (m/s) and angular.z (rad/s) mean anything to a differential drive; values are
    passed as they are (NaN included), for the receiver to judge.
    """
    return BodyTwist(stamp, float(msg.linear.x), float(msg.angular.z))


def twist_from_body_twist(cmd: BodyTwist) -> Twist:
    msg = Twist()
    msg.linear.x = float(cmd.v)
    msg.angular.z = float(cmd.omega)
    return msg


# ----------------------------------------------------------------------------- poses
def fill_odometry_pose(msg: Odometry, pose: Pose2D, v: float, omega: float) -> None:
    """Set an Odometry's planar pose (x, y, yaw; m, rad) and twist (v, m/s; omega, rad/s)."""
    p = msg.pose.pose
    p.position.x, p.position.y, p.position.z = float(pose.x), float(pose.y), 0.0
    q = p.orientation
    q.x, q.y, q.z, q.w = yaw_to_quaternion(pose.theta)
    msg.twist.twist.linear.x = float(v)
    msg.twist.twist.angular.z = float(omega)


def odometry_from_ground_truth(truth: GroundTruth, frame_id: str = 'odom',
                               child_frame_id: str = 'base_link_truth') -> Odometry:
    """GroundTruth -> nav_msgs/Odometry with zero covariance (the truth is exact)."""
    msg = Odometry()
    msg.header.stamp = sec_to_stamp(truth.stamp)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    v = truth.v if math.isfinite(truth.v) else 0.0
    omega = truth.omega if math.isfinite(truth.omega) else 0.0
    fill_odometry_pose(msg, truth.pose, v, omega)
    return msg


def transform_from_pose(stamp: float, pose: Pose2D, frame_id: str, child_frame_id: str
                        ) -> TransformStamped:
    """A planar pose as the TF transform frame_id -> child_frame_id."""
    tf = TransformStamped()
    tf.header.stamp = sec_to_stamp(stamp)
    tf.header.frame_id = frame_id
    tf.child_frame_id = child_frame_id
    tf.transform.translation.x, tf.transform.translation.y = float(pose.x), float(pose.y)
    r = tf.transform.rotation
    r.x, r.y, r.z, r.w = yaw_to_quaternion(pose.theta)
    return tf


def pose_stamped(stamp: float, pose: Pose2D, frame_id: str) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = sec_to_stamp(stamp)
    msg.header.frame_id = frame_id
    msg.pose.position.x, msg.pose.position.y = float(pose.x), float(pose.y)
    q = msg.pose.orientation
    q.x, q.y, q.z, q.w = yaw_to_quaternion(pose.theta)
    return msg
