"""Messages <-> core types, in one place.

Frames and conventions (REP-103, REP-105, REP-145):
- Estimates are nav_msgs/Odometry with the pose in ``odom`` and the twist in ``base_link``
  (the child frame). The planar state fills x, y and yaw; z, roll and pitch are known to be zero
  (the robot stands on the floor) and carry the small ``planar_variance``, so that consumers
  expecting full-rank 6x6 covariances (rviz, robot_localization) get one.
- Covariances are 6x6, row-major, over (x, y, z, roll, pitch, yaw) for the pose and
  (vx, vy, vz, wx, wy, wz) for the twist.
- IMU messages are in the IMU's own frame (imu_link); a -1 in a covariance's first element
  marks the quantity as absent, an all-zero covariance as unknown.
- Joint states name the wheels ``left_wheel_joint`` and ``right_wheel_joint``, in any order;
  position in rad, velocity in rad/s.

A message that cannot be turned into a core value raises ``RejectedMessage`` with a short
``reason`` (the key nodes count rejections under) and a sentence for the log.

The estimators take the sensors' messages as serialised bytes, decoded by diffbot.ros.wire.
"""
from __future__ import annotations

import math
from typing import Optional, Sequence

import numpy as np
import rospy
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, TransformStamped, Twist, Vector3Stamped
from nav_msgs.msg import Odometry, Path
from sensor_msgs.msg import Imu, JointState

from diffbot.kinematics import yaw_from_quaternion
from diffbot.trajectory import ReferencePoint, ReferenceSamples, TrackingError
from diffbot.types import BodyTwist, Estimate, GroundTruth, ImuSample, Pose2D, WheelAngles

LEFT_WHEEL_JOINT = 'left_wheel_joint'
RIGHT_WHEEL_JOINT = 'right_wheel_joint'

#: Indices of x, y and yaw in a 6x6 pose covariance; of vx and wz in a twist covariance.
POSE_INDICES = (0, 1, 5)
TWIST_INDICES = (0, 5)

#: Variance given to z, roll, pitch (and vy, vz, wx, wy) of a planar robot: m^2 or rad^2.
PLANAR_VARIANCE = 1e-9


class RejectedMessage(ValueError):
    """A message that is not turned into a core value. reason: short key to count it under."""

    def __init__(self, reason: str, detail: str):
        super().__init__(f'{reason}: {detail}')
        self.reason = reason
        self.detail = detail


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


# ----------------------------------------------------------------------------- wheels
def wheel_angles_from_joint_state(msg: JointState) -> WheelAngles:
    """sensor_msgs/JointState -> WheelAngles, the wheels found by name in any order.

    Rejected (reason): 'missing_joint' when either wheel's name is absent, 'length_mismatch' when
    there are fewer positions than names.
    """
    names = list(msg.name)
    try:
        i_left, i_right = names.index(LEFT_WHEEL_JOINT), names.index(RIGHT_WHEEL_JOINT)
    except ValueError:
        raise RejectedMessage('missing_joint', f'joint names {names} lack {LEFT_WHEEL_JOINT} '
                                               f'and/or {RIGHT_WHEEL_JOINT}') from None
    if len(msg.position) != len(names):
        raise RejectedMessage('length_mismatch', f'{len(names)} joint names but '
                                                 f'{len(msg.position)} positions')
    return WheelAngles(stamp_to_sec(msg.header.stamp), float(msg.position[i_left]),
                       float(msg.position[i_right]))


def joint_state_from_wheels(angles: WheelAngles,
                            velocities: Optional[tuple[float, float]] = None) -> JointState:
    """WheelAngles (rad) and optional wheel rates (left, right; rad/s) -> sensor_msgs/JointState."""
    msg = JointState()
    msg.header.stamp = sec_to_stamp(angles.stamp)
    msg.name = [LEFT_WHEEL_JOINT, RIGHT_WHEEL_JOINT]
    msg.position = [angles.left, angles.right]
    msg.velocity = list(velocities) if velocities is not None else []
    return msg


# ----------------------------------------------------------------------------- IMU
def _cov3_from_msg(values: Sequence[float]) -> Optional[np.ndarray]:
    """A REP-145 3x3 covariance, or None when marked absent (-1) or unknown (all zero)."""
    if values[0] == -1.0 or not any(values):
        return None
    return np.array(values, dtype=float).reshape(3, 3)


def _cov3_to_msg(cov: Optional[np.ndarray], absent: bool = False) -> list:
    if absent:
        return [-1.0] + [0.0] * 8
    return [0.0] * 9 if cov is None else [float(c) for c in np.asarray(cov, dtype=float).reshape(9)]


