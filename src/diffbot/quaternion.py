"""Planar rotations as quaternions (x, y, z, w), REP-103: a heading theta (rad) is a rotation
about z, counter-clockwise seen from above."""
from __future__ import annotations

import math


def quaternion_from_yaw(theta: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by theta (rad) about z."""
    return 0.0, 0.0, math.sin(0.5 * theta), math.cos(0.5 * theta)


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Heading (rad, in (-pi, pi]) of a quaternion's rotation about z: the z-y-x yaw angle."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
