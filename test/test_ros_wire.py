"""The sensors' serialised messages decode into the readings their message objects give: the
contract's fixed layout read with struct, anything else through genpy, the same either way."""
import math
import struct

import numpy as np
import pytest
import rospy
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu, JointState

from diffbot.estimation import records
from diffbot.estimation.records import ODOMETRY
from diffbot.ros import convert, wire
from test_ros_convert import imu_messages, joint_state, make_estimate, serialised


def decoded(decoder, raw, md5sum):
    r = records.readings(1)
    out = decoder(raw, md5sum, r[0])
    return r, out


def message_path_imu(raw):
    """The reading of an Imu through its message object (convert.imu_sample_from_msg)."""
    return records.reading_of(convert.imu_sample_from_msg(Imu().deserialize(raw)))


def _frame_not_utf8(raw: bytes) -> bytes:
    raw = bytearray(raw)
    raw[16] = 0xff                                  # first byte of frame_id
    assert wire._fixed(bytes(raw), wire._IMU_BODY) is None
    return bytes(raw)


@pytest.mark.parametrize('msg', list(imu_messages()))
def test_an_imu_message_decodes_into_the_reading_of_its_message_object(msg):
    raw = serialised(msg)
    assert wire._fixed(raw, wire._IMU_BODY) is not None             # the fixed layout, not genpy
    for data in (raw, _frame_not_utf8(raw)):                        # then genpy
        r, (frame_id, values) = decoded(wire.imu, data, Imu._md5sum)
        assert r.tobytes() == message_path_imu(data).tobytes()
        assert frame_id == Imu().deserialize(data).header.frame_id
    w, a, o = msg.angular_velocity, msg.linear_acceleration, msg.orientation
    np.testing.assert_array_equal(values, (w.x, w.y, w.z, a.x, a.y, a.z, o.x, o.y, o.z, o.w))


def test_an_imu_message_is_rejected_for_absent_rates_another_type_and_cut_off_bytes():
    msg = next(imu_messages())
    msg.angular_velocity_covariance = [-1.0] + [0.0] * 8
    for raw in (serialised(msg), _frame_not_utf8(serialised(msg))):
        with pytest.raises(convert.RejectedMessage) as info:
            decoded(wire.imu, raw, Imu._md5sum)
        assert info.value.reason == 'no_angular_velocity'
    with pytest.raises(convert.RejectedMessage) as info:
        decoded(wire.imu, serialised(msg), Twist._md5sum)
    assert info.value.reason == 'wrong_type'
    for raw in (serialised(msg)[:-8], b'', b'\x00' * 20):
        with pytest.raises(convert.RejectedMessage) as info:
            decoded(wire.imu, raw, Imu._md5sum)
        assert info.value.reason == 'malformed'


@pytest.mark.parametrize('names, positions, velocities', [
    (['left_wheel_joint', 'right_wheel_joint'], [1.25, -2.5], [0.5, 0.25]),      # the contract
    (['left_wheel_joint', 'right_wheel_joint'], [1.25, -2.5], []),
    (['right_wheel_joint', 'left_wheel_joint'], [1.25, -2.5], []),               # other order
    (['caster', 'right_wheel_joint', 'left_wheel_joint'], [9.0, 2.0, 1.0], [0.0, 0.0, 0.0]),
])
def test_a_joint_state_decodes_into_the_reading_of_its_message_object(names, positions, velocities):
    msg = joint_state(names, positions, stamp=1700000000.987654321)
    msg.velocity = velocities
    raw = serialised(msg)
    contract = names == ['left_wheel_joint', 'right_wheel_joint']
    assert (wire._fixed_joint_state(raw) is not None) == contract
    r, _ = decoded(wire.joint_state, raw, JointState._md5sum)
    expected = records.reading_of(convert.wheel_angles_from_joint_state(JointState().deserialize(raw)))
    assert r.tobytes() == expected.tobytes()


def test_a_joint_state_is_rejected_as_the_message_path_rejects_it_and_for_cut_off_bytes():
    for names, positions, reason in ((['left_wheel_joint', 'rear'], [1.0, 2.0], 'missing_joint'),
                                     (['left_wheel_joint', 'right_wheel_joint'], [1.0], 'length_mismatch')):
        with pytest.raises(convert.RejectedMessage) as info:
            decoded(wire.joint_state, serialised(joint_state(names, positions)), JointState._md5sum)
        assert info.value.reason == reason
    raw = serialised(joint_state(['left_wheel_joint', 'right_wheel_joint'], [1.0, 2.0]))
    with pytest.raises(convert.RejectedMessage) as info:
        decoded(wire.joint_state, raw, Imu._md5sum)
    assert info.value.reason == 'wrong_type'
    with pytest.raises(convert.RejectedMessage) as info:
        decoded(wire.joint_state, raw[:30], JointState._md5sum)
    assert info.value.reason == 'malformed'


