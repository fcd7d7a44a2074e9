"""The IMU reader: gyro-bias calibration, I2C retries, start-up, absent devices; samples
averaged for a narrow link (ImuAverage).

The bias logic is checked on a scripted chip (exact numbers, no bus); the retries and start-up
through adafruit_mpu6050 on the emulated bus.
"""
import dataclasses
import logging
import math

import numpy as np
import pytest

from diffbot.drivers.config import BiasCalibrationConfig, ImuConfig, Mpu6050Config
from diffbot.drivers.emulated import EmulatedI2C, Mpu6050Model, SteadyImu
from diffbot.drivers.errors import HardwareUnavailable
from diffbot.drivers.imu import BiasCalibrationError, ImuAverage, ImuReader, open_i2c_bus, open_imu
from diffbot.drivers.mpu6050 import Mpu6050Chip
from diffbot.types import ImuSample

G = 9.80665
FAST_BIAS = BiasCalibrationConfig(samples=20, rate=1000.0, retry_delay=0.0, attempts=5)


class ScriptedChip:
    """An ImuChip whose n-th read returns script(n)."""
    name = 'SCRIPTED'
    has_orientation = True

    def __init__(self, script):
        self.script = script
        self.n = 0

    def read(self, stamp):
        self.n += 1
        return self.script(self.n, stamp)

    def close(self):
        pass


def reading(stamp, w=(0.0, 0.0, 0.0), a=(0.0, 0.0, G), q=(0.0, 0.0, 0.0, 1.0)):
    return ImuSample(stamp=stamp, angular_velocity=np.array(w, dtype=float),
                     linear_acceleration=np.array(a, dtype=float),
                     orientation=None if q is None else np.array(q, dtype=float))


BIAS = (0.004, -0.003, 0.016)


def reader_for(script, **bias):
    config = ImuConfig(bias=dataclasses.replace(FAST_BIAS, **bias))
    return ImuReader(ScriptedChip(script), config, sleep=lambda s: None)


def test_bias_is_the_mean_rate_while_standing_still():
    reader = reader_for(lambda n, t: reading(t, w=BIAS))
    assert np.allclose(reader.calibrate_bias(), BIAS, rtol=0, atol=1e-15)
    assert np.allclose(reader.read().angular_velocity, 0.0, atol=1e-15)


def test_bias_calibration_rejects_motion_with_a_clear_message_and_retries(caplog):
    moving_reads = FAST_BIAS.samples // 2

    def script(n, t):
        if n <= moving_reads:                          # someone pushes the robot
            return reading(t, w=(0.0, 0.0, 0.5 if n % 2 else -0.5))
        return reading(t, w=BIAS)
    reader = reader_for(script)
    with caplog.at_level(logging.WARNING):
        bias = reader.calibrate_bias()
    assert np.allclose(bias, BIAS, atol=1e-15)
    assert reader.stats.bias_rejections == 1
    assert 'the robot moved: gyro z spread' in caplog.text and 'keep it still' in caplog.text


@pytest.mark.parametrize('motion, words', [
    (lambda n, t: reading(t, w=(0.0, 0.0, 0.5)), 'steady gyro z rate 0.5000 rad/s'),
    (lambda n, t: reading(t, a=(0.0, 1.0 if n % 2 else -1.0, G)), 'accelerometer y spread'),
    (lambda n, t: reading(t, q=(0.0, 0.0, math.sin(0.01 * n), math.cos(0.01 * n))), 'orientation turned'),
])
def test_bias_calibration_gives_up_when_the_robot_never_stands_still(motion, words):
    reader = reader_for(motion, attempts=3)
    with pytest.raises(BiasCalibrationError, match=f'failed 3 times: {words}'):
        reader.calibrate_bias()
    assert reader.stats.bias_rejections == 3


def test_read_attaches_configured_covariances_and_no_orientation_cov_without_orientation():
    reader = reader_for(lambda n, t: reading(t, q=None))
    sample = reader.read()
    assert np.allclose(sample.angular_velocity_cov, np.eye(3) * 0.02 ** 2)
    assert sample.orientation is None and sample.orientation_cov is None


def test_zero_variance_is_refused():
    with pytest.raises(ValueError, match='angular_velocity_var must be a positive number'):
        ImuConfig(angular_velocity_var=0.0)


@pytest.fixture(scope='module')
def mpu_rig():
    source = SteadyImu(gyro_bias=BIAS)
    bus = EmulatedI2C({0x68: Mpu6050Model(source, rate_limited=False)})
    return source, bus, Mpu6050Chip(bus, 0x68, Mpu6050Config())


