"""The sensors' serialised ROS messages (rospy.AnyMsg bytes) decoded into readings.

The estimator nodes subscribe the encoders and the IMU as bytes and decode them here into
estimation.records.READING rows: the contract's fixed layout with ``struct`` (a JointState with
exactly the two wheel names in order, an Imu), anything else through genpy, rospy's own
deserialiser, with the same result. A message that cannot be used raises
convert.RejectedMessage with the reason the nodes count it under.
"""
from __future__ import annotations

import math
import struct

from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu, JointState

from diffbot.estimation.records import IMU, ODOMETRY, WHEELS
from diffbot.ros.convert import (LEFT_WHEEL_JOINT, RIGHT_WHEEL_JOINT, RejectedMessage, estimate_from_odometry,
                                 planar_estimate, stamp_to_sec)
from diffbot.types import Estimate

_HEADER = struct.Struct('<3I')             # seq, stamp sec, stamp nsec; then frame_id's length
_U32 = struct.Struct('<I')
_TWO = struct.Struct('<2d')
#: sensor_msgs/Imu's float64 after its header: orientation (x, y, z, w), its covariance (9),
#: angular velocity (x, y, z), its covariance (9), linear acceleration (x, y, z), its covariance.
_IMU_BODY = struct.Struct('<37d')
#: nav_msgs/Odometry's float64 after its child_frame_id: pose position (3), orientation (4), its
#: covariance (36), twist linear (3), angular (3), its covariance (36).
_ODOMETRY_BODY = struct.Struct('<85d')
#: JointState's name array as the contract writes it: count 2, then two length-prefixed strings.
_WHEEL_NAMES = b''.join([struct.pack('<I', 2)] + [struct.pack('<I', len(n)) + n.encode()
                                                   for n in (LEFT_WHEEL_JOINT, RIGHT_WHEEL_JOINT)])
_NAN9 = (math.nan,) * 9


def header_stamp(raw: bytes) -> float:
    """The stamp (s) of a serialised message that starts with a std_msgs/Header; NaN where the
    bytes are too short to hold one (the message's decoding says what is wrong with it)."""
    if len(raw) < _HEADER.size:
        return math.nan
    _, sec, nsec = _HEADER.unpack_from(raw, 0)
    return sec + nsec * 1e-9


def joint_state(raw: bytes, md5sum: str, r) -> None:
    """A serialised sensor_msgs/JointState (``md5sum``: its connection's) into the READING r: the
    wheels found by name in any order. Rejected: 'wrong_type', 'malformed', 'missing_joint',
    'length_mismatch' (fewer positions than names)."""
    _check_type(JointState, md5sum)
    fields = _fixed_joint_state(raw)
    if fields is None:
        msg = _deserialize(JointState, raw)
        names = list(msg.name)
        try:
            i_left, i_right = names.index(LEFT_WHEEL_JOINT), names.index(RIGHT_WHEEL_JOINT)
        except ValueError:
            raise RejectedMessage('missing_joint', f'joint names {names} lack {LEFT_WHEEL_JOINT} '
                                                   f'and/or {RIGHT_WHEEL_JOINT}') from None
        if len(msg.position) != len(names):
            raise RejectedMessage('length_mismatch', f'{len(names)} joint names but '
                                                     f'{len(msg.position)} positions')
        fields = stamp_to_sec(msg.header.stamp), float(msg.position[i_left]), float(msg.position[i_right])
    r['kind'], (r['stamp'], r['left'], r['right']) = WHEELS, fields


def imu(raw: bytes, md5sum: str, r) -> tuple[str, tuple]:
    """A serialised sensor_msgs/Imu into the READING r (REP-145: covariances marked unknown or
    all zero, and an orientation marked absent, are NaN). Returns its frame_id and the numbers
    a stuck sensor repeats (rates, accelerations, orientation x y z w). Rejected: 'wrong_type',
    'malformed', 'no_angular_velocity' (the message marks its rates absent)."""
    _check_type(Imu, md5sum)
    fields = _fixed(raw, _IMU_BODY)
    if fields is None:
        msg = _deserialize(Imu, raw)
        o, w, a = msg.orientation, msg.angular_velocity, msg.linear_acceleration
        stamp, frame_id = stamp_to_sec(msg.header.stamp), msg.header.frame_id
        f = ((o.x, o.y, o.z, o.w) + tuple(msg.orientation_covariance) + (w.x, w.y, w.z)
             + tuple(msg.angular_velocity_covariance) + (a.x, a.y, a.z))
    else:
        stamp, frame_id, f = fields
    orientation, orientation_cov, rate, rate_cov = f[0:4], f[4:13], f[13:16], f[16:25]
    if rate_cov[0] == -1.0:
        raise RejectedMessage('no_angular_velocity', 'the IMU message marks its angular velocity '
                                                     'as absent (covariance[0] = -1)')
    r['kind'], r['stamp'], r['rate'] = IMU, stamp, rate
    r['rate_cov'] = rate_cov if any(rate_cov) else _NAN9
    if orientation_cov[0] != -1.0 and any(orientation):
        r['orientation'] = orientation
        r['orientation_cov'] = orientation_cov if any(orientation_cov) else _NAN9
    return frame_id, tuple(rate) + tuple(f[25:28]) + tuple(orientation)


