"""The contract's messages decoded into readings (estimation.records.READING), many at a time.

Every message of the contract is fixed-layout once its variable strings are skipped:

  sensor_msgs/Imu         Header, then 37 float64 (orientation, covariances, rates, accelerations)
  sensor_msgs/JointState  Header, names [left_wheel_joint, right_wheel_joint], 2 positions, then
                          velocities and efforts of any length
  geometry_msgs/Twist     6 float64 (48 bytes)
  nav_msgs/Odometry       Header, child_frame_id, then 85 float64 (pose, twist, covariances)

(Header: uint32 seq, int32 sec, uint32 nsec, frame_id string; a string is a uint32 length and
its bytes.) ``decode_batch`` reads the messages of one kind in a chunk together, as numpy arrays
over the chunk's bytes, into READING fields; it says which messages did not have the layout
(joint names in another order or more joints, a length that does not add up), which
``decode_message`` then reads from rosbags' generic deserialiser, with the same result.
Covariances follow REP-145: one marked unknown (-1 first) or all zero becomes NaN, as does an
orientation marked absent. A command is stamped by its bag time.
"""
from __future__ import annotations

import struct

import numpy as np

from diffbot.bag.contract import (BASE_FRAME, LEFT_WHEEL_JOINT, MESSAGE_TYPES, MSG_IMU, MSG_JOINT_STATE, MSG_ODOMETRY, MSG_TF,
                                  MSG_TWIST, RIGHT_WHEEL_JOINT)
from diffbot.estimation.records import KINDS, MOUNT
from diffbot.kinematics import yaw_from_quaternion

#: The 6x6 pose covariance's rows and columns of x, y and yaw.
PLANAR = [0, 1, 5]
#: JointState's name array as the contract writes it: count 2, then two length-prefixed strings.
WHEEL_NAMES = b''.join([struct.pack('<I', 2)] + [struct.pack('<I', len(n)) + n.encode()
                                                  for n in (LEFT_WHEEL_JOINT, RIGHT_WHEEL_JOINT)])
_NAMES = np.frombuffer(WHEEL_NAMES, np.uint8)


# --------------------------------------------------------------------------- byte gathering
def take(arr: np.ndarray, starts: np.ndarray, width: int) -> np.ndarray:
    """(k, width) bytes of ``arr`` from each of ``starts`` (>= 0), gathered as rows of a sliding
    window over ``arr``. Starts too close to the end are moved back: the callers check each
    message's bounds and drop the rows that do not fit."""
    if width > len(arr):
        return np.zeros((len(starts), width), np.uint8)
    windows = np.lib.stride_tricks.sliding_window_view(arr, width)
    return windows[np.minimum(starts, len(arr) - width)]


