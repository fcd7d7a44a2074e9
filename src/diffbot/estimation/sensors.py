"""Sensor readings -> measurements: the only place that knows how each sensor is fused.

Which quantities of each sensor are fused is configurable (like robot_localization's per-sensor
selection). A sensor's own covariance is used when it is valid; otherwise the configured variance.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Optional

import numpy as np
from numba.extending import register_jitable

from diffbot.estimation.measurement import Measurement
from diffbot.kinematics import RobotGeometry, body_from_wheels
from diffbot.types import BodyTwist, WheelMotion, YawReading


@dataclass(frozen=True)
class SensorSettings:
    """One sensor's fusion settings.

    fuse: the quantities taken from it (a subset of what it offers; empty switches it off).
    variance: fallback variance per quantity offered, in the quantity's unit squared, used when
      the message carries no valid covariance (or always, with use_message_covariance false).
    """
    fuse: tuple = ()
    variance: tuple = ()
    use_message_covariance: bool = True


@dataclass(frozen=True)
class SensorsConfig:
    """config/estimation.yaml, section ``sensors``.

    encoders offers (v_right, v_left, v, omega); their variances add to the quantisation noise of
    a speed made from two readings, (metres_per_count / dt)^2 / 6 per wheel, and to the scrub of
    a turn, (turn_slip_fraction * (v_r - v_l) / 2)^2 per wheel: what a turn's sideways sliding
    leaves after the EKF's track_width_multiplier. omega is (v_r - v_l) over the EKF's effective
    track width. After standstill_readings readings without a single count on
    either wheel the robot is standing still: the speeds are fused as zero with
    standstill_variance (a zero-velocity update, which pins the gyro bias at rest).
    gyro offers (yaw_rate,).
    imu_orientation offers (yaw,) (absolute heading; off by default). odometry offers (v, omega)
    from a base's nav_msgs/Odometry twist.
    """
    encoders: SensorSettings = SensorSettings(('v_right', 'v_left'), (1e-4, 1e-4, 1e-4, 1e-3))
    gyro: SensorSettings = SensorSettings(('yaw_rate',), (4e-4,))
    imu_orientation: SensorSettings = SensorSettings((), (1e-3,))
    odometry: SensorSettings = SensorSettings(('v', 'omega'), (1e-3, 1e-3))
    turn_slip_fraction: float = 0.05
    standstill_readings: int = 5
    standstill_variance: float = 1e-8


OFFERED = {
    'encoders': ('v_right', 'v_left', 'v', 'omega'),
    'gyro': ('yaw_rate',),
    'imu_orientation': ('yaw',),
    'odometry': ('v', 'omega'),
}


@dataclass(frozen=True)
class _Selection:
    """What is fused of one sensor: the quantities, their positions among those it offers, and
    their fallback variances."""
    source: str
    quantities: tuple
    positions: tuple
    fallback: tuple
    use_message_covariance: bool

    def measurement(self, stamp: float, values, variances=None) -> Measurement:
        """The measurement of the fused quantities from all offered ``values`` (and the message's
        ``variances`` of them, used where valid when the settings say so)."""
        z, r = [], []
        for i, fallback in zip(self.positions, self.fallback):
            var = variances[i] if variances is not None and self.use_message_covariance else math.nan
            z.append(values[i])
            r.append(var if math.isfinite(var) and var > 0 else fallback)
        return Measurement(stamp, self.source, self.quantities, np.array(z), _diagonal(r))


def _diagonal(variances: list) -> np.ndarray:
    """np.diag(variances), written out for the one and two quantities sensors send."""
    if len(variances) == 1:
        return np.array([variances])
    if len(variances) == 2:
        return np.array([[variances[0], 0.0], [0.0, variances[1]]])
    return np.diag(variances)


def _selection(name: str, settings: SensorSettings) -> Optional[_Selection]:
    """The selection ``settings`` make of sensor ``name``'s quantities; None when nothing is fused."""
    offered = OFFERED[name]
    unknown = [q for q in settings.fuse if q not in offered]
    if unknown:
        raise ValueError(f'sensors.{name}.fuse: {unknown[0]!r} is not offered (offered: {offered})')
    positions = tuple(i for i, q in enumerate(offered) if q in settings.fuse)
    if not positions:
        return None
    fallback = tuple(settings.variance[i] if len(settings.variance) > i else 1e-3 for i in positions)
    return _Selection(name, tuple(offered[i] for i in positions), positions, fallback,
                      settings.use_message_covariance)


