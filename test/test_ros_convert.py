"""Messages <-> core types: names by joint, REP-145 absent markers, 6x6 covariance layout, frames."""
import io
import math

import numpy as np
import pytest
import rospy
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu, JointState

from diffbot.ros import convert
from diffbot.trajectory import Trajectory, TrackingError
from diffbot.types import BodyTwist, Estimate, GroundTruth, ImuSample, Pose2D, WheelAngles


def joint_state(names, positions, stamp=12.5):
    msg = JointState()
    msg.header.stamp = rospy.Time.from_sec(stamp)
    msg.name = list(names)
    msg.position = list(positions)
    return msg


def test_joint_state_wheels_are_found_by_name_in_any_order():
    forward = convert.wheel_angles_from_joint_state(
        joint_state(['left_wheel_joint', 'right_wheel_joint'], [1.0, 2.0]))
    swapped = convert.wheel_angles_from_joint_state(
        joint_state(['caster', 'right_wheel_joint', 'left_wheel_joint'], [9.0, 2.0, 1.0]))
    assert (forward.left, forward.right) == (1.0, 2.0)
    assert (swapped.left, swapped.right) == (1.0, 2.0)
    assert swapped.stamp == pytest.approx(12.5, abs=1e-9)


def test_joint_state_missing_wheel_name_is_rejected_with_its_reason():
    with pytest.raises(convert.RejectedMessage) as info:
        convert.wheel_angles_from_joint_state(joint_state(['left_wheel_joint', 'rear'], [1.0, 2.0]))
    assert info.value.reason == 'missing_joint'
    assert 'right_wheel_joint' in str(info.value)


def test_joint_state_with_fewer_positions_than_names_is_rejected():
    with pytest.raises(convert.RejectedMessage) as info:
        convert.wheel_angles_from_joint_state(
            joint_state(['left_wheel_joint', 'right_wheel_joint'], [1.0]))
    assert info.value.reason == 'length_mismatch'


def test_joint_state_round_trip_keeps_angles_rates_and_stamp():
    angles = WheelAngles(3.25, -0.5, 0.75)
    msg = convert.joint_state_from_wheels(angles, (-1.0, 1.5))
    assert list(msg.velocity) == [-1.0, 1.5]
    back = convert.wheel_angles_from_joint_state(msg)
    assert (back.left, back.right) == (angles.left, angles.right)
    assert back.stamp == pytest.approx(angles.stamp, abs=1e-9)


def test_imu_without_orientation_is_marked_absent_and_read_back_as_none():
    sample = ImuSample(2.0, np.array([0.0, 0.0, -0.3]), np.diag([1e-4, 1e-4, 4e-6]))
    msg = convert.imu_msg_from_sample(sample, 'imu_link')
    assert msg.orientation_covariance[0] == -1.0
    assert msg.linear_acceleration_covariance[0] == -1.0
    assert msg.header.frame_id == 'imu_link'
    back = convert.imu_sample_from_msg(msg)
    assert back.orientation is None and back.linear_acceleration is None
    np.testing.assert_array_equal(back.angular_velocity, sample.angular_velocity)
    np.testing.assert_allclose(back.angular_velocity_cov, sample.angular_velocity_cov)


def test_imu_with_orientation_and_unknown_covariance():
    msg = Imu()
    msg.header.stamp = rospy.Time.from_sec(1.0)
    msg.orientation.z, msg.orientation.w = math.sin(0.25), math.cos(0.25)
    msg.angular_velocity.z = 0.1
    back = convert.imu_sample_from_msg(msg)
    np.testing.assert_allclose(back.orientation, [0.0, 0.0, math.sin(0.25), math.cos(0.25)])
    assert back.angular_velocity_cov is None          # all zero: unknown, not "exact"
    assert back.orientation_cov is None


def test_imu_marking_angular_velocity_absent_is_rejected():
    msg = Imu()
    msg.angular_velocity_covariance = [-1.0] + [0.0] * 8
    with pytest.raises(convert.RejectedMessage) as info:
        convert.imu_sample_from_msg(msg)
    assert info.value.reason == 'no_angular_velocity'


