"""Writing core readings as a ROS 1 bag in the project's topic contract (diffbot.bag.contract).

Used by the tests, the benchmarks and the simulator's recordings; rosbag and rosbags read what it
writes.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Optional

import numpy as np
from rosbags.rosbag1 import Writer
from rosbags.typesys import Stores, get_typestore

from diffbot.bag.contract import LEFT_WHEEL_JOINT, MSG_IMU, MSG_JOINT_STATE, MSG_ODOMETRY, MSG_TWIST, RIGHT_WHEEL_JOINT
from diffbot.types import BodyTwist, ImuSample, Pose2D, WheelAngles


class BagWriter:
    """Writes core readings as the bag contract's messages (used by tests and the simulator)."""

    def __init__(self, path: str | Path):
        self.store = get_typestore(Stores.ROS1_NOETIC)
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