@register_jitable
def encoder_variances(v_right: float, v_left: float, dt: float, turn_track_width: float,
                      metres_per_count: float, turn_slip_fraction: float, floor) -> tuple:
    """Variances of (v_right, v_left, v, omega) measured by encoders over dt s: the quantisation
    of a speed made from two readings plus a turn's scrub, per wheel, over the floor (4 values).
    Speeds m/s, widths and counts m; variances (m/s)^2 and (rad/s)^2."""
    wheel = (metres_per_count / dt) ** 2 / 6.0                      # per wheel, m^2/s^2
    scrub = (turn_slip_fraction * 0.5 * (v_right - v_left)) ** 2      # per wheel
    return (wheel + scrub + floor[0], wheel + scrub + floor[1], wheel / 2 + floor[2],
            2 * (wheel + scrub) / turn_track_width ** 2 + floor[3])


class SensorModels:
    """Turns core readings into EKF measurements according to a SensorsConfig."""

    def __init__(self, geometry: RobotGeometry = RobotGeometry(), config: SensorsConfig = SensorsConfig(),
                 turn_track_width: float = 0.0):
        self.geometry = geometry
        self.config = config
        self.turn_track_width = turn_track_width or geometry.track_width   # m, for omega
        self._still_readings = 0
        # encoders: their variances are computed per reading (the configured ones are a floor)
        self._encoders = _selection('encoders', replace(config.encoders, use_message_covariance=True))
        self.encoder_floor = tuple(config.encoders.variance) + (1e-3,) * (4 - len(config.encoders.variance))
        self._standstill = _selection('encoders', SensorSettings(('v_right', 'v_left'), (config.standstill_variance,) * 2,
                                                                 use_message_covariance=False))
        self._gyro = _selection('gyro', config.gyro)
        self._imu_orientation = _selection('imu_orientation', config.imu_orientation)
        self._odometry = _selection('odometry', config.odometry)

    def selections(self) -> dict:
        """What is fused of each sensor (None where nothing is): 'encoders', 'standstill' (the
        zero-velocity update), 'gyro', 'imu_orientation', 'odometry'."""
        return {'encoders': self._encoders, 'standstill': self._standstill, 'gyro': self._gyro,
                'imu_orientation': self._imu_orientation, 'odometry': self._odometry}

    def encoders(self, m: WheelMotion) -> Optional[Measurement]:
        """Mean wheel speeds over the interval (paper eq 11 observes the wheel-speed states)."""
        c = self.config
        half_count = 0.5 * self.geometry.metres_per_count
        moved = abs(m.d_left) > half_count or abs(m.d_right) > half_count
        self._still_readings = 0 if moved else self._still_readings + 1
        W = self.turn_track_width
        v, omega = body_from_wheels(m.v_right, m.v_left, W)
        values = (m.v_right, m.v_left, v, omega)
        if self._still_readings >= c.standstill_readings:
            return self._standstill.measurement(m.stamp, values)
        if self._encoders is None:
            return None
        variances = encoder_variances(m.v_right, m.v_left, m.dt, W, self.geometry.metres_per_count,
                                      c.turn_slip_fraction, self.encoder_floor)
        return self._encoders.measurement(m.stamp, values, variances)

    def gyro(self, r: YawReading) -> Optional[Measurement]:
        return self._gyro and self._gyro.measurement(r.stamp, (r.yaw_rate,), (r.yaw_rate_var,))

    def imu_orientation(self, r: YawReading) -> Optional[Measurement]:
        if self._imu_orientation is None or not r.has_yaw:
            return None
        return self._imu_orientation.measurement(r.stamp, (r.yaw,), (r.yaw_var,))

    def odometry(self, t: BodyTwist) -> Optional[Measurement]:
        cov = (t.cov[0, 0], t.cov[1, 1]) if t.cov is not None else None
        return self._odometry and self._odometry.measurement(t.stamp, (t.v, t.omega), cov)
