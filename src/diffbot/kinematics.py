"""Differential-drive kinematics: wheel speeds and body velocity, encoders, arc integration.

Frames follow REP-103: base_link x forward, y left; theta counter-clockwise from the odom x axis.
The track width W is the distance between the wheels' contact points (the paper's 2l in eq 4).
Everything here is plain Python (the robot's side runs it without numba); the compiled estimators and
the simulator call the same functions from numba code (``diffbot.jit`` makes them callable there).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from diffbot.types import WheelAngles, WheelMotion, WheelTicks


@dataclass(frozen=True)
class RobotGeometry:
    """The robot's wheels and encoders; defaults are the paper's robot (config/robot.yaml).

    wheel_diameter: m. track_width: m, wheel contact to wheel contact.
    encoder_counts_per_motor_rev: counts per motor revolution as the encoder delivers them,
    before the quadrature multiplier. gear_ratio: motor revolutions per wheel revolution.
    quadrature_multiplier: counts the decoder makes of each encoder count (1, 2 or 4).
    left_encoder_sign, right_encoder_sign: +1 or -1 so that forward rolling counts up.
    left_motor_sign, right_motor_sign: +1 or -1 so that a positive command drives forward.
    counter_bits: width of the hardware counter (24 or 32), for wrap-around.
    max_wheel_speed: m/s; an encoder step implying more than this is a glitch, not motion.
    """
    wheel_diameter: float = 0.060
    track_width: float = 0.151
    encoder_counts_per_motor_rev: int = 12
    gear_ratio: float = 120.0
    quadrature_multiplier: int = 1
    left_encoder_sign: int = -1
    right_encoder_sign: int = 1
    left_motor_sign: int = -1
    right_motor_sign: int = 1
    counter_bits: int = 32
    max_wheel_speed: float = 2.0

    def __post_init__(self):
        if self.wheel_diameter <= 0 or self.track_width <= 0:
            raise ValueError('wheel_diameter and track_width must be positive')
        if self.counter_bits not in (16, 24, 32, 64):
            raise ValueError('counter_bits must be 16, 24, 32 or 64')
        for name in ('left_encoder_sign', 'right_encoder_sign', 'left_motor_sign', 'right_motor_sign'):
            if getattr(self, name) not in (-1, 1):
                raise ValueError(f'{name} must be +1 or -1')

    @property
    def wheel_radius(self) -> float:
        """m."""
        return self.wheel_diameter / 2.0

    @property
    def counts_per_wheel_rev(self) -> float:
        """Decoded counts per wheel revolution (1440 for the paper's robot)."""
        return self.encoder_counts_per_motor_rev * self.quadrature_multiplier * self.gear_ratio

    @property
    def metres_per_count(self) -> float:
        """Ground distance of one decoded count, m."""
        return math.pi * self.wheel_diameter / self.counts_per_wheel_rev


def body_from_wheels(v_right: float, v_left: float, track_width: float) -> tuple[float, float]:
    """(v, omega) of the body from wheel ground speeds (paper eqs 3 and 4, with 2l = W).

    v_right, v_left: m/s. Returns v in m/s and omega in rad/s.
    """
    return 0.5 * (v_right + v_left), (v_right - v_left) / track_width


def wheels_from_body(v: float, omega: float, track_width: float) -> tuple[float, float]:
    """(v_right, v_left) wheel ground speeds, m/s, for body speed v (m/s) and rate omega (rad/s)."""
    half = 0.5 * omega * track_width
    return v + half, v - half


def matrix(rows: int, cols: int, values: tuple) -> np.ndarray:
    """A rows x cols float array from its elements row by row. In numba-compiled code this is
    several times cheaper than np.array of nested lists (which builds the lists first)."""
    return np.array(values, dtype=np.float64).reshape(rows, cols)


def sinc(u: float) -> float:
    """sin(u)/u, smooth through 0."""
    if abs(u) < 1e-4:
        return 1.0 - u * u / 6.0
    return math.sin(u) / u


def dsinc(u: float) -> float:
    """Derivative of sin(u)/u, smooth through 0."""
    if abs(u) < 1e-4:
        return -u / 3.0
    return (u * math.cos(u) - math.sin(u)) / (u * u)


def arc_step(x: float, y: float, theta: float, ds: float, dtheta: float) -> tuple[float, float, float]:
    """Move a pose along a constant-curvature arc of length ds (m) turning by dtheta (rad).

    Exact for straight lines (dtheta = 0), arcs and turns in place (ds = 0): the chord of the arc,
    of length ds * sinc(dtheta / 2), points along the mean heading theta + dtheta / 2.
    """
    chord = ds * sinc(0.5 * dtheta)
    heading = theta + 0.5 * dtheta
    return x + chord * math.cos(heading), y + chord * math.sin(heading), theta + dtheta


def arc_step_jacobians(theta: float, ds: float, dtheta: float) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians of ``arc_step``: F = d(x', y', theta')/d(x, y, theta), G = d(...)/d(ds, dtheta)."""
    half = 0.5 * dtheta
    chord = ds * sinc(half)
    heading = theta + half
    c, s = math.cos(heading), math.sin(heading)
    F = matrix(3, 3, (1.0, 0.0, -chord * s,
                      0.0, 1.0, chord * c,
                      0.0, 0.0, 1.0))
    dchord_dds = sinc(half)
    dchord_ddtheta = 0.5 * ds * dsinc(half)
    G = matrix(3, 2, (dchord_dds * c, dchord_ddtheta * c - 0.5 * chord * s,
                      dchord_dds * s, dchord_ddtheta * s + 0.5 * chord * c,
                      0.0, 1.0))
    return F, G


def wheel_to_arc_matrix(track_width: float) -> np.ndarray:
    """M with (ds, dtheta) = M @ (d_right, d_left): ds = (d_r + d_l) / 2, dtheta = (d_r - d_l) / W."""
    return np.array([[0.5, 0.5], [1.0 / track_width, -1.0 / track_width]])


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Heading (rad) of a quaternion's rotation about z, REP-103."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def wrap_angle_float(angle: float) -> float:
    """Wrap one angle (rad, a float) to (-pi, pi] without numpy: Python's float % is numpy's mod,
    so the result is wrap_angle's bit for bit."""
    wrapped = (angle + math.pi) % (2.0 * math.pi) - math.pi
    return math.pi if wrapped == -math.pi else wrapped


def wrap_angle(angle):
    """Wrap an angle (rad, scalar or array) to (-pi, pi]."""
    if type(angle) is float:
        return wrap_angle_float(angle)
    wrapped = np.mod(np.asarray(angle) + np.pi, 2.0 * np.pi) - np.pi
    wrapped = np.where(wrapped == -np.pi, np.pi, wrapped)
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


class TickUnwrapper:
    """Turns raw, wrapping hardware counters into continuous wheel angles (rad, forward positive).

    The counter is ``geometry.counter_bits`` wide and signed; a step between readings is taken as
    the shortest way round, which is right as long as the wheel turns less than half the counter
    range between readings.
    """

    def __init__(self, geometry: RobotGeometry):
        self.geometry = geometry
        self._modulus = 1 << geometry.counter_bits
        self._last: Optional[WheelTicks] = None
        self._left = 0
        self._right = 0

    def _step(self, new: int, old: int) -> int:
        half = self._modulus // 2
        return (new - old + half) % self._modulus - half

    def update(self, ticks: WheelTicks) -> WheelAngles:
        """Accumulate one reading and return both wheels' angles since the first reading."""
        if self._last is not None:
            self._left += self._step(ticks.left, self._last.left)
            self._right += self._step(ticks.right, self._last.right)
        self._last = ticks
        rad_per_count = 2.0 * math.pi / self.geometry.counts_per_wheel_rev
        return WheelAngles(ticks.stamp,
                           self.geometry.left_encoder_sign * self._left * rad_per_count,
                           self.geometry.right_encoder_sign * self._right * rad_per_count)


class WheelMotionTracker:
    """Turns successive wheel angles into wheel ground motions, rejecting impossible ones.

    A reading whose stamp does not advance, or which implies a wheel ground speed above
    ``geometry.max_wheel_speed``, is rejected and counted; the reference reading is kept, so a
    single glitch loses nothing. After ``max_consecutive_rejections`` jumps in a row the jump is
    taken as a counter reset: the tracker re-anchors on the new reading (motion across the reset is
    lost, and counted in ``resets``).
    """

    def __init__(self, geometry: RobotGeometry, max_consecutive_rejections: int = 3):
        self.geometry = geometry
        self.max_consecutive_rejections = max_consecutive_rejections
        self._ref: Optional[WheelAngles] = None
        self._consecutive = 0
        self.rejected_stamp = 0
        self.rejected_jump = 0
        self.resets = 0

    @property
    def rejections(self) -> int:
        return self.rejected_stamp + self.rejected_jump

    def reset(self) -> None:
        """Forget the reference reading (after a clock jump, say)."""
        self._ref = None
        self._consecutive = 0

    def update(self, angles: WheelAngles) -> Optional[WheelMotion]:
        """Return the motion since the previous accepted reading, or None (first or rejected)."""
        if not (math.isfinite(angles.left) and math.isfinite(angles.right) and math.isfinite(angles.stamp)):
            self.rejected_jump += 1
            return None
        if self._ref is None:
            self._ref = angles
            return None
        dt = angles.stamp - self._ref.stamp
        if dt <= 0.0:
            self.rejected_stamp += 1
            return None
        r = self.geometry.wheel_radius
        d_left = (angles.left - self._ref.left) * r
        d_right = (angles.right - self._ref.right) * r
        if max(abs(d_left), abs(d_right)) > self.geometry.max_wheel_speed * dt:
            self.rejected_jump += 1
            self._consecutive += 1
            if self._consecutive >= self.max_consecutive_rejections:
                self.resets += 1
                self._ref = angles
                self._consecutive = 0
            return None
        self._consecutive = 0
        self._ref = angles
        return WheelMotion(angles.stamp, dt, d_left, d_right)