def test_twist_carries_v_and_omega_and_passes_nan_on():
    msg = Twist()
    msg.linear.x, msg.angular.z = 0.2, -0.4
    cmd = convert.body_twist_from_twist(msg, 7.0)
    assert (cmd.stamp, cmd.v, cmd.omega) == (7.0, 0.2, -0.4)
    msg.linear.x = float('nan')
    assert math.isnan(convert.body_twist_from_twist(msg, 7.0).v)
    back = convert.twist_from_body_twist(BodyTwist(0.0, 0.1, 0.3))
    assert (back.linear.x, back.angular.z, back.linear.y) == (0.1, 0.3, 0.0)


def make_estimate():
    pose_cov = np.array([[4e-4, 1e-5, 2e-5], [1e-5, 9e-4, -3e-5], [2e-5, -3e-5, 1e-3]])
    twist_cov = np.array([[1e-4, 5e-6], [5e-6, 2e-3]])
    return Estimate(5.5, 0.3, -0.2, 2.5, 0.18, 0.4, pose_cov, twist_cov, 'ekf')


def test_odometry_places_planar_covariance_in_the_6x6_layout():
    est = make_estimate()
    msg = convert.odometry_from_estimate(est, 'odom', 'base_link')
    assert (msg.header.frame_id, msg.child_frame_id) == ('odom', 'base_link')
    P = np.array(msg.pose.covariance).reshape(6, 6)
    T = np.array(msg.twist.covariance).reshape(6, 6)
    # (x, y, z, roll, pitch, yaw): x, y at 0, 1; yaw at 5.
    assert P[0, 0] == est.pose_cov[0, 0] and P[1, 1] == est.pose_cov[1, 1]
    assert P[5, 5] == est.pose_cov[2, 2] and P[0, 5] == P[5, 0] == est.pose_cov[0, 2]
    assert P[1, 5] == est.pose_cov[1, 2]
    # (vx, vy, vz, wx, wy, wz): v at 0, omega at 5.
    assert T[0, 0] == est.twist_cov[0, 0] and T[5, 5] == est.twist_cov[1, 1]
    assert T[0, 5] == est.twist_cov[0, 1]
    # The planar constraint: z, roll, pitch small but positive, so the 6x6 stays positive definite.
    for i in (2, 3, 4):
        assert 0.0 < P[i, i] <= 1e-6 and 0.0 < T[i, i] <= 1e-6
    assert np.all(np.linalg.eigvalsh(P) > 0) and np.all(np.linalg.eigvalsh(T) > 0)


def test_odometry_round_trip_keeps_the_estimate():
    est = make_estimate()
    back = convert.estimate_from_odometry(convert.odometry_from_estimate(est), 'ekf')
    assert (back.x, back.y, back.v, back.omega) == (est.x, est.y, est.v, est.omega)
    assert back.theta == pytest.approx(est.theta, abs=1e-12)
    assert back.stamp == pytest.approx(est.stamp, abs=1e-9)
    np.testing.assert_allclose(back.pose_cov, est.pose_cov)
    np.testing.assert_allclose(back.twist_cov, est.twist_cov)


def test_heading_past_pi_comes_back_wrapped():
    est = Estimate(1.0, 0.0, 0.0, 3.5, 0.0, 0.0)
    back = convert.estimate_from_odometry(convert.odometry_from_estimate(est))
    assert back.theta == pytest.approx(3.5 - 2 * math.pi, abs=1e-12)


def test_odometry_with_nan_pose_is_rejected():
    msg = convert.odometry_from_estimate(make_estimate())
    msg.pose.pose.position.x = float('nan')
    with pytest.raises(convert.RejectedMessage) as info:
        convert.estimate_from_odometry(msg)
    assert info.value.reason == 'non_finite'


def test_ground_truth_odometry_is_in_its_own_child_frame():
    truth = GroundTruth(3.0, Pose2D(1.0, 2.0, -0.5), v=0.2, omega=0.1)
    msg = convert.odometry_from_ground_truth(truth, 'odom', 'base_link_truth')
    assert msg.child_frame_id == 'base_link_truth'
    assert convert.quaternion_to_yaw(msg.pose.pose.orientation) == pytest.approx(-0.5)
    assert (msg.twist.twist.linear.x, msg.twist.twist.angular.z) == (0.2, 0.1)


def test_transform_carries_the_planar_pose():
    tf = convert.transform_from_pose(4.0, Pose2D(0.5, -0.25, 1.0), 'odom', 'base_link')
    assert (tf.header.frame_id, tf.child_frame_id) == ('odom', 'base_link')
    assert (tf.transform.translation.x, tf.transform.translation.y) == (0.5, -0.25)
    assert convert.quaternion_to_yaw(tf.transform.rotation) == pytest.approx(1.0)


