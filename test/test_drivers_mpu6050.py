"""The MPU6050 through adafruit_mpu6050, unchanged, against the register model.

The library's start-up sleeps about 0.45 s, so one chip is started per module; tests that change
its ranges put them back.
"""
import math
import struct

import numpy as np
import pytest

from diffbot.drivers.config import Mpu6050Config
from diffbot.drivers.emulated import mpu6050 as regs
from diffbot.drivers.emulated.i2c import EmulatedI2C
from diffbot.drivers.emulated.mpu6050 import ACCEL_SENSITIVITY, GYRO_SENSITIVITY, Mpu6050Model
from diffbot.drivers.errors import ImuReadError
from diffbot.drivers.mpu6050 import AWAKE_CHECK_PERIOD, Mpu6050Chip
from diffbot.types import ImuSample

G = 9.80665
EPS = 1e-9
GYRO_RANGES = (250, 500, 1000, 2000)
ACCEL_RANGES = (2, 4, 8, 16)


class Settable:
    def __init__(self):
        self.sample = sample()

    def __call__(self):
        return self.sample


def sample(w=(0.0, 0.0, 0.0), a=(0.0, 0.0, G)):
    return ImuSample(stamp=0.0, angular_velocity=np.array(w, dtype=float),
                     linear_acceleration=np.array(a, dtype=float))


class FakeClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


@pytest.fixture(scope='module')
def rig():
    source = Settable()
    model = Mpu6050Model(source, rate_limited=False)
    bus = EmulatedI2C({0x68: model})
    clock = FakeClock()
    chip = Mpu6050Chip(bus, 0x68, Mpu6050Config(gyro_range_dps=500, accel_range_g=4,
                                                 filter_bandwidth_hz=94), clock=clock)
    return source, model, bus, chip, clock


def test_start_up_wakes_the_chip_and_sets_the_configured_ranges(rig):
    _, model, _, _, _ = rig
    assert model.resets == 1                   # the library reset it and waited for the bit
    assert not model.asleep
    assert model.gyro_sensitivity == 65.5      # 500 deg/s
    assert model.accel_sensitivity == 8192.0   # 4 g
    assert model.regs[regs.CONFIG] & 0x07 == 2  # 94 Hz low-pass filter
    assert model.sample_rate == 1000.0


@pytest.mark.parametrize('index', range(4))
def test_gyro_range_sets_the_scale_and_readings_match_the_source(rig, index):
    source, model, _, chip, _ = rig
    sensitivity = GYRO_SENSITIVITY[index]       # LSB per deg/s
    chip.sensor.gyro_range = index
    try:
        w = np.array([0.5, -1.0, 2.0])
        source.sample = sample(w=w)
        reading = chip.read(stamp=0.0).angular_velocity
        assert np.all(np.abs(reading - w) <= math.radians(0.5 / sensitivity) + EPS)
        # beyond full scale the int16 register saturates
        source.sample = sample(w=(0.0, 0.0, math.radians(1.2 * GYRO_RANGES[index])))
        limit = math.radians(min(GYRO_RANGES[index] * 1.2, 32767 / sensitivity))
        assert abs(chip.read(stamp=0.0).angular_velocity[2] - limit) <= math.radians(0.5 / sensitivity) + EPS
    finally:
        chip.sensor.gyro_range = 1


@pytest.mark.parametrize('index', range(4))
def test_accelerometer_range_sets_the_scale_and_readings_match_the_source(rig, index):
    source, _, _, chip, _ = rig
    sensitivity = ACCEL_SENSITIVITY[index]      # LSB per g
    chip.sensor.accelerometer_range = index
    try:
        a = np.array([1.0, -1.5, G])
        source.sample = sample(a=a)
        reading = chip.read(stamp=0.0).linear_acceleration
        assert np.all(np.abs(reading - a) <= 0.5 / sensitivity * G + EPS)
        source.sample = sample(a=(0.0, 0.0, -3.0 * ACCEL_RANGES[index] * G))
        floor = -min(3.0 * ACCEL_RANGES[index], 32768 / sensitivity) * G
        assert abs(chip.read(stamp=0.0).linear_acceleration[2] - floor) <= 0.5 / sensitivity * G + EPS
    finally:
        chip.sensor.accelerometer_range = 1