def imu_sample_from_msg(msg: Imu) -> ImuSample:
    """sensor_msgs/Imu -> ImuSample, in the IMU's frame (the mount is the estimator's business).

    Rejected (reason): 'no_angular_velocity' when the message marks its rates absent.
    """
    o, w, a = msg.orientation, msg.angular_velocity, msg.linear_acceleration
    return _imu_sample(stamp_to_sec(msg.header.stamp), (o.x, o.y, o.z, o.w), msg.orientation_covariance,
                       (w.x, w.y, w.z), msg.angular_velocity_covariance, (a.x, a.y, a.z),
                       msg.linear_acceleration_covariance)


def _check_rate(rate_cov: Sequence[float]) -> None:
    if rate_cov[0] == -1.0:
        raise RejectedMessage('no_angular_velocity', 'the IMU message marks its angular velocity '
                                                     'as absent (covariance[0] = -1)')


def _imu_sample(stamp: float, orientation: Sequence[float], orientation_cov: Sequence[float],
                rate: Sequence[float], rate_cov: Sequence[float], acceleration: Sequence[float],
                acceleration_cov: Sequence[float]) -> ImuSample:
    """The fields of one sensor_msgs/Imu -> ImuSample; see imu_sample_from_msg."""
    _check_rate(rate_cov)
    has_orientation = orientation_cov[0] != -1.0 and any(orientation)
    return ImuSample(
        stamp=stamp,
        angular_velocity=np.array(rate, dtype=float),
        angular_velocity_cov=_cov3_from_msg(rate_cov),
        orientation=np.array(orientation, dtype=float) if has_orientation else None,
        orientation_cov=_cov3_from_msg(orientation_cov) if has_orientation else None,
        linear_acceleration=np.array(acceleration, dtype=float) if acceleration_cov[0] != -1.0 else None)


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


def body_twist_from_odometry(msg: Odometry) -> BodyTwist:
    """nav_msgs/Odometry (another base's wheel odometry) -> its twist: forward speed (m/s), yaw
    rate (rad/s) and their covariance (entries x,x / x,yaw / yaw,yaw of the 6x6), at its stamp."""
    c = msg.twist.covariance
    cov = np.array([[c[0], c[5]], [c[30], c[35]]], dtype=float)
    t = msg.twist.twist
    return BodyTwist(stamp_to_sec(msg.header.stamp), float(t.linear.x), float(t.angular.z), cov)


def pose_with_covariance_from_estimate(est: Estimate, frame_id: str,
                                       planar_variance: float = PLANAR_VARIANCE) -> PoseWithCovarianceStamped:
    """An estimate as robot_pose_ekf's odom_combined: geometry_msgs/PoseWithCovarianceStamped."""
    odom = odometry_from_estimate(est, frame_id, '', planar_variance)
    msg = PoseWithCovarianceStamped()
    msg.header = odom.header
    msg.pose = odom.pose
    return msg


def twist_from_body_twist(cmd: BodyTwist) -> Twist:
    msg = Twist()
    msg.linear.x = float(cmd.v)
    msg.angular.z = float(cmd.omega)
    return msg


# ----------------------------------------------------------------------------- odometry
def _planar_covariance(small: np.ndarray, indices: Sequence[int], planar_variance: float) -> list:
    """A 6x6 covariance, row-major: ``small`` (made symmetric) at rows and columns ``indices``,
    ``planar_variance`` on the rest of the diagonal, zero elsewhere."""
    small = np.asarray(small, dtype=float).tolist()
    cov6 = [0.0] * 36
    cov6[::7] = [float(planar_variance)] * 6
    for a, i in enumerate(indices):
        for b, j in enumerate(indices):
            cov6[6 * i + j] = 0.5 * (small[a][b] + small[b][a])
    return cov6


def odometry_from_estimate(est: Estimate, frame_id: str = 'odom', child_frame_id: str = 'base_link',
                           planar_variance: float = PLANAR_VARIANCE, msg: Optional[Odometry] = None) -> Odometry:
    """Estimate -> nav_msgs/Odometry: pose (x, y, theta) in frame_id, twist (v, omega) in the child.

    msg: an Odometry to fill in instead of a new one (every field this sets is set again; a node
    publishing at a high rate reuses one, rospy serialises it in publish)."""
    msg = Odometry() if msg is None else msg
    msg.header.stamp = sec_to_stamp(est.stamp)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    _fill_pose(msg, Pose2D(est.x, est.y, est.theta), est.v, est.omega)
    msg.pose.covariance = _planar_covariance(est.pose_cov, POSE_INDICES, planar_variance)
    msg.twist.covariance = _planar_covariance(est.twist_cov, TWIST_INDICES, planar_variance)
    return msg