def test_path_follows_the_sampled_trajectory():
    trajectory = Trajectory([(0.0, 0.0), (0.0, 1.0), (1.0, 0.0)])
    samples = trajectory.sampled(0.05)
    path = convert.path_from_samples(samples, 1.0, 'odom')
    assert len(path.poses) == len(samples.x)
    assert path.header.frame_id == 'odom'
    first, last = path.poses[0].pose, path.poses[-1].pose
    assert (first.position.x, first.position.y) == pytest.approx((0.0, 0.0), abs=1e-9)
    assert (last.position.x, last.position.y) == pytest.approx((1.0, 0.0), abs=1e-6)
    assert convert.quaternion_to_yaw(first.orientation) == pytest.approx(trajectory.start_pose().theta)


def test_tracking_error_components():
    msg = convert.tracking_error_msg(TrackingError(0.01, -0.02, 0.3), 2.0)
    assert (msg.vector.x, msg.vector.y, msg.vector.z) == (0.01, -0.02, 0.3)


def test_negative_time_cannot_become_a_stamp():
    with pytest.raises(ValueError, match='not negative'):
        convert.sec_to_stamp(-1.0)


# ----------------------------------------------------------------------------- from bytes
def serialised(msg) -> bytes:
    buf = io.BytesIO()
    msg.serialize(buf)
    return buf.getvalue()


def imu_messages():
    """Imu messages as the plant sends them and the REP-145 variants: orientation absent or
    unknown, acceleration absent, NaN, another frame."""
    rng = np.random.default_rng(3)
    full = ImuSample(1700000000.123456789, rng.normal(size=3), np.diag(rng.uniform(1e-5, 1e-3, 3)),
                     np.array([0.0, 0.0, math.sin(0.2), math.cos(0.2)]), np.diag([1e-3, 1e-3, 2e-3]),
                     rng.normal(size=3))
    yield convert.imu_msg_from_sample(full, 'imu_link')
    yield convert.imu_msg_from_sample(ImuSample(2.5, np.array([0.0, 0.0, -0.3])), 'a_much_longer_frame')
    msg = convert.imu_msg_from_sample(full)
    msg.orientation_covariance = [0.0] * 9
    msg.angular_velocity.y = float('nan')
    yield msg
    msg = convert.imu_msg_from_sample(full)
    msg.orientation.x = msg.orientation.y = msg.orientation.z = msg.orientation.w = 0.0
    yield msg


def same_sample(a: ImuSample, b: ImuSample) -> None:
    assert a.stamp == b.stamp
    for field in ('angular_velocity', 'angular_velocity_cov', 'orientation', 'orientation_cov',
                  'linear_acceleration'):
        x, y = getattr(a, field), getattr(b, field)
        assert (x is None) == (y is None), field
        if x is not None:
            np.testing.assert_array_equal(x, y)


def same_estimate(a: Estimate, b: Estimate) -> None:
    assert (a.stamp, a.x, a.y, a.theta, a.v, a.omega, a.source) == \
        (b.stamp, b.x, b.y, b.theta, b.v, b.omega, b.source)
    np.testing.assert_array_equal(a.pose_cov, b.pose_cov)
    np.testing.assert_array_equal(a.twist_cov, b.twist_cov)


def odometry_messages():
    """Odometry as the estimators publish it, and with another child frame and a NaN twist
    covariance entry (carried as it is)."""
    est = make_estimate()
    yield convert.odometry_from_estimate(est)
    msg = convert.odometry_from_estimate(est, 'odom', 'a_much_longer_child_frame')
    msg.header.stamp = rospy.Time(1700000000, 987654321)
    msg.twist.covariance = [float('nan')] + list(msg.twist.covariance[1:])
    yield msg


def test_odometry_filled_into_a_used_message_is_the_fresh_one():
    used = convert.odometry_from_estimate(make_estimate(), 'odom', 'base_link')
    other = Estimate(7.25, -1.0, 4.0, -0.5, -0.1, 0.2, np.eye(3) * 1e-2, np.eye(2) * 3e-3, 'ekf')
    again = convert.odometry_from_estimate(other, 'odom', 'base_link', msg=used)
    assert again is used
    assert serialised(again) == serialised(convert.odometry_from_estimate(other, 'odom', 'base_link'))