def test_sample_has_no_orientation(rig):
    assert rig[3].read(stamp=0.0).orientation is None


def test_burst_read_agrees_with_the_library_properties(rig):
    source, _, _, chip, _ = rig
    source.sample = sample(w=(0.3, -0.2, 1.1), a=(0.4, -0.7, 9.9))
    reading = chip.read(stamp=0.0)
    assert np.allclose(reading.angular_velocity, chip.sensor.gyro, rtol=0, atol=EPS)
    assert np.allclose(reading.linear_acceleration, chip.sensor.acceleration, rtol=0, atol=EPS)


def test_chip_found_reset_is_woken_and_configured_again(rig):
    source, model, _, chip, clock = rig
    model.power_cycle()                         # brown-out: asleep, ranges at power-on values
    clock.t += AWAKE_CHECK_PERIOD
    with pytest.raises(ImuReadError, match='configured again'):
        chip.read(stamp=0.0)
    assert not model.asleep and model.gyro_sensitivity == 65.5 and chip.recoveries == 1
    source.sample = sample(w=(0.0, 0.0, 1.0))
    assert abs(chip.read(stamp=0.0).angular_velocity[2] - 1.0) <= math.radians(0.5 / 65.5) + EPS


# Register-level behaviour of the model.
def transfer(bus, out, count=0):
    buf = bytearray(count)
    assert bus.try_lock()
    try:
        if count:
            bus.writeto_then_readfrom(0x68, bytes(out), buf)
        else:
            bus.writeto(0x68, bytes(out))
    finally:
        bus.unlock()
    return bytes(buf)


def test_who_am_i_and_reset_bit_that_clears_itself():
    clock = FakeClock()
    model = Mpu6050Model(lambda: sample(), clock=clock)
    bus = EmulatedI2C({0x68: model})
    assert transfer(bus, [regs.WHO_AM_I], 1) == b'\x68'
    transfer(bus, [regs.GYRO_CONFIG, 0x18])
    transfer(bus, [regs.PWR_MGMT_1, 0x80])
    assert transfer(bus, [regs.PWR_MGMT_1], 1)[0] & 0x80
    clock.t = model.reset_duration
    assert transfer(bus, [regs.PWR_MGMT_1], 1) == b'\x40'      # reset done, asleep
    assert transfer(bus, [regs.GYRO_CONFIG], 1) == b'\x00'


def test_data_freeze_while_asleep_and_refresh_at_the_sample_rate():
    clock = FakeClock()
    source = Settable()
    model = Mpu6050Model(source, clock=clock)
    bus = EmulatedI2C({0x68: model})
    source.sample = sample(w=(0.0, 0.0, 1.0))
    assert transfer(bus, [regs.GYRO_OUT], 6) == bytes(6)         # asleep since power-on
    transfer(bus, [regs.PWR_MGMT_1, 0x00])
    transfer(bus, [regs.SMPLRT_DIV, 9])                         # 8 kHz / 10 = 800 Hz
    gz = struct.unpack('>3h', transfer(bus, [regs.GYRO_OUT], 6))[2]
    assert gz == round(math.degrees(1.0) * 131)
    source.sample = sample(w=(0.0, 0.0, 2.0))
    clock.t += 0.5 / 800
    assert struct.unpack('>3h', transfer(bus, [regs.GYRO_OUT], 6))[2] == gz     # same sample
    clock.t += 0.5 / 800
    assert struct.unpack('>3h', transfer(bus, [regs.GYRO_OUT], 6))[2] == round(math.degrees(2.0) * 131)
