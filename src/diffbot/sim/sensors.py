"""The simulated sensors: quantised wheel encoders and an IMU (gyro, accelerometer, fused
orientation), each with its latency, jitter and dropouts.

A reading's ``stamp`` is the time of measurement; it is delivered at stamp + latency + an
exponentially distributed jitter, but never before the same sensor's previous reading (one ROS
topic stays in order). Each sensor draws from its own numpy Generator, a fixed number of values
per sample, so switching one feature off does not change another's noise.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Union

import numpy as np

from diffbot.kinematics import RobotGeometry
from diffbot.sim.config import EncoderConfig, ImuConfig
from diffbot.sim.plant import GRAVITY
from diffbot.types import ImuSample, WheelAngles

Reading = Union[WheelAngles, ImuSample]


@dataclass(frozen=True)
class Delivery:
    """A sensor reading and the simulated time it reaches its consumer (s, >= reading.stamp)."""
    delivered_at: float
    reading: Reading


def mount_matrix(yaw: float, pitch: float, roll: float) -> tuple[tuple[float, ...], ...]:
    """R = Rz(yaw) Ry(pitch) Rx(roll), rows of floats: base_link vector = R @ imu_link vector."""
    cy, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    return ((cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
            (sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
            (-sp, cp * sr, cp * cr))


def mount_quaternion(yaw: float, pitch: float, roll: float) -> tuple[float, float, float, float]:
    """The same rotation as mount_matrix as a quaternion (x, y, z, w)."""
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    return (sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy)


class _Transport:
    """Latency, jitter, dropouts and the in-order queue of one sensor's deliveries."""

    def __init__(self, latency: float, jitter: float, dropout_probability: float):
        self.latency, self.jitter, self.dropout_probability = latency, jitter, dropout_probability
        self.dropout_windows: list[tuple[float, float]] = []    # [start, end) of measurement time
        self.queue: deque = deque()
        self._last = -math.inf
        self.dropped = 0

    def send(self, reading: Reading, u_drop: float, u_jitter: float) -> None:
        """Queue a reading, or lose it; u_drop, u_jitter: uniform draws in [0, 1)."""
        stamp = reading.stamp
        if u_drop < self.dropout_probability or (self.dropout_windows and any(
                a <= stamp < b for a, b in self.dropout_windows)):
            self.dropped += 1
            return
        at = stamp + self.latency - self.jitter * math.log1p(-u_jitter)
        if at < self._last:
            at = self._last
        self._last = at
        self.queue.append(Delivery(at, reading))

    def take(self, t: float) -> list[Delivery]:
        """Remove and return the deliveries due by t (s), in delivery order."""
        queue, out = self.queue, []
        while queue and queue[0].delivered_at <= t:
            out.append(queue.popleft())
        return out


class EncoderSensor:
    """Both wheel encoders: counts floor(phi / count + phase), delivered as WheelAngles (rad).

    The phase (a fraction of a count, drawn per wheel) places the wheels' initial positions
    between two counts. The same counts feed the plant-side wheel-speed loop, without the
    transport (the Pi reads the counter directly).
    """

    def __init__(self, config: EncoderConfig, geometry: RobotGeometry, rng: np.random.Generator):
        self.config = config
        self.rad_per_count = 2.0 * math.pi / geometry.counts_per_wheel_rev
        self._counts_per_rad = 1.0 / self.rad_per_count
        self._rng = rng
        self.phase_left, self.phase_right = (float(p) for p in rng.random(2))
        self.transport = _Transport(config.latency, config.jitter, config.dropout_probability)

    def counts(self, phi_left: float, phi_right: float) -> tuple[int, int]:
        """Counter values for wheel rotations phi (rad, forward positive)."""
        return (math.floor(phi_left * self._counts_per_rad + self.phase_left),
                math.floor(phi_right * self._counts_per_rad + self.phase_right))

    def sample(self, stamp: float, phi_left: float, phi_right: float) -> None:
        """Measure at stamp (s) and queue the reading."""
        left, right = self.counts(phi_left, phi_right)
        u_drop, u_jitter = self._rng.random(2).tolist()
        reading = WheelAngles(stamp, left * self.rad_per_count, right * self.rad_per_count)
        self.transport.send(reading, u_drop, u_jitter)