def u32(arr: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Little-endian uint32 at each of ``starts``, as int64."""
    return take(arr, starts, 4).view('<u4')[:, 0].astype(np.int64)


def _ascii(arr: np.ndarray, starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Whether each string's bytes are ASCII (so rosbags' UTF-8 decoding cannot fail on them)."""
    ok = np.zeros(len(starts), bool)
    for n in np.unique(lengths).tolist():
        sel = np.flatnonzero(lengths == n)
        ok[sel] = np.all(take(arr, starts[sel], n) < 128, axis=1) if n else True
    return ok


def _floats(arr: np.ndarray, starts: np.ndarray, count: int) -> np.ndarray:
    """(k, count) float64 at each of ``starts``."""
    return take(arr, starts, 8 * count).view('<f8')


def _header(arr: np.ndarray, start: np.ndarray, end: np.ndarray):
    """std_msgs/Header at each start: stamp (s), where the message body begins, and whether the
    header fits before ``end`` with an ASCII frame_id."""
    head = take(arr, start, 16)
    sec = head[:, 4:8].copy().view('<i4')[:, 0]
    nsec = head[:, 8:12].copy().view('<u4')[:, 0]
    frame_len = head[:, 12:16].copy().view('<u4')[:, 0].astype(np.int64)
    body = start + 16 + frame_len
    fits = body <= end
    fits &= _ascii(arr, start + 16, np.where(fits, frame_len, 0))
    return sec.astype(float) + nsec.astype(float) * 1e-9, body, fits


def frame_id(arr: np.ndarray, start: int) -> str:
    """The header's frame_id of the message whose bytes begin at ``start`` in arr."""
    n = int(u32(arr, np.array([start + 12]))[0])
    return arr[start + 16:start + 16 + n].tobytes().decode('ascii', 'replace')


def _known(cov: np.ndarray) -> np.ndarray:
    """Which (k, 9) covariances REP-145 gives (not marked -1, not all zero)."""
    return (cov[:, 0] != -1.0) & np.any(cov != 0.0, axis=1)


# --------------------------------------------------------------------------- batches
def _imu(out, arr, start, length, bag_time, kind):
    stamp, body, fits = _header(arr, start, start + length)
    fits &= body + 8 * 37 == start + length
    f = _floats(arr, body, 37)
    orientation, o_cov = f[:, 0:4], f[:, 4:13]
    has_orientation = (o_cov[:, 0] != -1.0) & np.any(orientation != 0.0, axis=1)
    out['kind'], out['stamp'], out['rate'] = kind, stamp, f[:, 13:16]
    out['rate_cov'] = np.where(_known(f[:, 16:25])[:, None], f[:, 16:25], np.nan)
    out['orientation'] = np.where(has_orientation[:, None], orientation, np.nan)
    out['orientation_cov'] = np.where((has_orientation & _known(o_cov))[:, None], o_cov, np.nan)
    return fits


def _wheels(out, arr, start, length, bag_time, kind):
    end = start + length
    stamp, body, fits = _header(arr, start, end)
    pos_at = body + len(_NAMES)
    fits &= (pos_at + 28 <= end) & np.all(take(arr, body, len(_NAMES)) == _NAMES, axis=1)
    fits &= u32(arr, pos_at) == 2
    positions = _floats(arr, pos_at + 4, 2)
    vel_at = pos_at + 20                   # velocities and efforts: any length, but they must add up
    eff_at = vel_at + 4 + 8 * u32(arr, vel_at)
    fits &= eff_at + 4 <= end
    fits &= eff_at + 4 + 8 * u32(arr, eff_at) == end
    out['kind'], out['stamp'], out['left'], out['right'] = kind, stamp, positions[:, 0], positions[:, 1]
    return fits


def _command(out, arr, start, length, bag_time, kind):
    f = _floats(arr, start, 6)
    out['kind'], out['stamp'], out['v'], out['omega'] = kind, bag_time, f[:, 0], f[:, 5]
    return length == 48


def _odometry_floats(arr, start, length):
    end = start + length
    stamp, body, fits = _header(arr, start, end)
    child_len = u32(arr, body)
    at = body + 4 + child_len
    fits &= at + 8 * 85 == end
    fits &= _ascii(arr, body + 4, np.where(fits, child_len, 0))
    return stamp, fits, _floats(arr, at, 85)


def _odometry(out, arr, start, length, bag_time, kind):
    stamp, fits, f = _odometry_floats(arr, start, length)
    out['kind'], out['stamp'], out['v'], out['omega'] = kind, stamp, f[:, 43], f[:, 48]
    out['twist_var'] = f[:, [49, 84]]                 # the twist covariance's (x, x) and (yaw, yaw)
    yaw = [yaw_from_quaternion(*q) for q in f[:, 3:7].tolist()]
    out['pose'] = np.column_stack([f[:, 0], f[:, 1], np.array(yaw, dtype=float).reshape(-1)])
    out['pose_cov'] = f[:, 7:43].reshape(-1, 6, 6)[:, PLANAR][:, :, PLANAR]
    return fits


def truth_batch(arr, start, length):
    """(fits, (k, 4) stamp s, x, y m, theta rad) of ground-truth nav_msgs/Odometry messages."""
    stamp, fits, f = _odometry_floats(arr, start, length)
    yaw = [yaw_from_quaternion(*q) for q in f[:, 3:7].tolist()]
    return fits, np.column_stack([stamp, f[:, 0], f[:, 1], np.array(yaw, dtype=float).reshape(-1)])


#: message type -> batch decoder (out, arr, start, length, bag_time, kind code) -> which fit.
BATCH = {MSG_JOINT_STATE: _wheels, MSG_IMU: _imu, MSG_TWIST: _command, MSG_ODOMETRY: _odometry}


def decode_batch(kind: str, out: np.ndarray, arr: np.ndarray, start: np.ndarray, length: np.ndarray,
                 bag_time: np.ndarray) -> np.ndarray:
    """Decode messages of ``kind`` (a reading kind; their bytes at start, length in arr) into out
    (READINGs, one a message); which of them had the layout (the others' rows are to be decoded
    again)."""
    return BATCH[MESSAGE_TYPES[kind]](out, arr, start, length, bag_time, KINDS.index(kind))


# --------------------------------------------------------------------------- one message
def _stamp(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def _cov9(values) -> np.ndarray:
    cov = np.asarray(values, dtype=float).reshape(9)
    return np.full(9, np.nan) if cov[0] == -1.0 or not np.any(cov) else cov


def decode_message(kind: str, msg, bag_time: float, out, imu_frame=None) -> list:
    """One deserialised message (rosbags) of ``kind`` (a reading kind, or 'mount') into ``out``,
    a function making an empty READING row: the rows it gives (a /tf_static message gives one
    mount per base_link -> IMU transform, others one), each with its arrival at ``bag_time`` (the
    recorder's receipt, as read_bag gives it). ValueError where a JointState lacks the wheels."""
    def row():
        r = out()
        r['arrival'] = bag_time
        return r

    message_type = MESSAGE_TYPES[kind]
    code = MOUNT if kind == 'mount' else KINDS.index(kind)
    if message_type == MSG_JOINT_STATE:
        names = list(msg.name)
        position = np.asarray(msg.position, dtype=float)
        if len(position) != len(names):
            raise ValueError(f'{len(names)} names but {len(position)} positions')
        try:
            i_left, i_right = names.index(LEFT_WHEEL_JOINT), names.index(RIGHT_WHEEL_JOINT)
        except ValueError:
            raise ValueError(f'names {names} lack {LEFT_WHEEL_JOINT}/{RIGHT_WHEEL_JOINT}') from None
        r = row()
        r['kind'], r['stamp'], r['left'], r['right'] = code, _stamp(msg.header), position[i_left], position[i_right]
        return [r]
    if message_type == MSG_IMU:
        o, w = msg.orientation, msg.angular_velocity
        has_orientation = msg.orientation_covariance[0] != -1.0 and (o.x or o.y or o.z or o.w)
        r = row()
        r['kind'], r['stamp'], r['rate'] = code, _stamp(msg.header), (w.x, w.y, w.z)
        r['rate_cov'] = _cov9(msg.angular_velocity_covariance)
        if has_orientation:
            r['orientation'] = (o.x, o.y, o.z, o.w)
            r['orientation_cov'] = _cov9(msg.orientation_covariance)
        return [r]
    if message_type == MSG_TWIST:
        r = row()
        r['kind'], r['stamp'], r['v'], r['omega'] = code, bag_time, msg.linear.x, msg.angular.z
        return [r]
    if message_type == MSG_ODOMETRY:
        c = np.asarray(msg.twist.covariance, dtype=float).reshape(6, 6)
        t, p, q = msg.twist.twist, msg.pose.pose.position, msg.pose.pose.orientation
        r = row()
        r['kind'], r['stamp'], r['v'], r['omega'] = code, _stamp(msg.header), t.linear.x, t.angular.z
        r['twist_var'] = c[0, 0], c[5, 5]
        r['pose'] = p.x, p.y, yaw_from_quaternion(q.x, q.y, q.z, q.w)
        r['pose_cov'] = np.asarray(msg.pose.covariance, dtype=float).reshape(6, 6)[PLANAR][:, PLANAR]
        return [r]
    assert message_type == MSG_TF
    rows = []
    for tf in msg.transforms:                  # /tf_static: the IMU's mount
        if tf.header.frame_id.lstrip('/') == BASE_FRAME and (imu_frame is None or
                                                               tf.child_frame_id.lstrip('/') == imu_frame):
            q = tf.transform.rotation
            r = row()
            r['kind'], r['stamp'], r['orientation'] = MOUNT, bag_time, (q.x, q.y, q.z, q.w)
            rows.append(r)
    return rows


def decode_truth(msg) -> tuple:
    """One ground-truth nav_msgs/Odometry: (stamp s, x, y m, theta rad)."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    return _stamp(msg.header), float(p.x), float(p.y), yaw_from_quaternion(q.x, q.y, q.z, q.w)