def odometry_messages():
    """Odometry as a base publishes it, with another child frame, and a NaN twist covariance
    entry (carried as it is)."""
    est = make_estimate()
    yield convert.odometry_from_estimate(est)
    msg = convert.odometry_from_estimate(est, 'odom', 'a_much_longer_child_frame')
    msg.header.stamp = rospy.Time(1700000000, 987654321)
    msg.twist.covariance = [float('nan')] + list(msg.twist.covariance[1:])
    yield msg


@pytest.mark.parametrize('msg', list(odometry_messages()))
def test_an_odometry_message_decodes_into_the_reading_of_its_twist(msg):
    raw = serialised(msg)
    assert wire._fixed_odometry(raw) is not None                     # the fixed layout, not genpy
    not_utf8 = bytearray(raw)
    not_utf8[16 + len(msg.header.frame_id) + 4] = 0xff              # first byte of child_frame_id
    assert wire._fixed_odometry(bytes(not_utf8)) is None
    for data in (raw, bytes(not_utf8)):
        r, _ = decoded(wire.odometry, data, Odometry._md5sum)
        expected = records.reading_of(convert.body_twist_from_odometry(Odometry().deserialize(data)), ODOMETRY)
        assert r.tobytes() == expected.tobytes()
    with pytest.raises(convert.RejectedMessage) as info:
        decoded(wire.odometry, raw, Imu._md5sum)
    assert info.value.reason == 'wrong_type'
    with pytest.raises(convert.RejectedMessage) as info:
        decoded(wire.odometry, raw[:-8], Odometry._md5sum)
    assert info.value.reason == 'malformed'


def test_header_stamp_reads_the_stamp_of_any_message_with_a_header_and_nan_without_one():
    header = struct.pack('<3I', 7, 1700000000, 250000000) + struct.pack('<I', 4) + b'odom'
    assert wire.header_stamp(header + b'\x00' * 40) == pytest.approx(1700000000.25, abs=1e-6)
    assert wire.header_stamp(header[:12]) == pytest.approx(1700000000.25, abs=1e-6)
    assert math.isnan(wire.header_stamp(header[:11]))
    assert math.isnan(wire.header_stamp(b''))


def same_estimate(a, b) -> None:
    assert (a.stamp, a.x, a.y, a.theta, a.v, a.omega, a.source) == \
        (b.stamp, b.x, b.y, b.theta, b.v, b.omega, b.source)
    np.testing.assert_array_equal(a.pose_cov, b.pose_cov)
    np.testing.assert_array_equal(a.twist_cov, b.twist_cov)


@pytest.mark.parametrize('msg', list(odometry_messages()))
def test_an_estimators_odometry_decodes_into_the_estimate_of_its_message_object(msg):
    raw = bytes(serialised(msg))
    not_utf8 = bytearray(raw)
    not_utf8[16 + len(msg.header.frame_id) + 4] = 0xff              # genpy's path
    for data in (raw, bytes(not_utf8)):
        same_estimate(wire.estimate(data, Odometry._md5sum), convert.estimate_from_odometry(Odometry().deserialize(data)))
        same_estimate(wire.estimate(data, Odometry._md5sum, 'ekf'),
                      convert.estimate_from_odometry(Odometry().deserialize(data), 'ekf'))


def test_an_estimators_odometry_is_rejected_as_the_message_path_rejects_it_and_for_cut_off_bytes():
    msg = next(odometry_messages())
    msg.twist.twist.angular.z = float('inf')
    for reason, raw, md5 in (('non_finite', serialised(msg), Odometry._md5sum),
                             ('wrong_type', serialised(msg), Imu._md5sum),
                             ('malformed', serialised(msg)[:-8], Odometry._md5sum),
                             ('malformed', b'\x00' * 20, Odometry._md5sum)):
        with pytest.raises(convert.RejectedMessage) as info:
            wire.estimate(raw, md5)
        assert info.value.reason == reason
