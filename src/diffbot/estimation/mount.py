"""The IMU's mounting rotation (REP-145): from the IMU's own frame to base_link.

The mount is the static transform base_link -> imu_link, given as yaw, pitch, roll in radians in
the order static_transform_publisher takes them (R = Rz(yaw) Ry(pitch) Rx(roll)). An IMU mounted
upside down, as on the paper's robot, has roll = pi: its raw z rate has the opposite sign.
``base_reading`` (compiled) turns one IMU reading into what a planar estimator takes of it, in
base_link: the yaw rate and the absolute heading, with their variances.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from diffbot.estimation.config import MountConfig
from diffbot.jit import njit
from diffbot.types import ImuSample, YawReading


def parse_mount(text: str) -> MountConfig:
    """ "YAW PITCH ROLL" (radians, spaces or commas) -> MountConfig; ValueError naming the text."""
    try:
        values = [float(v) for v in text.replace(',', ' ').split()]
    except ValueError:
        values = []
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise ValueError(f'an IMU mount is three numbers "YAW PITCH ROLL" in radians, got {text!r}')
    return MountConfig(*values)


class ImuMount:
    """A mounting rotation: ``R`` (3, 3), base_link <- imu_link, as the compiled code takes it."""

    def __init__(self, mount: MountConfig = MountConfig()):
        self.config = mount
        self.rotation = Rotation.from_euler('ZYX', [mount.yaw, mount.pitch, mount.roll])
        self.R = self.rotation.as_matrix()

    @classmethod
    def from_quaternion(cls, q_xyzw) -> 'ImuMount':
        """The mount from a base_link -> imu_link transform's rotation (x, y, z, w)."""
        yaw, pitch, roll = Rotation.from_quat(q_xyzw).as_euler('ZYX')
        return cls(MountConfig(float(yaw), float(pitch), float(roll)))

    def to_base(self, sample: ImuSample) -> YawReading:
        """The yaw reading of base_link an IMU sample gives (``base_reading``)."""
        nan9 = np.full(9, math.nan)
        rate_cov = nan9 if sample.angular_velocity_cov is None else np.ravel(sample.angular_velocity_cov)
        orientation = np.full(4, math.nan) if sample.orientation is None else np.ravel(sample.orientation)
        orientation_cov = nan9 if sample.orientation_cov is None else np.ravel(sample.orientation_cov)
        rate, rate_var, yaw, yaw_var = base_reading(self.R, np.asarray(sample.angular_velocity, dtype=float),
                                                    rate_cov.astype(float), orientation.astype(float),
                                                    orientation_cov.astype(float))
        return YawReading(sample.stamp, rate, rate_var, yaw, yaw_var)


@njit
def base_reading(R, rate, rate_cov, orientation, orientation_cov):
    """(yaw_rate, its variance, yaw, its variance) of base_link from an IMU reading.

    R: the mount, base_link <- imu_link. rate: (3,) rad/s in imu_link; rate_cov: its covariance's
    9 entries. orientation: (x, y, z, w) of imu_link in the IMU's world frame; orientation_cov:
    rad^2 about the world axes (REP-145). Rate: the z component of R @ rate. Yaw: the heading of
    base_link in the IMU's world frame, R_world_base = R_world_imu R^T. A variance is NaN where
    the reading gives none usable, the yaw where the quaternion is not finite or near zero.
    """
    yaw_rate = R[2, 0] * rate[0] + R[2, 1] * rate[1] + R[2, 2] * rate[2]
    rate_var = rotated_variance(rate_cov, R[2, 0], R[2, 1], R[2, 2])
    yaw = heading(R, orientation)
    yaw_var = rotated_variance(orientation_cov, 0.0, 0.0, 1.0) if math.isfinite(yaw) else math.nan
    return yaw_rate, rate_var, yaw, yaw_var


@njit
def heading(R, q):
    """Heading (rad) of base_link in the IMU's world frame from the IMU's orientation q (x, y,
    z, w; normalised here): atan2 of the world x and y components of base_link's x axis,
    R_world_imu (R^T e_x). NaN for a quaternion that is not finite or near zero."""
    norm2 = 0.0
    for c in q:
        if not math.isfinite(c):
            return math.nan
        norm2 += c * c
    norm = math.sqrt(norm2)
    if not norm > 0.5:
        return math.nan
    x, y, z, w = q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm
    ax, ay, az = R[0, 0], R[0, 1], R[0, 2]               # base_link's x axis in imu_link
    # rows 0 and 1 of the rotation matrix of (x, y, z, w)
    world_x = (1.0 - 2.0 * (y * y + z * z)) * ax + 2.0 * (x * y - z * w) * ay + 2.0 * (x * z + y * w) * az
    world_y = 2.0 * (x * y + z * w) * ax + (1.0 - 2.0 * (x * x + z * z)) * ay + 2.0 * (y * z - x * w) * az
    return math.atan2(world_y, world_x)


@njit
def rotated_variance(c, r0, r1, r2):
    """Variance of r @ e for r = (r0, r1, r2) and the covariance of e given row by row (c: 9
    numbers); NaN when an entry is not finite, c[0] is negative or the result is not positive."""
    for value in c:
        if not math.isfinite(value):
            return math.nan
    if c[0] < 0:
        return math.nan
    var = (r0 * (r0 * c[0] + r1 * c[1] + r2 * c[2]) + r1 * (r0 * c[3] + r1 * c[4] + r2 * c[5])
           + r2 * (r0 * c[6] + r1 * c[7] + r2 * c[8]))
    return var if var > 0 else math.nan
