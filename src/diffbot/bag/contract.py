"""The bag topic contract of the whole project, and the one error a bag gives.

  /joint_states      sensor_msgs/JointState, names left_wheel_joint and right_wheel_joint,
                     position in rad, velocity in rad/s
  /imu/data          sensor_msgs/Imu per REP-145
  /cmd_vel           geometry_msgs/Twist, the commanded body velocity (stamped by bag time)
  /ground_truth/odom nav_msgs/Odometry, when the truth is known
Another base's wheel odometry (nav_msgs/Odometry) can be read from a topic named by the caller,
and /tf_static gives the IMU's mounting rotation when the bag has it.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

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

    def kinds(self) -> dict:
        """topic -> what it carries: a reading kind (estimation.records.KINDS), 'truth' or 'mount'."""
        pairs = (('wheels', self.joint_states), ('imu', self.imu), ('cmd_vel', self.cmd_vel),
                 ('truth', self.ground_truth), ('odometry', self.odometry), ('mount', self.tf_static))
        return {topic: kind for kind, topic in pairs if topic}


#: The message type each kind of topic must have.
MESSAGE_TYPES = {'wheels': MSG_JOINT_STATE, 'imu': MSG_IMU, 'cmd_vel': MSG_TWIST, 'truth': MSG_ODOMETRY,
                 'odometry': MSG_ODOMETRY, 'mount': MSG_TF}