def test_bias_through_the_real_library_matches_the_source_to_register_resolution(mpu_rig):
    _, _, chip = mpu_rig
    reader = ImuReader(chip, ImuConfig(type='mpu6050', bias=FAST_BIAS))
    lsb = math.radians(1.0 / 65.5)               # 500 deg/s range
    assert np.all(np.abs(reader.calibrate_bias() - BIAS) <= lsb / 2 + 1e-12)


def test_i2c_errors_are_retried_counted_and_never_raise(mpu_rig):
    _, bus, chip = mpu_rig
    reader = ImuReader(chip, ImuConfig(type='mpu6050', read_retries=2))
    n, rate = 2000, 0.3
    bus.error_rate = rate
    before = bus.injected_errors
    try:
        samples = [reader.read() for _ in range(n)]
    finally:
        bus.error_rate = 0.0
    assert reader.stats.i2c_errors == bus.injected_errors - before
    assert reader.stats.reads + reader.stats.failed_reads == n
    # a sample is 2 transactions; a read fails only if its 3 attempts all fail
    p_fail = (1 - (1 - rate) ** 2) ** 3
    expected, sigma = n * p_fail, math.sqrt(n * p_fail * (1 - p_fail))
    assert abs(reader.stats.failed_reads - expected) < 4 * sigma
    assert sum(s is None for s in samples) == reader.stats.failed_reads


def test_open_imu_retries_start_up_through_bus_errors():
    bus = EmulatedI2C({0x68: Mpu6050Model(SteadyImu())}, error_rate=0.02, seed=1)
    config = ImuConfig(type='mpu6050', open_attempts=10, bias=FAST_BIAS)
    reader = open_imu(config, bus=bus, sleep=lambda s: None)
    assert reader.chip.name == 'MPU6050' and bus.injected_errors > 0


def test_absent_imu_is_hardware_unavailable():
    with pytest.raises(HardwareUnavailable, match='no MPU6050 answers at I2C address 0x68'):
        open_imu(ImuConfig(type='mpu6050', open_attempts=1), bus=EmulatedI2C())


def test_wrong_chip_is_hardware_unavailable():
    bus = EmulatedI2C({0x28: Mpu6050Model(SteadyImu())})
    with pytest.raises(HardwareUnavailable, match='device at 0x28 is not a BNO055'):
        open_imu(ImuConfig(type='bno055'), bus=bus)


def test_absent_i2c_bus_is_hardware_unavailable():
    with pytest.raises(HardwareUnavailable, match='no I2C bus /dev/i2c-99'):
        open_i2c_bus(99)


def test_averaged_samples_carry_the_angle_turned_at_the_middle_of_their_interval():
    """A gyro at 250 Hz on a robot whose yaw rate ramps up (0.5 rad/s^2), noise-free: every
    4 samples become one whose rate is the angle they turned through over their interval, at
    the middle of their stamps, with a quarter of their variance."""
    average = ImuAverage(4)
    dt, sent = 1.0 / 250.0, []
    cov = np.diag([1e-4, 1e-4, 4e-4])
    for k in range(40):
        t = 1.0 + k * dt
        sample = ImuSample(t, np.array([0.0, 0.0, 0.5 * t]), cov, np.array([0.0, 0.0, 0.0, 1.0]) * (k + 1),
                           None, np.array([0.0, 0.0, G]))
        out = average.push(sample)
        assert (out is None) == (k % 4 != 3)
        if out is not None:
            sent.append((t, out))
    assert len(sent) == 10
    for t_last, out in sent:
        first = t_last - 3 * dt
        assert out.stamp == pytest.approx(first + 1.5 * dt, abs=1e-12)
        turned = 0.25 * (t_last ** 2 - first ** 2)               # integral of 0.5 t over the samples' span
        assert out.angular_velocity[2] * (t_last - first) == pytest.approx(turned, rel=1e-12)
        assert np.allclose(out.angular_velocity_cov, cov / 4)
        assert np.allclose(out.linear_acceleration, [0.0, 0.0, G])
        assert out.orientation[3] == pytest.approx(round((t_last - 1.0) / dt) + 1)   # the last sample's


def test_an_average_of_one_passes_every_sample_unchanged_and_fewer_is_refused():
    sample = ImuSample(1.0, np.array([0.1, 0.2, 0.3]))
    assert ImuAverage(1).push(sample) is sample
    two = ImuAverage(2)
    assert two.push(sample) is None
    out = two.push(ImuSample(1.01, np.array([0.3, 0.2, 0.1])))
    assert np.allclose(out.angular_velocity, [0.2, 0.2, 0.2])
    assert out.angular_velocity_cov is None and out.linear_acceleration is None and out.orientation is None
    with pytest.raises(ValueError):
        ImuAverage(0)
