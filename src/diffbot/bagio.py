"""ROS 1 bags without ROS: reading them into core readings, and writing them, with ``rosbags``.

The bag topic contract of the whole project:
  /joint_states      sensor_msgs/JointState, names left_wheel_joint and right_wheel_joint,
                     position in rad, velocity in rad/s
  /imu/data          sensor_msgs/Imu per REP-145
  /cmd_vel           geometry_msgs/Twist, the commanded body velocity (stamped by bag time)
  /ground_truth/odom nav_msgs/Odometry, when the truth is known
Another base's wheel odometry (nav_msgs/Odometry) can be read from a topic named by the caller,
and /tf_static gives the IMU's mounting rotation when the bag has it.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Optional

import numpy as np

from diffbot.types import BodyTwist, GroundTruth, ImuSample, Pose2D, WheelAngles

LEFT_WHEEL_JOINT = 'left_wheel_joint'
RIGHT_WHEEL_JOINT = 'right_wheel_joint'

MSG_JOINT_STATE = 'sensor_msgs/msg/JointState'
MSG_IMU = 'sensor_msgs/msg/Imu'
MSG_TWIST = 'geometry_msgs/msg/Twist'
MSG_ODOMETRY = 'nav_msgs/msg/Odometry'
MSG_TF = 'tf2_msgs/msg/TFMessage'


class BagError(Exception):
    """The bag cannot be read (missing, truncated, corrupt) or lacks what is needed. One line."""


@dataclass(frozen=True)
class Topics:
    """Which topic carries what. None switches a stream off."""
    joint_states: Optional[str] = '/joint_states'
    imu: Optional[str] = '/imu/data'
    cmd_vel: Optional[str] = '/cmd_vel'
    ground_truth: Optional[str] = '/ground_truth/odom'
    odometry: Optional[str] = None
    tf_static: Optional[str] = '/tf_static'


#: Every BagItem kind, the sensor streams first in estimation.ordering.SENSOR_STREAMS order; the
#: compiled replay codes an item's kind by its place here.
ITEM_KINDS = ('wheels', 'imu', 'odometry', 'cmd_vel', 'mount', 'truth')


@dataclass(frozen=True)
class BagItem:
    """One decoded message: kind is 'wheels', 'imu', 'cmd_vel', 'odometry', 'truth' or 'mount'.

    bag_time: s, when the recorder received it (the order of replay). reading: the core type
    (WheelAngles, ImuSample, BodyTwist, GroundTruth) or, for 'mount', a quaternion (x, y, z, w) of
    base_link -> the IMU's frame.
    """
    bag_time: float
    kind: str
    reading: object


def _typestore():
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS1_NOETIC)


def _stamp(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Heading (rad) of a quaternion's rotation about z, REP-103."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def decode_joint_state(msg) -> WheelAngles:
    """JointState -> WheelAngles by joint name (any order); ValueError when names or lengths are off."""
    names = list(msg.name)
    position = np.asarray(msg.position, dtype=float)
    if len(position) != len(names):
        raise ValueError(f'{len(names)} names but {len(position)} positions')
    try:
        i_left, i_right = names.index(LEFT_WHEEL_JOINT), names.index(RIGHT_WHEEL_JOINT)
    except ValueError:
        raise ValueError(f'names {names} lack {LEFT_WHEEL_JOINT}/{RIGHT_WHEEL_JOINT}') from None
    return WheelAngles(_stamp(msg.header), float(position[i_left]), float(position[i_right]))


def _cov3(values) -> Optional[np.ndarray]:
    cov = np.asarray(values, dtype=float).reshape(3, 3)
    if cov[0, 0] == -1.0 or not np.any(cov):
        return None
    return cov


def decode_imu(msg) -> ImuSample:
    """Imu -> ImuSample; orientation is None when REP-145 marks it absent (covariance[0] = -1)."""
    o = msg.orientation
    has_orientation = msg.orientation_covariance[0] != -1.0 and (o.x or o.y or o.z or o.w)
    a, w = msg.linear_acceleration, msg.angular_velocity
    return ImuSample(
        stamp=_stamp(msg.header),
        angular_velocity=np.array([w.x, w.y, w.z]),
        angular_velocity_cov=_cov3(msg.angular_velocity_covariance),
        orientation=np.array([o.x, o.y, o.z, o.w]) if has_orientation else None,
        orientation_cov=_cov3(msg.orientation_covariance) if has_orientation else None,
        linear_acceleration=np.array([a.x, a.y, a.z]))


def decode_twist(msg, stamp: float) -> BodyTwist:
    return BodyTwist(stamp, float(msg.linear.x), float(msg.angular.z))


def decode_odometry_twist(msg) -> BodyTwist:
    """Odometry -> its twist (v, omega) with their covariance (entries x,x / x,yaw / yaw,yaw)."""
    c = np.asarray(msg.twist.covariance, dtype=float).reshape(6, 6)
    cov = np.array([[c[0, 0], c[0, 5]], [c[5, 0], c[5, 5]]])
    t = msg.twist.twist
    return BodyTwist(_stamp(msg.header), float(t.linear.x), float(t.angular.z), cov)


def decode_ground_truth(msg) -> GroundTruth:
    p, q, t = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist
    return GroundTruth(_stamp(msg.header), Pose2D(float(p.x), float(p.y), yaw_from_quaternion(q.x, q.y, q.z, q.w)),
                       v=float(t.linear.x), omega=float(t.angular.z))


def _mounts(msg, imu_frame: Optional[str]):
    for tf in msg.transforms:
        if tf.header.frame_id.lstrip('/') == 'base_link' and (imu_frame is None or tf.child_frame_id.lstrip('/') == imu_frame):
            r = tf.transform.rotation
            yield np.array([r.x, r.y, r.z, r.w])


class BagReader:
    """Reads a ROS 1 bag into BagItems in bag-time order.

    Counts what it could not decode in ``rejected`` (by ``topic/reason``). Raises BagError for a
    bag that cannot be opened or breaks off; items read before the break have been yielded.
    """

    def __init__(self, path: str | Path, topics: Topics = Topics(), imu_frame: Optional[str] = None):
        self.path = Path(path)
        self.topics = topics
        self.imu_frame = imu_frame
        self.rejected: dict[str, int] = {}
        self.message_count = 0
        self.duration = 0.0
        self.available: dict[str, str] = {}

    def _reject(self, topic: str, reason: str) -> None:
        key = f'{topic}/{reason}'
        self.rejected[key] = self.rejected.get(key, 0) + 1

    def __iter__(self) -> Iterator[BagItem]:
        from diffbot.bag_decode import read_items
        return self._read(read_items)

    def blocks(self) -> Iterator:
        """As iterating, but runs of messages that fit the tables come as bag_decode.TableBlocks
        (diffbot.bag_columns gathers them into one table per kind)."""
        from diffbot.bag_decode import read_blocks
        return self._read(read_blocks)

    def _read(self, read) -> Iterator:
        from rosbags.rosbag1 import ReaderError

        from diffbot.bag_decode import ArrayIndexReader

        if not self.path.exists():
            raise BagError(f'{self.path}: no such file')
        store = _typestore()
        wanted = {t: k for k, t in (('wheels', self.topics.joint_states), ('imu', self.topics.imu),
                                    ('cmd_vel', self.topics.cmd_vel), ('truth', self.topics.ground_truth),
                                    ('odometry', self.topics.odometry), ('mount', self.topics.tf_static))
                  if t}
        expected = {'wheels': MSG_JOINT_STATE, 'imu': MSG_IMU, 'cmd_vel': MSG_TWIST,
                    'truth': MSG_ODOMETRY, 'odometry': MSG_ODOMETRY, 'mount': MSG_TF}
        try:
            reader = ArrayIndexReader(self.path)
            reader.open()
        except (ReaderError, OSError, ValueError, KeyError, AssertionError, EOFError) as exc:
            yield from self._recover(store, wanted, expected, exc)
            return
        try:
            self.available = {c.topic: c.msgtype for c in reader.connections}
            self.duration = reader.duration * 1e-9 if reader.message_count else 0.0
            conns = [c for c in reader.connections if c.topic in wanted]
            for c in conns:
                self._check_type(store, c.topic, c.msgtype, c.msgdef.data, expected[wanted[c.topic]])
            self.message_count = sum(c.msgcount for c in conns)
            kinds = {c.id: wanted[c.topic] for c in conns}

            def generic(conn, bag_time, raw):
                return self._decode(store, kinds[conn.id], conn.topic, conn.msgtype, bag_time, raw)
            try:   # the contract's fixed-layout messages in batches; anything else one by one
                yield from read(self.path, reader, conns, kinds, generic)
            except (ReaderError, OSError, ValueError, KeyError, AssertionError, EOFError) as exc:
                raise BagError(f'{self.path}: bag breaks off ({_one_line(exc)})') from None
        finally:
            reader.close()

    def _check_type(self, store, topic, msgtype, msgdef, expected) -> None:
        from rosbags.typesys import get_types_from_msg
        if msgtype != expected:
            raise BagError(f'{self.path}: topic {topic} has type {msgtype}, expected {expected}')
        if msgtype not in store.types:
            store.register(get_types_from_msg(msgdef, msgtype))

    def _recover(self, store, wanted, expected, exc):
        """The index is unreadable: read the complete records from the start, then say so."""
        from diffbot.bag_recovery import recover_messages
        reason = _one_line(exc)
        checked = set()
        count = 0
        try:
            for conn, t_ns, raw in recover_messages(self.path):
                self.available[conn.topic] = conn.msgtype
                kind = wanted.get(conn.topic)
                if kind is None:
                    continue
                if conn.topic not in checked:
                    self._check_type(store, conn.topic, conn.msgtype, conn.msgdef, expected[kind])
                    checked.add(conn.topic)
                count += 1
                yield from self._decode(store, kind, conn.topic, conn.msgtype, t_ns * 1e-9, raw)
        except (ValueError, KeyError, struct.error, UnicodeDecodeError) as scan_exc:
            raise BagError(f'{self.path}: not a readable ROS 1 bag ({reason}; {_one_line(scan_exc)})') from None
        raise BagError(f'{self.path}: bag is truncated or its index is damaged ({reason}); '
                       f'recovered {count} messages')

    def _decode(self, store, kind, topic, msgtype, bag_time, raw):
        try:
            msg = store.deserialize_ros1(raw, msgtype)
        except Exception as exc:  # a corrupt message: count it, keep going
            self._reject(topic, f'undecodable ({type(exc).__name__})')
            return []
        try:
            if kind == 'wheels':
                return [BagItem(bag_time, kind, decode_joint_state(msg))]
            if kind == 'imu':
                return [BagItem(bag_time, kind, decode_imu(msg))]
            if kind == 'cmd_vel':
                return [BagItem(bag_time, kind, decode_twist(msg, bag_time))]
            if kind == 'truth':
                return [BagItem(bag_time, kind, decode_ground_truth(msg))]
            if kind == 'odometry':
                return [BagItem(bag_time, kind, decode_odometry_twist(msg))]
            return [BagItem(bag_time, kind, q) for q in _mounts(msg, self.imu_frame)]
        except ValueError as exc:
            self._reject(topic, str(exc))
            return []


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


# --------------------------------------------------------------------------- writing
class BagWriter:
    """Writes core readings as the bag contract's messages (used by tests and the simulator)."""

    def __init__(self, path: str | Path):
        from rosbags.rosbag1 import Writer
        self.store = _typestore()
        self._writer = Writer(Path(path))
        self._writer.open()
        self._conns = {}
        self._seq = 0

    def _conn(self, topic: str, msgtype: str):
        if topic not in self._conns:
            self._conns[topic] = self._writer.add_connection(topic, msgtype, typestore=self.store)
        return self._conns[topic]

    def _header(self, stamp: float, frame: str):
        T = self.store.types
        sec = int(math.floor(stamp))
        self._seq += 1
        return T['std_msgs/msg/Header'](seq=self._seq, stamp=T['builtin_interfaces/msg/Time'](
            sec=sec, nanosec=int(round((stamp - sec) * 1e9)) % 1_000_000_000), frame_id=frame)

    def write_message(self, topic: str, msgtype: str, bag_time: float, msg) -> None:
        data = self.store.serialize_ros1(msg, msgtype)
        self._writer.write(self._conn(topic, msgtype), int(round(bag_time * 1e9)), data)

    def wheels(self, bag_time: float, w: WheelAngles, topic: str = '/joint_states',
               velocities=(0.0, 0.0)) -> None:
        T = self.store.types
        msg = T[MSG_JOINT_STATE](header=self._header(w.stamp, ''), name=[LEFT_WHEEL_JOINT, RIGHT_WHEEL_JOINT],
                                 position=np.array([w.left, w.right]), velocity=np.array(velocities, dtype=float),
                                 effort=np.array([], dtype=float))
        self.write_message(topic, MSG_JOINT_STATE, bag_time, msg)

    def imu(self, bag_time: float, s: ImuSample, topic: str = '/imu/data', frame: str = 'imu_link') -> None:
        T = self.store.types
        V, Q = T['geometry_msgs/msg/Vector3'], T['geometry_msgs/msg/Quaternion']
        w = s.angular_velocity
        a = s.linear_acceleration if s.linear_acceleration is not None else np.zeros(3)
        if s.orientation is None:
            orientation, orientation_cov = Q(x=0.0, y=0.0, z=0.0, w=0.0), np.r_[-1.0, np.zeros(8)]
        else:
            o = s.orientation
            orientation = Q(x=float(o[0]), y=float(o[1]), z=float(o[2]), w=float(o[3]))
            orientation_cov = _flat9(s.orientation_cov)
        msg = T[MSG_IMU](header=self._header(s.stamp, frame), orientation=orientation,
                         orientation_covariance=orientation_cov,
                         angular_velocity=V(x=float(w[0]), y=float(w[1]), z=float(w[2])),
                         angular_velocity_covariance=_flat9(s.angular_velocity_cov),
                         linear_acceleration=V(x=float(a[0]), y=float(a[1]), z=float(a[2])),
                         linear_acceleration_covariance=np.zeros(9))
        self.write_message(topic, MSG_IMU, bag_time, msg)

    def cmd_vel(self, bag_time: float, cmd: BodyTwist, topic: str = '/cmd_vel') -> None:
        T = self.store.types
        V = T['geometry_msgs/msg/Vector3']
        msg = T[MSG_TWIST](linear=V(x=float(cmd.v), y=0.0, z=0.0), angular=V(x=0.0, y=0.0, z=float(cmd.omega)))
        self.write_message(topic, MSG_TWIST, bag_time, msg)

    def odometry(self, bag_time: float, stamp: float, pose: Pose2D, v: float, omega: float,
                 topic: str = '/ground_truth/odom', frame: str = 'odom', child: str = 'base_link',
                 twist_cov: Optional[np.ndarray] = None) -> None:
        T = self.store.types
        V, Q = T['geometry_msgs/msg/Vector3'], T['geometry_msgs/msg/Quaternion']
        P = T['geometry_msgs/msg/Point']
        pose_msg = T['geometry_msgs/msg/PoseWithCovariance'](
            pose=T['geometry_msgs/msg/Pose'](position=P(x=pose.x, y=pose.y, z=0.0),
                                             orientation=Q(x=0.0, y=0.0, z=math.sin(pose.theta / 2),
                                                           w=math.cos(pose.theta / 2))),
            covariance=np.zeros(36))
        cov = np.zeros(36) if twist_cov is None else np.asarray(twist_cov, dtype=float).reshape(36)
        twist_msg = T['geometry_msgs/msg/TwistWithCovariance'](
            twist=T[MSG_TWIST](linear=V(x=v, y=0.0, z=0.0), angular=V(x=0.0, y=0.0, z=omega)), covariance=cov)
        msg = T[MSG_ODOMETRY](header=self._header(stamp, frame), child_frame_id=child, pose=pose_msg, twist=twist_msg)
        self.write_message(topic, MSG_ODOMETRY, bag_time, msg)

    def close(self) -> None:
        self._writer.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def _flat9(cov) -> np.ndarray:
    return np.zeros(9) if cov is None else np.asarray(cov, dtype=float).reshape(9)
