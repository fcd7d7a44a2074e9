"""The IMU's mounting rotation (REP-145): from the IMU's own frame to base_link.

The mount is the static transform base_link -> imu_link, given as yaw, pitch, roll in radians in
the order static_transform_publisher takes them (R = Rz(yaw) Ry(pitch) Rx(roll)). An IMU mounted
upside down, as on the paper's robot, has roll = pi: its raw z rate has the opposite sign.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba.extending import register_jitable
from scipy.spatial.transform import Rotation

from diffbot.types import ImuSample, YawReading


@dataclass(frozen=True)
class MountConfig:
    """Orientation of imu_link in base_link, rad (config/estimation.yaml, section ``imu_mount``)."""
    yaw: float = 0.0
    pitch: float = 0.0
    roll: float = 0.0


_WORLD_Z = (0.0, 0.0, 1.0)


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
    """Turns IMU samples in imu_link into planar yaw readings of base_link."""

    def __init__(self, mount: MountConfig = MountConfig()):
        self.config = mount
        self.rotation = Rotation.from_euler('ZYX', [mount.yaw, mount.pitch, mount.roll])
        self._R = self.rotation.as_matrix()      # base_link <- imu_link
        self.z_row = tuple(self._R[2].tolist())   # base_link z component of an imu_link vector
        self._x_axis = tuple(self._R[0].tolist())  # base_link's x axis in imu_link

    @classmethod
    def from_quaternion(cls, q_xyzw) -> 'ImuMount':
        """The mount from a base_link -> imu_link transform's rotation (x, y, z, w)."""
        yaw, pitch, roll = Rotation.from_quat(q_xyzw).as_euler('ZYX')
        return cls(MountConfig(float(yaw), float(pitch), float(roll)))

    def to_base(self, sample: ImuSample) -> YawReading:
        """Yaw rate (and absolute yaw, when the IMU reports orientation) of base_link.

        Rate: the z component of R @ omega_imu. Yaw: the heading of base_link in the IMU's world
        frame, R_world_base = R_world_imu @ R^T. Variances are rotated the same way; NaN when the
        sample gives none (covariance missing, all zero, or marked unknown with -1).
        """
        wx, wy, wz = np.asarray(sample.angular_velocity, dtype=float).tolist()
        yaw_rate = base_yaw_rate(self.z_row, wx, wy, wz)
        rate_var = _rotated_variance(sample.angular_velocity_cov, self.z_row)
        yaw = yaw_var = math.nan
        if sample.orientation is not None:
            yaw = self._heading(np.asarray(sample.orientation, dtype=float).tolist())
            if math.isfinite(yaw):
                # REP-145 orientation covariance is about the fixed (world) axes: yaw is its z.
                yaw_var = _rotated_variance(sample.orientation_cov, _WORLD_Z)
        return YawReading(sample.stamp, yaw_rate, rate_var, yaw, yaw_var)

    def _heading(self, q_xyzw: list) -> float:
        """Heading of base_link in the IMU's world frame from the IMU's orientation quaternion
        (x, y, z, w; normalised here): atan2 of the world x and y components of base_link's x
        axis, R_world_imu @ (R^T e_x). NaN for a quaternion that is not finite or near zero."""
        if not all(map(math.isfinite, q_xyzw)):
            return math.nan
        norm = math.sqrt(sum(c * c for c in q_xyzw))
        if not norm > 0.5:
            return math.nan
        x, y, z, w = (c / norm for c in q_xyzw)
        ax, ay, az = self._x_axis
        # rows 0 and 1 of the rotation matrix of (x, y, z, w)
        world_x = (1.0 - 2.0 * (y * y + z * z)) * ax + 2.0 * (x * y - z * w) * ay + 2.0 * (x * z + y * w) * az
        world_y = 2.0 * (x * y + z * w) * ax + (1.0 - 2.0 * (x * x + z * z)) * ay + 2.0 * (y * z - x * w) * az
        return math.atan2(world_y, world_x)


@register_jitable
def base_yaw_rate(z_row, wx: float, wy: float, wz: float) -> float:
    """rad/s about base_link's z of an angular velocity (wx, wy, wz) in imu_link, rad/s; z_row:
    the mount's ``z_row``."""
    return z_row[0] * wx + z_row[1] * wy + z_row[2] * wz


def _rotated_variance(cov, row) -> float:
    """Variance of row @ e for a 3x3 covariance of e; NaN when cov is missing or not usable."""
    if cov is None:
        return math.nan
    c = np.asarray(cov, dtype=float).ravel().tolist()
    if len(c) != 9:
        return math.nan
    return rotated_variance(c, row)


@register_jitable
def rotated_variance(c, row) -> float:
    """Variance of row @ e (row: 3 numbers) for the covariance of e given row by row (c: 9
    numbers); NaN when an entry is not finite, c[0] is negative or the result is not positive."""
    for value in c:
        if not math.isfinite(value):
            return math.nan
    if c[0] < 0:
        return math.nan
    r0, r1, r2 = row[0], row[1], row[2]
    var = (r0 * (r0 * c[0] + r1 * c[1] + r2 * c[2]) + r1 * (r0 * c[3] + r1 * c[4] + r2 * c[5])
           + r2 * (r0 * c[6] + r1 * c[7] + r2 * c[8]))
    return var if var > 0 else math.nan
