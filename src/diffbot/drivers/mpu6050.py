"""The Adafruit MPU6050 through ``adafruit_mpu6050.MPU6050``: gyro and accelerometer, no orientation.

The library starts the chip (reset, wake-up, clock source) and sets its ranges and low-pass
filter. A sample is one burst read of the 14 data registers (accelerometer, temperature, gyro:
all from the same instant, two bus transactions per sample instead of the library's eight),
scaled by the library's own ``scale_accel`` and ``scale_gyro`` for the ranges it configured:
angular velocity in rad/s, specific force in m/s^2 (gravity included). ImuSample.orientation is
None: the chip has none.
"""
from __future__ import annotations

import struct
import time
from typing import Callable

import numpy as np

from diffbot.drivers.config import Mpu6050Config
from diffbot.drivers.errors import ImuReadError
from diffbot.types import ImuSample

DEFAULT_ADDRESS = 0x68
_ACCEL_OUT = 0x3B           # ACCEL_XOUT_H; accel, temperature and gyro follow, 14 bytes, big-endian
_DATA_FORMAT = '>7h'
#: s between checks that the chip is still awake (after a brown-out it restarts asleep and its
#: data registers freeze).
AWAKE_CHECK_PERIOD = 1.0


def _register_values() -> tuple[dict, dict, dict]:
    from adafruit_mpu6050 import Bandwidth, GyroRange, Range
    gyro = {250: GyroRange.RANGE_250_DPS, 500: GyroRange.RANGE_500_DPS,
            1000: GyroRange.RANGE_1000_DPS, 2000: GyroRange.RANGE_2000_DPS}
    accel = {2: Range.RANGE_2_G, 4: Range.RANGE_4_G, 8: Range.RANGE_8_G, 16: Range.RANGE_16_G}
    bandwidth = {260: Bandwidth.BAND_260_HZ, 184: Bandwidth.BAND_184_HZ, 94: Bandwidth.BAND_94_HZ,
                 44: Bandwidth.BAND_44_HZ, 21: Bandwidth.BAND_21_HZ, 10: Bandwidth.BAND_10_HZ,
                 5: Bandwidth.BAND_5_HZ}
    return gyro, accel, bandwidth


class Mpu6050Chip:
    """One MPU6050 on an I2C bus; see the module docstring.

    bus: busio.I2C or the emulated bus. address: 7-bit I2C address. config: Mpu6050Config.
    clock: s, for the periodic check that the chip is still awake.
    """
    name = 'MPU6050'
    has_orientation = False

    def __init__(self, bus, address: int, config: Mpu6050Config,
                 clock: Callable[[], float] = time.monotonic):
        import adafruit_mpu6050
        self.config = config
        self._clock = clock
        self._buffer = bytearray(1 + struct.calcsize(_DATA_FORMAT))
        self.recoveries = 0
        self.sensor = adafruit_mpu6050.MPU6050(bus, address)
        self._configure()

    def _configure(self) -> None:
        gyro, accel, bandwidth = _register_values()
        self.sensor.gyro_range = gyro[self.config.gyro_range_dps]
        self.sensor.accelerometer_range = accel[self.config.accel_range_g]
        self.sensor.filter_bandwidth = bandwidth[self.config.filter_bandwidth_hz]
        self._next_awake_check = self._clock() + AWAKE_CHECK_PERIOD

    def read(self, stamp: float) -> ImuSample:
        """One raw sample; raises OSError on a bus error, ImuReadError if the chip was reset."""
        if self._clock() >= self._next_awake_check:
            self._check_awake()
        buf = self._buffer
        buf[0] = _ACCEL_OUT
        with self.sensor.i2c_device as device:
            device.write_then_readinto(buf, buf, out_end=1, in_start=1)
        ax, ay, az, _temperature, gx, gy, gz = struct.unpack_from(_DATA_FORMAT, buf, 1)
        accel = self.sensor.scale_accel((ax, ay, az))
        gyro = self.sensor.scale_gyro((gx, gy, gz))
        return ImuSample(stamp=stamp, angular_velocity=np.array(gyro, dtype=float),
                         linear_acceleration=np.array(accel, dtype=float))

    def _check_awake(self) -> None:
        """A chip found asleep (or with another range) was reset: wake and configure it again."""
        gyro, accel, _ = _register_values()
        asleep = self.sensor.sleep
        wrong_range = (self.sensor.gyro_range != gyro[self.config.gyro_range_dps]
                       or self.sensor.accelerometer_range != accel[self.config.accel_range_g])
        self._next_awake_check = self._clock() + AWAKE_CHECK_PERIOD
        if asleep or wrong_range:
            self.recoveries += 1
            from adafruit_mpu6050 import ClockSource
            self.sensor.sleep = False
            self.sensor.clock_source = ClockSource.CLKSEL_INTERNAL_X
            self._configure()
            raise ImuReadError('MPU6050 was found reset (asleep or ranges lost); configured again')

    def close(self) -> None:
        """Nothing to save; the chip keeps running until power-off."""
