"""Simple ImuSample sources for the emulated IMUs when no simulator drives them.

The emulated chips take any callable returning the current ImuSample; the simulator's IMU model
is the real one. ``SteadyImu`` is a level sensor at rest or turning steadily about z, for the
``--emulated`` checks and for tests that need exact, noise-free values.
"""
from __future__ import annotations

import math
import time
from typing import Callable

import numpy as np

from diffbot.types import ImuSample

STANDARD_GRAVITY = 9.80665


def yaw_quaternion(yaw: float) -> np.ndarray:
    """(x, y, z, w) of a rotation by ``yaw`` rad about z."""
    return np.array([0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)])


class SteadyImu:
    """A level IMU turning about z at ``yaw_rate`` (rad/s; may be changed at any time), from yaw0.

    Angular velocity (0, 0, yaw_rate) + gyro_bias (rad/s); specific force (0, 0, +g) plus
    accel_bias (m/s^2); orientation the true yaw, integrated on ``clock`` (s). gyro_noise
    (rad/s) and accel_noise (m/s^2): standard deviations of white noise added to each sample
    (0: exact values), drawn from a generator seeded with ``seed``.
    """

    def __init__(self, yaw_rate: float = 0.0, yaw0: float = 0.0, gyro_bias=(0.0, 0.0, 0.0),
                 accel_bias=(0.0, 0.0, 0.0), clock: Callable[[], float] = time.monotonic,
                 gyro_noise: float = 0.0, accel_noise: float = 0.0, seed: int = 0):
        self.yaw_rate = yaw_rate
        self.yaw = yaw0
        self.gyro_bias = np.asarray(gyro_bias, dtype=float)
        self.accel_bias = np.asarray(accel_bias, dtype=float)
        self.gyro_noise = gyro_noise
        self.accel_noise = accel_noise
        self.clock = clock
        self._rng = np.random.default_rng(seed)
        self._t = clock()

    def __call__(self) -> ImuSample:
        t = self.clock()
        self.yaw += self.yaw_rate * (t - self._t)
        self._t = t
        gyro = np.array([0.0, 0.0, self.yaw_rate]) + self.gyro_bias
        accel = np.array([0.0, 0.0, STANDARD_GRAVITY]) + self.accel_bias
        if self.gyro_noise:
            gyro += self._rng.normal(0.0, self.gyro_noise, 3)
        if self.accel_noise:
            accel += self._rng.normal(0.0, self.accel_noise, 3)
        return ImuSample(stamp=t, angular_velocity=gyro, orientation=yaw_quaternion(self.yaw),
                         linear_acceleration=accel)