def odometry_from_ground_truth(truth: GroundTruth, frame_id: str = 'odom',
                               child_frame_id: str = 'base_link_truth') -> Odometry:
    """GroundTruth -> nav_msgs/Odometry with zero covariance (the truth is exact)."""
    msg = Odometry()
    msg.header.stamp = sec_to_stamp(truth.stamp)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    v = truth.v if math.isfinite(truth.v) else 0.0
    omega = truth.omega if math.isfinite(truth.omega) else 0.0
    _fill_pose(msg, truth.pose, v, omega)
    return msg


def _fill_pose(msg: Odometry, pose: Pose2D, v: float, omega: float) -> None:
    p = msg.pose.pose
    p.position.x, p.position.y, p.position.z = float(pose.x), float(pose.y), 0.0
    q = p.orientation
    q.x, q.y, q.z, q.w = yaw_to_quaternion(pose.theta)
    msg.twist.twist.linear.x = float(v)
    msg.twist.twist.angular.z = float(omega)


def estimate_from_odometry(msg: Odometry, source: str = '') -> Estimate:
    """nav_msgs/Odometry -> Estimate (planar part only).

    Rejected (reason): 'non_finite' when the pose or twist holds NaN or inf.
    """
    p, q, t = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist
    return planar_estimate(stamp_to_sec(msg.header.stamp), (p.x, p.y, q.x, q.y, q.z, q.w),
                            (t.linear.x, t.angular.z), msg.pose.covariance, msg.twist.covariance,
                            source or msg.child_frame_id)


def planar_estimate(stamp: float, pose: Sequence[float], twist: Sequence[float],
                     pose_cov6: Sequence[float], twist_cov6: Sequence[float], source: str) -> Estimate:
    """The planar Estimate of one Odometry's fields. pose: x, y, and the quaternion x, y, z, w;
    twist: v, omega; the covariances: the message's row-major 6x6 ones."""
    if not all(map(math.isfinite, pose)) or not all(map(math.isfinite, twist)):
        raise RejectedMessage('non_finite', 'the odometry pose or twist holds NaN or inf')
    x, y, qx, qy, qz, qw = map(float, pose)
    return Estimate(stamp=stamp, x=x, y=y, theta=yaw_from_quaternion(qx, qy, qz, qw),
                    v=float(twist[0]), omega=float(twist[1]),
                    pose_cov=_planar_block(pose_cov6, POSE_INDICES),
                    twist_cov=_planar_block(twist_cov6, TWIST_INDICES), source=source)


def _planar_block(cov6: Sequence[float], indices: Sequence[int]) -> np.ndarray:
    """Rows and columns ``indices`` of a row-major 6x6 covariance, as a float array."""
    return np.array([[cov6[6 * i + j] for j in indices] for i in indices], dtype=float)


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


# ----------------------------------------------------------------------------- paths
def pose_stamped(stamp: float, pose: Pose2D, frame_id: str) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = sec_to_stamp(stamp)
    msg.header.frame_id = frame_id
    msg.pose.position.x, msg.pose.position.y = float(pose.x), float(pose.y)
    q = msg.pose.orientation
    q.x, q.y, q.z, q.w = yaw_to_quaternion(pose.theta)
    return msg


def path_from_samples(samples: ReferenceSamples, stamp: float, frame_id: str = 'odom') -> Path:
    """A sampled trajectory -> nav_msgs/Path (each pose facing along the path)."""
    msg = Path()
    msg.header.stamp = sec_to_stamp(stamp)
    msg.header.frame_id = frame_id
    msg.poses = [pose_stamped(stamp, Pose2D(float(x), float(y), float(th)), frame_id)
                 for x, y, th in zip(samples.x, samples.y, samples.theta)]
    return msg


def pose_stamped_from_reference(point: ReferencePoint, stamp: float, frame_id: str = 'odom'
                                ) -> PoseStamped:
    return pose_stamped(stamp, point.pose, frame_id)


def tracking_error_msg(error: TrackingError, stamp: float) -> Vector3Stamped:
    """TrackingError -> geometry_msgs/Vector3Stamped.

    x: along-track error, m (ahead of the reference positive); y: cross-track error, m (left of the
    path positive); z: heading error, rad. The components are in the reference point's path frame,
    which is no TF frame: header.frame_id is left empty.
    """
    msg = Vector3Stamped()
    msg.header.stamp = sec_to_stamp(stamp)
    msg.vector.x, msg.vector.y, msg.vector.z = float(error.along), float(error.cross), float(error.heading)
    return msg
