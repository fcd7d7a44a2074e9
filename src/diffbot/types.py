"""Value types that flow through diffbot: one per sensor reading, one per command, one per estimate.

Frames and units follow REP-103 (x forward, y left, z up; metres, radians, seconds). Stamps are
seconds on whatever clock produced the data (the bag's, the simulator's, ROS time).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np


@dataclass(frozen=True)
class WheelAngles:
    """Both wheels' rotation angles as a joint-state reports them.

    stamp: s. left, right: accumulated wheel angle, rad, positive when the wheel rolls the robot
    forward.
    """
    stamp: float
    left: float
    right: float


@dataclass(frozen=True)
class WheelTicks:
    """Raw encoder counter values of both wheels, as read from the hardware (may wrap around)."""
    stamp: float
    left: int
    right: int


@dataclass(frozen=True)
class WheelMotion:
    """Ground distance each wheel rolled between two encoder readings.

    stamp: s, time of the later reading. dt: s, time between the two readings (> 0).
    d_left, d_right: m, positive forward.
    """
    stamp: float
    dt: float
    d_left: float
    d_right: float

    @property
    def v_left(self) -> float:
        """Mean left wheel ground speed over the interval, m/s."""
        return self.d_left / self.dt

    @property
    def v_right(self) -> float:
        """Mean right wheel ground speed over the interval, m/s."""
        return self.d_right / self.dt


@dataclass(frozen=True)
class ImuSample:
    """One IMU message in the IMU's own frame (REP-145), before the mounting rotation.

    angular_velocity: rad/s, (3,) in imu_link. angular_velocity_cov: (3, 3), (rad/s)^2, or None
    when the sensor gave none. orientation: quaternion (x, y, z, w) of imu_link in the world
    frame, or None when the IMU has no orientation (MPU6050). orientation_cov: (3, 3) rad^2 or
    None. linear_acceleration: m/s^2, (3,) in imu_link, or None.
    """
    stamp: float
    angular_velocity: np.ndarray
    angular_velocity_cov: Optional[np.ndarray] = None
    orientation: Optional[np.ndarray] = None
    orientation_cov: Optional[np.ndarray] = None
    linear_acceleration: Optional[np.ndarray] = None


@dataclass(frozen=True)
class YawReading:
    """What a planar estimator takes from an IMU, already in base_link.

    yaw_rate: rad/s about base_link's z, counter-clockwise positive; yaw_rate_var: (rad/s)^2 or
    NaN when unknown. yaw: rad, absolute heading of base_link in the IMU's world frame, or NaN
    when the IMU reports no orientation; yaw_var: rad^2 or NaN.
    """
    stamp: float
    yaw_rate: float
    yaw_rate_var: float = float('nan')
    yaw: float = float('nan')
    yaw_var: float = float('nan')

    @property
    def has_yaw(self) -> bool:
        return bool(np.isfinite(self.yaw))


@dataclass(frozen=True)
class BodyTwist:
    """Planar body velocity in base_link: v forward, m/s; omega counter-clockwise, rad/s.

    cov: (2, 2) covariance of (v, omega), or None when not known. Used both for measured
    odometry twists and for velocity commands (cmd_vel).
    """
    stamp: float
    v: float
    omega: float
    cov: Optional[np.ndarray] = None


@dataclass(frozen=True)
class Pose2D:
    """A planar pose: x, y in metres in the odom frame, theta in radians (REP-103, CCW from +x)."""
    x: float
    y: float
    theta: float


@dataclass(frozen=True)
class Estimate:
    """One estimate of the robot's planar state, in odom (pose) and base_link (twist).

    stamp: s. x, y: m. theta: rad, continuous (not wrapped, so turns add up); wrap it with
    kinematics.wrap_angle where a bounded angle is needed. v: m/s. omega: rad/s.
    pose_cov: (3, 3) covariance of (x, y, theta). twist_cov: (2, 2) covariance of (v, omega).
    source: the estimator's name ("ekf", "dead_reckoning", ...).
    """
    stamp: float
    x: float
    y: float
    theta: float
    v: float
    omega: float
    pose_cov: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    twist_cov: np.ndarray = field(default_factory=lambda: np.zeros((2, 2)))
    source: str = ''

    @property
    def pose(self) -> Pose2D:
        return Pose2D(self.x, self.y, self.theta)


@dataclass(frozen=True)
class GroundTruth:
    """The true planar state of a simulated (or externally tracked) robot.

    stamp: s. pose: in odom, REP-103. v: m/s forward. omega: rad/s CCW. v_left, v_right: the
    wheels' true ground speeds at the contact patch, m/s (NaN when unknown).
    """
    stamp: float
    pose: Pose2D
    v: float = float('nan')
    omega: float = float('nan')
    v_left: float = float('nan')
    v_right: float = float('nan')
