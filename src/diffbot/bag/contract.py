"""The bag topic contract of the whole project, and the one error a bag gives.

  /joint_states      sensor_msgs/JointState, names left_wheel_joint and right_wheel_joint,
                     position in rad, velocity in rad/s
  /imu/data          sensor_msgs/Imu per REP-145
  /cmd_vel           geometry_msgs/Twist, the commanded body velocity (stamped by bag time)
  /ground_truth/odom nav_msgs/Odometry, when the truth is known
Other sensors (``OPTIONAL_SENSORS``: another base's wheel odometry) are read from topics named by
the caller, and /tf_static gives the IMU's mounting rotation when the bag has it. The replay's
flags, the estimator nodes' parameters and the bag reader all take the sensors from here.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import NamedTuple, Optional

#: The robot's base frame (REP-105): an IMU whose messages are in it needs no mount.
BASE_FRAME = 'base_link'

LEFT_WHEEL_JOINT = 'left_wheel_joint'
RIGHT_WHEEL_JOINT = 'right_wheel_joint'

MSG_JOINT_STATE = 'sensor_msgs/msg/JointState'
MSG_IMU = 'sensor_msgs/msg/Imu'
MSG_TWIST = 'geometry_msgs/msg/Twist'
MSG_ODOMETRY = 'nav_msgs/msg/Odometry'
MSG_TF = 'tf2_msgs/msg/TFMessage'


class BagError(Exception):
    """The bag cannot be read (missing, truncated, corrupt) or lacks what is needed. One line."""


class Sensor(NamedTuple):
    """A sensor stream: the reading kind it gives (estimation.records.KINDS), its message type,
    the Topics field of its topic, the name of its topic's flag (the replay's ``--FLAG-topic``,
    an estimator node's ``~FLAG_topic``), and what it is."""
    kind: str
    message_type: str
    field: str
    flag: str
    description: str


#: The sensors every bag of the contract has (their topics on by default).
CONTRACT_SENSORS = (
    Sensor('wheels', MSG_JOINT_STATE, 'joint_states', 'joint-states', 'the wheel encoders (sensor_msgs/JointState)'),
    Sensor('imu', MSG_IMU, 'imu', 'imu', 'the IMU (sensor_msgs/Imu, REP-145)'))
#: The sensors another robot may have (their topics off unless named).
OPTIONAL_SENSORS = (
    Sensor('odometry', MSG_ODOMETRY, 'odometry', 'odom',
           "another base's wheel odometry (nav_msgs/Odometry: its twist is fused)"),
    Sensor('vo', MSG_ODOMETRY, 'vo', 'vo',
           'visual odometry (nav_msgs/Odometry: its pose changes between messages are fused)'))
SENSORS = CONTRACT_SENSORS + OPTIONAL_SENSORS


@dataclass(frozen=True)
class Topics:
    """Which topic carries what. None switches a stream off. An optional sensor's topic (a field
    per OPTIONAL_SENSORS entry) is off by default."""
    joint_states: Optional[str] = '/joint_states'
    imu: Optional[str] = '/imu/data'
    cmd_vel: Optional[str] = '/cmd_vel'
    ground_truth: Optional[str] = '/ground_truth/odom'
    tf_static: Optional[str] = '/tf_static'
    odometry: Optional[str] = None
    vo: Optional[str] = None

    def sensor_topic(self, kind: str) -> Optional[str]:
        """The topic of the sensor giving readings of ``kind``."""
        return next(getattr(self, s.field) for s in SENSORS if s.kind == kind)

    def kinds(self) -> dict:
        """topic -> what it carries: a reading kind (estimation.records.KINDS), 'truth' or 'mount'."""
        pairs = [(s.kind, getattr(self, s.field)) for s in SENSORS] + [
            ('cmd_vel', self.cmd_vel), ('truth', self.ground_truth), ('mount', self.tf_static)]
        return {topic: kind for kind, topic in pairs if topic}


assert {f.name for f in dataclasses.fields(Topics)} >= {s.field for s in SENSORS}

#: The message type each kind of topic must have.
MESSAGE_TYPES = {**{s.kind: s.message_type for s in SENSORS}, 'cmd_vel': MSG_TWIST, 'truth': MSG_ODOMETRY,
                 'mount': MSG_TF}
