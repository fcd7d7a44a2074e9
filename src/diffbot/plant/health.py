"""The robot side's sensor streams watched (diffbot.diagnostics.SensorMonitor), and when the
robot side reports them.

- ``encoder_monitor``: the encoder stream; the encoders count as frozen when both wheels'
  readings stay identical while a motor is driven.
- ``imu_monitor``: an IMU stream, frozen after IMU_FROZEN_AFTER s of identical samples, clipped
  near the gyro's full scale; ``calibration_health`` adds the BNO055's own calibration state.
- ``DiagnosticsSchedule``: every period s of plant time, and at once when what is reported changes.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Optional

from diffbot.diagnostics import Health, Level, SensorHealthConfig, SensorMonitor
from diffbot.plant.config import PlantSupervisionConfig

IMU_FROZEN_AFTER = 0.25                     # s of identical IMU samples that mean a stuck chip


def encoder_monitor(config: PlantSupervisionConfig, nominal_rate: float,
                    stop_when_blind: bool) -> SensorMonitor:
    """The encoder stream's SensorMonitor: lost after encoders.timeout s (late after half of
    it), frozen when both wheels' readings stay identical for encoders.frozen_time s while a
    motor is driven (feed ``changing`` accordingly), slow below diagnostics.min_rate_fraction of
    ``nominal_rate`` (Hz)."""
    e, d = config.encoders, config.diagnostics
    health = SensorHealthConfig(min_rate=d.min_rate_fraction * nominal_rate, window=d.rate_window,
                                stale_after=0.5 * e.timeout, silent_after=e.timeout,
                                frozen_after=e.frozen_time)
    stopped = '; the motors are stopped until they come back' if stop_when_blind else ''
    return SensorMonitor('wheel encoder', health,
                         check=f'check the encoder driver and its wiring (docs/hardware.md){stopped}',
                         frozen_hint='while the motors are driven: the encoder driver has stopped '
                                     'updating (kernel module, microcontroller, cable) or both '
                                     'wheels are blocked',
                         frozen_level=Level.ERROR)


def imu_monitor(config: PlantSupervisionConfig, name: str, nominal_rate: float,
                gyro_full_scale: float = math.inf) -> SensorMonitor:
    """An IMU stream's SensorMonitor: lost after diagnostics.imu_timeout s, frozen after 0.25 s
    of identical samples (a real IMU's noise differs from one sample to the next; at 100 Hz,
    25 equal samples are a stuck chip or bus), clipped at 99.5 % of gyro_full_scale (rad/s)."""
    d = config.diagnostics
    health = SensorHealthConfig(min_rate=d.min_rate_fraction * nominal_rate, window=d.rate_window,
                                stale_after=0.5 * d.imu_timeout, silent_after=d.imu_timeout,
                                frozen_after=IMU_FROZEN_AFTER,
                                clip_level=0.995 * gyro_full_scale)
    return SensorMonitor(name, health, check='check its wiring and the I2C bus (docs/hardware.md)')


def calibration_health(health: Health, chip: str, calibration, mode: str) -> Health:
    """An IMU's Health with its chip's own calibration: a BNO055 that is not fully calibrated
    for its fusion ``mode`` (``calibration``: its CalibrationStatus, None for a chip without
    one) is WARN when the stream itself is OK, saying how to calibrate it."""
    if health.level != Level.OK or calibration is None or calibration.complete_for(mode):
        return health
    return dataclasses.replace(
        health, level=Level.WARN,
        message=f'{chip} not fully calibrated ({calibration}): hold it still (gyro), turn it '
                f'through six orientations (accel), move it in a figure eight (mag); see '
                f'docs/hardware.md')


class DiagnosticsSchedule:
    """When to publish: every period s of plant time, and at once when ``key`` changes."""

    def __init__(self, period: float):
        self.period = period
        self._next = -math.inf
        self._key: Optional[tuple] = None

    def due(self, now: float, key) -> bool:
        if now >= self._next or key != self._key or now < self._next - self.period:
            self._next = now + self.period
            self._key = key
            return True
        return False
