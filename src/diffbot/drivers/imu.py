"""The IMU reader: one door for both chips, turning their readings into ImuSample.

A chip driver (``bno055.Bno055Chip``, ``mpu6050.Mpu6050Chip``) knows its registers and returns raw
samples in imu_link (the chip's own axes, REP-145): angular velocity in rad/s, specific force in
m/s^2 (what an accelerometer measures: +9.81 on z when level and still, as sensor_msgs/Imu has it)
and, for the BNO055, the fused orientation as a quaternion (x, y, z, w). The reader adds what is
common: the gyro bias measured at start-up while the robot stands still is subtracted, the
configured variances are attached, and I2C errors are retried and counted instead of raised.

The mounting rotation (imu_link -> base_link) is not applied here; that is the estimator's door.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, replace
from typing import Callable, Optional, Protocol

import numpy as np

from diffbot.drivers import bno055, mpu6050
from diffbot.drivers.config import ImuConfig
from diffbot.drivers.errors import HardwareUnavailable
from diffbot.types import ImuSample

log = logging.getLogger(__name__)


class BiasCalibrationError(RuntimeError):
    """The robot never stood still long enough to measure the gyro bias."""


class ImuChip(Protocol):
    """What a chip driver provides to the reader."""
    name: str
    has_orientation: bool

    def read(self, stamp: float) -> ImuSample:
        """One raw sample (no bias removed, no covariances); raises OSError on a bus error."""

    def close(self) -> None:
        """Release the chip (the BNO055 saves its calibration here)."""


@dataclass
class ImuStats:
    """Counters of one reader, for diagnostics.

    reads: samples returned. i2c_errors: failed attempts (a bus error, or a chip found reset and
    restarted), each retried.
    failed_reads: reads that gave up after all retries (the reader returned None).
    bias_rejections: calibration batches rejected because the robot moved.
    """
    reads: int = 0
    i2c_errors: int = 0
    failed_reads: int = 0
    bias_rejections: int = 0


class ImuAverage:
    """Every ``n`` IMU samples sent as one, for a link that cannot take them all (a WiFi).

    ``push`` takes each sample and returns the mean of the last ``n`` when it has them, None
    in between. The mean angular velocity of n evenly spaced samples is the angle they turned
    through divided by their interval: the rate integrated on the robot, nothing of the motion
    lost; it is stamped at the middle of the samples' stamps (where that mean rate holds, to
    first order) and its covariance is 1/n of theirs (n independent noises averaged). The linear
    acceleration is averaged alike; the orientation (and its covariance) is the last sample's.
    n = 1 passes every sample on unchanged.
    """

    def __init__(self, n: int = 1):
        if n < 1:
            raise ValueError(f'n must be at least 1, got {n!r}')
        self.n = n
        self._held: list[ImuSample] = []

    def push(self, sample: ImuSample) -> Optional[ImuSample]:
        if self.n == 1:
            return sample
        self._held.append(sample)
        if len(self._held) < self.n:
            return None
        held, self._held = self._held, []
        last = held[-1]
        cov = None
        if all(s.angular_velocity_cov is not None for s in held):
            cov = np.mean([s.angular_velocity_cov for s in held], axis=0) / self.n
        acceleration = None
        if all(s.linear_acceleration is not None for s in held):
            acceleration = np.mean([s.linear_acceleration for s in held], axis=0)
        return ImuSample(float(np.mean([s.stamp for s in held])),
                         np.mean([s.angular_velocity for s in held], axis=0), cov,
                         last.orientation, last.orientation_cov, acceleration)


def open_i2c_bus(bus_number: Optional[int]):
    """The Pi's I2C bus: ``board.I2C()`` for None, else Linux bus /dev/i2c-<bus_number>.

    Blinka is imported here, not at module import, because it needs a real board. Raises
    HardwareUnavailable when there is no such bus.
    """
    where = 'board.I2C()' if bus_number is None else f'/dev/i2c-{bus_number}'
    try:
        if bus_number is None:
            import board
            if not hasattr(board, 'I2C'):
                raise HardwareUnavailable(f'no I2C bus {where}: Blinka knows no I2C on this board '
                                          f'({board.board_id or "not a Raspberry Pi"})')
            return board.I2C()
        import busio
        from adafruit_blinka.microcontroller.generic_linux.i2c import I2C as LinuxI2C

        class NumberedI2C(busio.I2C):
            """busio.I2C (locking included) on a bus chosen by number."""

            def __init__(self, number):  # pylint: disable=super-init-not-called
                self._i2c = LinuxI2C(number)

        return NumberedI2C(bus_number)
    except HardwareUnavailable:
        raise
    except (ImportError, AttributeError, NotImplementedError, RuntimeError, OSError, ValueError) as exc:
        raise HardwareUnavailable(f'no I2C bus {where}: {exc} '
                                  '(enable I2C with raspi-config, see docs/hardware.md)') from None


def _angle_between(q0: np.ndarray, q1: np.ndarray) -> float:
    """Rotation angle, rad, between two unit quaternions."""
    dot = abs(float(np.dot(q0, q1))) / (np.linalg.norm(q0) * np.linalg.norm(q1))
    return 2.0 * math.acos(min(1.0, dot))


class ImuReader:
    """Reads one IMU chip: bias-corrected ImuSample with covariances; I2C errors never escape.

    chip: an ImuChip. config: ImuConfig (variances, retries, bias calibration). clock: returns
    the stamp of each sample, s. sleep: waits, s (injectable so tests need not wait).
    """

    def __init__(self, chip: ImuChip, config: ImuConfig,
                 clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep):
        self.chip = chip
        self.config = config
        self.clock = clock
        self.sleep = sleep
        self.stats = ImuStats()
        self.bias = np.zeros(3)
        self._gyro_cov = np.eye(3) * config.angular_velocity_var
        self._orientation_cov = np.eye(3) * config.orientation_var

    def read_raw(self) -> Optional[ImuSample]:
        """One raw chip sample, retried up to config.read_retries times; None if all failed."""
        for _ in range(1 + self.config.read_retries):
            try:
                return self.chip.read(self.clock())
            except OSError as exc:
                self.stats.i2c_errors += 1
                log.debug('%s read failed: %s', self.chip.name, exc)
        self.stats.failed_reads += 1
        return None

    def read(self) -> Optional[ImuSample]:
        """The current sample with the gyro bias removed, or None when the bus kept failing."""
        raw = self.read_raw()
        if raw is None:
            return None
        self.stats.reads += 1
        has_orientation = raw.orientation is not None
        return replace(raw,
                       angular_velocity=raw.angular_velocity - self.bias,
                       angular_velocity_cov=self._gyro_cov,
                       orientation_cov=self._orientation_cov if has_orientation else None)

    def calibrate_bias(self) -> np.ndarray:
        """Measure the gyro bias (rad/s, imu_link) as the mean of a batch taken standing still.

        A batch in which the robot moved (see BiasCalibrationConfig) is rejected with a warning
        naming what moved, and retried after retry_delay; after ``attempts`` rejections
        BiasCalibrationError is raised. Returns the bias, also kept in ``self.bias``.
        """
        cal = self.config.bias
        attempt = 0
        while True:
            attempt += 1
            samples = self._collect(cal.samples, cal.rate)
            problem = self._motion_in(samples)
            if problem is None:
                self.bias = np.mean([s.angular_velocity for s in samples], axis=0)
                log.info('%s gyro bias (%.5f, %.5f, %.5f) rad/s from %d samples',
                         self.chip.name, *self.bias, len(samples))
                return self.bias
            self.stats.bias_rejections += 1
            of = f' of {cal.attempts}' if cal.attempts else ''
            if cal.attempts and attempt >= cal.attempts:
                raise BiasCalibrationError(
                    f'{self.chip.name} gyro-bias calibration failed {attempt} times: {problem}; '
                    'the robot must stand still while the IMU starts')
            log.warning('%s gyro-bias calibration rejected, the robot moved: %s; keep it still '
                        '(attempt %d%s, retrying in %.1f s)', self.chip.name, problem, attempt, of,
                        cal.retry_delay)
            self.sleep(cal.retry_delay)

    def _collect(self, count: int, rate: float) -> list[ImuSample]:
        samples = []
        failures = 0
        while len(samples) < count:
            sample = self.read_raw()
            if sample is not None:
                samples.append(sample)
            else:
                failures += 1
                if failures > count:
                    raise HardwareUnavailable(f'{self.chip.name} stopped answering: {failures} reads '
                                              'failed during gyro-bias calibration')
            self.sleep(1.0 / rate)
        return samples

    def _motion_in(self, samples: list[ImuSample]) -> Optional[str]:
        """Why this batch shows motion, or None if the robot stood still."""
        cal = self.config.bias
        gyro = np.array([s.angular_velocity for s in samples])
        std = gyro.std(axis=0, ddof=1)
        axis = int(np.argmax(std))
        if std[axis] > cal.max_gyro_std:
            return (f'gyro {"xyz"[axis]} spread {std[axis]:.4f} rad/s > max_gyro_std '
                    f'{cal.max_gyro_std} rad/s')
        mean = gyro.mean(axis=0)
        axis = int(np.argmax(np.abs(mean)))
        if abs(mean[axis]) > cal.max_bias:
            return (f'steady gyro {"xyz"[axis]} rate {mean[axis]:.4f} rad/s > max_bias '
                    f'{cal.max_bias} rad/s (a slow turn)')
        accels = [s.linear_acceleration for s in samples if s.linear_acceleration is not None]
        if len(accels) >= 2:
            astd = np.array(accels).std(axis=0, ddof=1)
            axis = int(np.argmax(astd))
            if astd[axis] > cal.max_accel_std:
                return (f'accelerometer {"xyz"[axis]} spread {astd[axis]:.3f} m/s^2 > '
                        f'max_accel_std {cal.max_accel_std} m/s^2')
        quats = [np.asarray(s.orientation) for s in samples if s.orientation is not None]
        if len(quats) >= 2:
            turned = max(_angle_between(quats[0], q) for q in quats[1:])
            if turned > cal.max_rotation:
                return f'orientation turned {turned:.4f} rad > max_rotation {cal.max_rotation} rad'
        return None

    def close(self) -> None:
        """Release the chip; bus errors while closing are logged, not raised."""
        try:
            self.chip.close()
        except OSError as exc:
            log.warning('%s close failed: %s', self.chip.name, exc)


def open_imu(config: ImuConfig, bus=None, clock: Callable[[], float] = time.monotonic,
             sleep: Callable[[float], None] = time.sleep, calibrate: bool = True) -> ImuReader:
    """Start the configured IMU and return its reader, bias-calibrated unless ``calibrate`` is
    False or config.bias.enabled is False.

    bus: an I2C bus object (busio.I2C or the emulated bus); None opens config.i2c_bus. Start-up
    is retried config.open_attempts times on bus errors. Raises HardwareUnavailable (one line)
    when the bus or chip is absent or the chip is not the configured one.
    """
    if bus is None:
        bus = open_i2c_bus(config.i2c_bus)
    if config.type == 'bno055':
        default = bno055.DEFAULT_ADDRESS

        def start(address):
            return bno055.Bno055Chip(bus, address, config.bno055, sleep=sleep)
    else:
        default = mpu6050.DEFAULT_ADDRESS

        def start(address):
            return mpu6050.Mpu6050Chip(bus, address, config.mpu6050)
    address = default if config.address is None else config.address
    chip_name = config.type.upper()
    for attempt in range(1, config.open_attempts + 1):
        try:
            chip = start(address)
            break
        except (OSError, ValueError, RuntimeError) as exc:
            # ValueError: adafruit_bus_device's probe found nothing at the address. RuntimeError:
            # a wrong chip id, also seen from a chip still booting, hence retried as well.
            last = exc
            log.debug('%s start-up attempt %d failed: %s', chip_name, attempt, exc)
    else:
        if isinstance(last, RuntimeError):
            raise HardwareUnavailable(f'the device at {address:#04x} is not a {chip_name}: {last}')
        raise HardwareUnavailable(f'no {chip_name} answers at I2C address {address:#04x}: {last}')
    reader = ImuReader(chip, config, clock=clock, sleep=sleep)
    if calibrate and config.bias.enabled:
        try:
            reader.calibrate_bias()
        except BaseException:
            reader.close()
            raise
    return reader