def odometry(raw: bytes, md5sum: str, r) -> None:
    """A serialised nav_msgs/Odometry of another base into the READING r: its twist (v, omega)
    and their variances. Rejected: 'wrong_type', 'malformed'."""
    _check_type(Odometry, md5sum)
    fields = _fixed_odometry(raw)
    if fields is None:
        msg = _deserialize(Odometry, raw)
        t, c = msg.twist.twist, msg.twist.covariance
        stamp, v, omega, var_v, var_omega = stamp_to_sec(msg.header.stamp), t.linear.x, t.angular.z, c[0], c[35]
    else:
        stamp, _, f = fields
        v, omega, var_v, var_omega = f[43], f[48], f[49], f[84]
    r['kind'], r['stamp'], r['v'], r['omega'], r['twist_var'] = ODOMETRY, stamp, v, omega, (var_v, var_omega)


def estimate(raw: bytes, md5sum: str, source: str = '') -> Estimate:
    """A serialised nav_msgs/Odometry (an estimator's output) -> Estimate, as
    convert.estimate_from_odometry. Rejected as there, and 'wrong_type' / 'malformed'."""
    _check_type(Odometry, md5sum)
    fields = _fixed_odometry(raw)
    if fields is None:
        return estimate_from_odometry(_deserialize(Odometry, raw), source)
    stamp, child_frame_id, f = fields
    return planar_estimate(stamp, f[0:2] + f[3:7], (f[43], f[48]), f[7:43], f[49:85], source or child_frame_id)


# --------------------------------------------------------------------------- the fixed layouts
def _header(raw: bytes) -> tuple[float, str, int]:
    """std_msgs/Header: stamp (s), frame_id, where the body begins; struct.error or
    UnicodeDecodeError where the bytes do not hold one."""
    _, sec, nsec = _HEADER.unpack_from(raw, 0)
    if nsec >= 10 ** 9:                    # genpy would carry it into the seconds first
        raise struct.error('stamp nsec out of range')
    (n,) = _U32.unpack_from(raw, 12)
    body = 16 + n
    if body > len(raw):
        raise struct.error('frame_id runs past the message')
    return sec + nsec * 1e-9, raw[16:body].decode('utf-8'), body


def _fixed(raw: bytes, body_struct: struct.Struct):
    """(stamp, frame_id, floats) of a header followed by exactly ``body_struct``; None otherwise."""
    try:
        stamp, frame_id, body = _header(raw)
    except (struct.error, UnicodeDecodeError):
        return None
    if body + body_struct.size != len(raw):
        return None
    return stamp, frame_id, body_struct.unpack_from(raw, body)


def _fixed_joint_state(raw: bytes):
    """(stamp, left, right) of a JointState in the contract's layout (the two wheel names in its
    order, two positions, velocities and efforts of any length adding up); None otherwise."""
    try:
        stamp, _, body = _header(raw)
        pos_at = body + len(_WHEEL_NAMES)
        if raw[body:pos_at] != _WHEEL_NAMES or _U32.unpack_from(raw, pos_at)[0] != 2:
            return None
        left, right = _TWO.unpack_from(raw, pos_at + 4)
        vel_at = pos_at + 20
        eff_at = vel_at + 4 + 8 * _U32.unpack_from(raw, vel_at)[0]
        end = eff_at + 4 + 8 * _U32.unpack_from(raw, eff_at)[0]
    except (struct.error, UnicodeDecodeError):
        return None
    return (stamp, left, right) if end == len(raw) else None


def _fixed_odometry(raw: bytes):
    """(stamp, child_frame_id, its 85 float64) of an Odometry in its fixed layout; None otherwise."""
    try:
        stamp, _, body = _header(raw)
        (n,) = _U32.unpack_from(raw, body)
        at = body + 4 + n
        child_frame_id = raw[body + 4:at].decode('utf-8')
    except (struct.error, UnicodeDecodeError):
        return None
    if at + _ODOMETRY_BODY.size != len(raw):
        return None
    return stamp, child_frame_id, _ODOMETRY_BODY.unpack_from(raw, at)


def _check_type(data_class, md5sum: str) -> None:
    if md5sum != data_class._md5sum:
        raise RejectedMessage('wrong_type', f'a publisher sends another type than {data_class._type} '
                                            f'(md5sum {md5sum})')


def _deserialize(data_class, raw: bytes):
    try:
        return data_class().deserialize(raw)
    except Exception as exc:            # genpy raises struct.error, DeserializationError, ...
        raise RejectedMessage('malformed', f'{data_class._type} of {len(raw)} bytes cannot be '
                                           f'read ({type(exc).__name__}: {exc})') from None
