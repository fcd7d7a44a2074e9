"""The Adafruit BNO055 through ``adafruit_bno055.BNO055_I2C``: gyro, accelerometer, fused quaternion.

Readings (imu_link, the chip's axes): angular velocity from the gyro registers in rad/s (the
library's scale, 1/16 deg/s per bit); specific force from the accelerometer registers (gravity
included, 0.01 m/s^2 per bit); orientation from the fused quaternion (2^-14 per bit), reordered
from the chip's (w, x, y, z) to ImuSample's (x, y, z, w).

The chip forgets its calibration at every power-up. Its calibration offsets (accelerometer,
magnetometer, gyro offsets and the two radii, raw register values) are restored from a JSON file
at start-up and saved to it when the driver closes with the chip fully calibrated, or on request
(``python -m diffbot check-imu --save-calibration``). Starting the chip takes about 0.8 s: the
library resets it and waits for the reset to finish.
"""
from __future__ import annotations

import json
import logging
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from diffbot.drivers.config import Bno055Config
from diffbot.drivers.errors import ImuReadError
from diffbot.types import ImuSample

log = logging.getLogger(__name__)

DEFAULT_ADDRESS = 0x28
#: Quaternions whose norm is further than this from 1 are not orientations (the chip gives zeros
#: until its fusion has started).
_QUATERNION_NORM_TOLERANCE = 0.01


def _mode_values() -> dict:
    import adafruit_bno055 as lib
    return {'ndof': lib.NDOF_MODE, 'ndof_fmc_off': lib.NDOF_FMC_OFF_MODE, 'imuplus': lib.IMUPLUS_MODE}


class CalibrationFileError(ValueError):
    """A calibration file is unreadable or holds values a BNO055 cannot take."""


@dataclass(frozen=True)
class CalibrationStatus:
    """The chip's self-assessed calibration, 0 (none) to 3 (full), per part."""
    system: int
    gyro: int
    accel: int
    mag: int

    @property
    def fully_calibrated(self) -> bool:
        return self.system == self.gyro == self.accel == self.mag == 3

    def complete_for(self, mode: str) -> bool:
        """Calibrated for a fusion mode: 'imuplus' does not use the magnetometer (whose status
        then stays 0), the other modes need every part at 3."""
        if mode == 'imuplus':
            return self.gyro == self.accel == 3
        return self.fully_calibrated

    def __str__(self) -> str:
        return f'sys {self.system} gyro {self.gyro} accel {self.accel} mag {self.mag}'


@dataclass(frozen=True)
class CalibrationOffsets:
    """The BNO055's calibration registers, raw signed 16-bit values as the chip holds them.

    accelerometer, magnetometer, gyroscope: (x, y, z) offsets. accelerometer_radius,
    magnetometer_radius: the two radius registers.
    """
    accelerometer: tuple
    magnetometer: tuple
    gyroscope: tuple
    accelerometer_radius: int
    magnetometer_radius: int

    def __post_init__(self):
        for name in ('accelerometer', 'magnetometer', 'gyroscope'):
            value = getattr(self, name)
            if len(value) != 3 or not all(_is_int16(v) for v in value):
                raise CalibrationFileError(f'{name} offsets must be three 16-bit integers, got {value!r}')
        for name in ('accelerometer_radius', 'magnetometer_radius'):
            if not _is_int16(getattr(self, name)):
                raise CalibrationFileError(f'{name} must be a 16-bit integer, got {getattr(self, name)!r}')