class ImuSensor:
    """Gyro, accelerometer and (optionally) fused orientation, reported in imu_link.

    Gyro, per axis: (1 + scale_error) * true rate + bias + noise, with the bias a random walk
    and the noise's standard deviation sqrt(noise_std^2 + (noise_per_wheel_speed * s)^2), s the
    mean wheel speed (vibration). Accelerometer: specific force (v', v w, g) in base_link rotated
    into imu_link, plus noise. Orientation: imu_link in a world frame whose heading is odom's
    plus heading_offset plus a drift (steady rate and random walk). The truth is planar: base_link
    rotates about z only.
    """

    def __init__(self, config: ImuConfig, rng: np.random.Generator):
        self.config = config
        self._rng = rng
        m = config.mount
        R = mount_matrix(m.yaw, m.pitch, m.roll)
        self._z_to_imu = R[2]                                   # imu components of base z
        self._x_to_imu, self._y_to_imu = R[0], R[1]
        self._q_mount = mount_quaternion(m.yaw, m.pitch, m.roll)
        self.period = 1.0 / config.rate
        gyro, accel, orient = config.gyro, config.accelerometer, config.orientation
        self.bias = list(gyro.bias)
        self._walk = gyro.bias_random_walk * math.sqrt(self.period)
        self._gain = 1.0 + gyro.scale_error
        self._gain_z = tuple(self._gain * z for z in self._z_to_imu)   # reading per rad/s of true yaw rate
        self._gravity = tuple(z * GRAVITY for z in self._z_to_imu)     # specific force at rest, imu_link
        self._accelerometer_enabled = accel.enabled
        self._rate_var0 = gyro.noise_std ** 2
        self._rate_k2 = gyro.noise_per_wheel_speed ** 2
        self._acc_var0 = accel.noise_std ** 2
        self._acc_k2 = accel.noise_per_wheel_speed ** 2
        self._heading_walk = orient.heading_random_walk * math.sqrt(self.period)
        self.heading_drift = 0.0                                # rad, random-walk part
        self._rate_cov = _frozen(np.diag([gyro.reported_std ** 2] * 3))
        self._orientation_cov = _frozen(np.diag([orient.reported_std ** 2] * 3))
        self.transport = _Transport(config.latency, config.jitter, config.dropout_probability)

    def add_bias(self, delta) -> None:
        """Step the gyro bias by delta (rad/s, x, y, z in imu_link)."""
        for i in range(3):
            self.bias[i] += delta[i]

    def sample(self, stamp: float, omega: float, accel: float, v: float, wheel_speed: float,
               theta: float) -> None:
        """Measure at stamp (s) and queue the sample.

        omega: true yaw rate of base_link, rad/s. accel: dv/dt, m/s^2; v: forward speed, m/s.
        wheel_speed: mean |wheel surface speed|, m/s. theta: true heading in odom, rad.
        """
        n = self._rng.standard_normal(10).tolist()
        u_drop, u_jitter = self._rng.random(2).tolist()
        s2 = wheel_speed * wheel_speed
        sigma = math.sqrt(self._rate_var0 + self._rate_k2 * s2)
        bias, walk, gz = self.bias, self._walk, self._gain_z
        bias[0] += walk * n[3]
        bias[1] += walk * n[4]
        bias[2] += walk * n[5]
        rate = np.array((gz[0] * omega + bias[0] + sigma * n[0],
                         gz[1] * omega + bias[1] + sigma * n[1],
                         gz[2] * omega + bias[2] + sigma * n[2]))
        acceleration = None
        if self._accelerometer_enabled:
            sigma = math.sqrt(self._acc_var0 + self._acc_k2 * s2)
            fy = v * omega
            xi, yi, g = self._x_to_imu, self._y_to_imu, self._gravity
            acceleration = np.array((xi[0] * accel + yi[0] * fy + g[0] + sigma * n[6],
                                     xi[1] * accel + yi[1] * fy + g[1] + sigma * n[7],
                                     xi[2] * accel + yi[2] * fy + g[2] + sigma * n[8]))
        orientation = orientation_cov = None
        orient = self.config.orientation
        self.heading_drift += self._heading_walk * n[9]
        if orient.enabled:
            heading = theta + orient.heading_offset + orient.heading_drift_rate * stamp + self.heading_drift
            az, aw = math.sin(0.5 * heading), math.cos(0.5 * heading)
            bx, by, bz, bw = self._q_mount
            # q_world_imu = q_world_base (a yaw) * q_base_imu
            orientation = np.array((aw * bx - az * by, aw * by + az * bx,
                                    aw * bz + az * bw, aw * bw - az * bz))
            orientation_cov = self._orientation_cov
        sample = ImuSample(stamp, rate, self._rate_cov, orientation, orientation_cov, acceleration)
        self.transport.send(sample, u_drop, u_jitter)


def _frozen(array: np.ndarray) -> np.ndarray:
    """A read-only array, safe to share between samples."""
    array.setflags(write=False)
    return array