def _is_int16(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and -32768 <= value <= 32767


def save_offsets(path: str | Path, offsets: CalibrationOffsets,
                 status: Optional[CalibrationStatus] = None) -> Path:
    """Write offsets (and the status they were taken at) as JSON; atomic, parents created."""
    path = Path(path).expanduser()
    path.parent.mkdir(parents=True, exist_ok=True)
    data = {'chip': 'BNO055', 'saved_at': time.strftime('%Y-%m-%dT%H:%M:%S%z'),
            'offsets': {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(offsets).items()}}
    if status is not None:
        data['status_when_saved'] = asdict(status)
    tmp = path.with_name(path.name + '.tmp')
    tmp.write_text(json.dumps(data, indent=2) + '\n')
    os.replace(tmp, path)
    return path


def load_offsets(path: str | Path) -> CalibrationOffsets:
    """Read offsets written by save_offsets; CalibrationFileError names what is wrong."""
    path = Path(path).expanduser()
    try:
        data = json.loads(path.read_text())
        raw = data['offsets']
        return CalibrationOffsets(accelerometer=tuple(raw['accelerometer']),
                                  magnetometer=tuple(raw['magnetometer']),
                                  gyroscope=tuple(raw['gyroscope']),
                                  accelerometer_radius=raw['accelerometer_radius'],
                                  magnetometer_radius=raw['magnetometer_radius'])
    except OSError as exc:
        raise CalibrationFileError(f'cannot read {path}: {exc.strerror}') from None
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise CalibrationFileError(f'{path} is not a BNO055 calibration file ({exc!r})') from None


class Bno055Chip:
    """One BNO055 on an I2C bus, in a fusion mode; see the module docstring.

    bus: busio.I2C or the emulated bus. address: 7-bit I2C address. config: Bno055Config.
    sleep: waits, s (for the gyro-calibration wait only; the library sleeps on its own).
    """
    name = 'BNO055'
    has_orientation = True

    def __init__(self, bus, address: int, config: Bno055Config,
                 sleep: Callable[[float], None] = time.sleep,
                 clock: Callable[[], float] = time.monotonic):
        import adafruit_bno055
        self.config = config
        self._mode = _mode_values()[config.mode]
        self._sleep = sleep
        self._clock = clock
        self.recoveries = 0
        self.invalid_orientations = 0
        self._saved = False
        self.sensor = adafruit_bno055.BNO055_I2C(bus, address)
        self._start()
        self._wait_for_gyro_calibration()

    @property
    def calibration_path(self) -> Optional[Path]:
        return Path(self.config.calibration_file).expanduser() if self.config.calibration_file else None

    def _start(self) -> None:
        """Restore the saved calibration (if any) and enter the configured fusion mode."""
        path = self.calibration_path
        if path is not None and path.exists():
            try:
                self.write_offsets(load_offsets(path))
                log.info('BNO055 calibration offsets restored from %s', path)
            except CalibrationFileError as exc:
                log.warning('BNO055 calibration not restored: %s', exc)
        self.sensor.mode = self._mode

    def _wait_for_gyro_calibration(self) -> None:
        deadline = self._clock() + self.config.gyro_calibration_wait
        status = self.calibration_status()
        while status.gyro < 3 and self._clock() < deadline:
            self._sleep(0.1)
            status = self.calibration_status()
        if status.gyro < 3 and self.config.gyro_calibration_wait > 0:
            log.warning('BNO055 gyro not calibrated after %.1f s (%s); keep the robot still',
                        self.config.gyro_calibration_wait, status)
        log.info('BNO055 calibration status: %s', status)

    def calibration_status(self) -> CalibrationStatus:
        return CalibrationStatus(*self.sensor.calibration_status)

    def read_offsets(self) -> CalibrationOffsets:
        """The chip's current calibration offsets (the library switches to CONFIG mode and back)."""
        s = self.sensor
        return CalibrationOffsets(tuple(s.offsets_accelerometer), tuple(s.offsets_magnetometer),
                                  tuple(s.offsets_gyroscope), s.radius_accelerometer,
                                  s.radius_magnetometer)

    def write_offsets(self, offsets: CalibrationOffsets) -> None:
        s = self.sensor
        s.offsets_accelerometer = tuple(offsets.accelerometer)
        s.offsets_magnetometer = tuple(offsets.magnetometer)
        s.offsets_gyroscope = tuple(offsets.gyroscope)
        s.radius_accelerometer = offsets.accelerometer_radius
        s.radius_magnetometer = offsets.magnetometer_radius

    def save_calibration(self, path: str | Path | None = None) -> Path:
        """Save the chip's offsets to ``path`` (default: config.calibration_file)."""
        path = path if path is not None else self.calibration_path
        if path is None:
            raise ValueError('no calibration file configured (bno055.calibration_file)')
        status = self.calibration_status()
        saved = save_offsets(path, self.read_offsets(), status)
        self._saved = True
        log.info('BNO055 calibration offsets saved to %s (%s)', saved, status)
        return saved

    def read(self, stamp: float) -> ImuSample:
        """One raw sample; raises OSError on a bus error, ImuReadError if the chip was reset."""
        s = self.sensor
        gyro = s.gyro
        accel = s.acceleration
        quat = s.quaternion
        if None in gyro or None in accel or None in quat:
            self._recover()
        w, x, y, z = quat
        orientation = np.array([x, y, z, w])
        if abs(np.linalg.norm(orientation) - 1.0) > _QUATERNION_NORM_TOLERANCE:
            self.invalid_orientations += 1
            orientation = None
        return ImuSample(stamp=stamp, angular_velocity=np.array(gyro, dtype=float),
                         orientation=orientation, linear_acceleration=np.array(accel, dtype=float))

    def _recover(self) -> None:
        """The chip left its fusion mode (a brown-out reset): restore calibration and mode."""
        self.recoveries += 1
        mode = self.sensor.mode
        self._start()
        raise ImuReadError(f'BNO055 was found in mode {mode:#x}; restarted in {self.config.mode}')

    def close(self) -> None:
        """Save the calibration if so configured, not yet saved in this session, and the chip is
        fully calibrated."""
        if self._saved or not (self.config.save_calibration_on_close and self.calibration_path):
            return
        status = self.calibration_status()
        if status.complete_for(self.config.mode):
            self.save_calibration()
        else:
            log.info('BNO055 calibration not saved: not fully calibrated (%s)', status)
