"""The BNO055 through adafruit_bno055, unchanged, against the register model.

The library's start-up sleeps about 0.8 s (its reset wait), so one chip is started per module.
"""
import json
import math
import struct
from dataclasses import dataclass

import numpy as np
import pytest

from diffbot.drivers.bno055 import (Bno055Chip, CalibrationOffsets, CalibrationStatus, load_offsets,
                                    save_offsets)
from diffbot.drivers.config import Bno055Config, ImuConfig
from diffbot.drivers.emulated import bno055 as regs
from diffbot.drivers.emulated.bno055 import Bno055Model
from diffbot.drivers.emulated.i2c import EmulatedI2C
from diffbot.drivers.errors import ImuReadError
from diffbot.drivers.imu import ImuReader
from diffbot.types import ImuSample

#: Register resolutions: gyro 1/16 deg/s, acceleration 0.01 m/s^2, quaternion 2^-14.
GYRO_LSB = math.radians(1.0 / 16.0)
ACCEL_LSB = 0.01
QUAT_LSB = 2.0 ** -14
EPS = 1e-9

PREVIOUS_SESSION = CalibrationOffsets(accelerometer=(-12, 34, -56), magnetometer=(210, -87, 402),
                                      gyroscope=(-2, 1, 3), accelerometer_radius=1000,
                                      magnetometer_radius=745)


class Settable:
    """A source whose sample the test sets."""

    def __init__(self):
        self.sample = still()

    def __call__(self):
        return self.sample


def still(**kw):
    values = dict(stamp=0.0, angular_velocity=np.zeros(3), orientation=np.array([0.0, 0.0, 0.0, 1.0]),
                  linear_acceleration=np.array([0.0, 0.0, 9.80665]))
    values.update(kw)
    return ImuSample(**values)


@dataclass
class Rig:
    source: Settable
    model: Bno055Model
    bus: EmulatedI2C
    chip: Bno055Chip
    calibration_file: object


@pytest.fixture(scope='module')
def rig(tmp_path_factory):
    calibration_file = tmp_path_factory.mktemp('bno055') / 'calibration.json'
    save_offsets(calibration_file, PREVIOUS_SESSION)
    source = Settable()
    model = Bno055Model(source, output_rate=None)
    bus = EmulatedI2C({0x28: model})
    config = Bno055Config(calibration_file=str(calibration_file), gyro_calibration_wait=0.0,
                          save_calibration_on_close=False)
    return Rig(source, model, bus, Bno055Chip(bus, 0x28, config), calibration_file)


def test_start_up_restores_saved_offsets_and_enters_ndof(rig):
    assert rig.model.offsets() == {'accelerometer': (-12, 34, -56), 'magnetometer': (210, -87, 402),
                                   'gyroscope': (-2, 1, 3), 'accelerometer_radius': 1000,
                                   'magnetometer_radius': 745}
    assert rig.model.mode == 0x0C
    assert rig.model.resets == 1            # the library reset the chip through SYS_TRIGGER


def test_gyro_reads_rad_per_s_to_register_resolution(rig):
    w = np.array([0.1234, -2.5, 5.0])
    rig.source.sample = still(angular_velocity=w)
    sample = rig.chip.read(stamp=1.0)
    assert np.all(np.abs(sample.angular_velocity - w) <= GYRO_LSB / 2 + EPS)
    assert sample.stamp == 1.0


def test_acceleration_is_specific_force_in_m_s2_to_register_resolution(rig):
    a = np.array([0.123, -4.567, 9.80665])
    rig.source.sample = still(linear_acceleration=a)
    sample = rig.chip.read(stamp=0.0)
    assert np.all(np.abs(sample.linear_acceleration - a) <= ACCEL_LSB / 2 + EPS)


def test_orientation_is_the_fused_quaternion_in_xyzw_order(rig):
    q = np.array([0.1, -0.3, 0.5, 0.8])
    q /= np.linalg.norm(q)
    rig.source.sample = still(orientation=q)
    sample = rig.chip.read(stamp=0.0)
    assert np.all(np.abs(sample.orientation - q) <= QUAT_LSB / 2 + EPS)


def test_calibration_status_is_reported(rig):
    rig.model.calibration_status = (1, 2, 3, 0)
    try:
        status = rig.chip.calibration_status()
    finally:
        rig.model.calibration_status = (3, 3, 3, 3)
    assert status == CalibrationStatus(system=1, gyro=2, accel=3, mag=0)
    assert not status.fully_calibrated
    assert rig.chip.calibration_status().fully_calibrated


def test_calibration_offsets_round_trip_through_the_file(rig, tmp_path):
    calibrated = dict(accelerometer=(5, -6, 7), magnetometer=(-300, 250, 18), gyroscope=(0, -4, 9),
                      accelerometer_radius=1000, magnetometer_radius=612)
    rig.model.set_offsets(**calibrated)        # what the chip's own calibration found
    path = rig.chip.save_calibration(tmp_path / 'sub' / 'bno055.json')
    saved = json.loads(path.read_text())
    assert saved['status_when_saved'] == {'system': 3, 'gyro': 3, 'accel': 3, 'mag': 3}
    assert load_offsets(path) == CalibrationOffsets(**calibrated)
    rig.model.set_offsets((0, 0, 0), (0, 0, 0), (0, 0, 0), 0, 0)   # a reboot forgets them
    rig.chip.write_offsets(load_offsets(path))
    assert rig.model.offsets() == calibrated
    assert rig.model.mode == 0x0C              # back in fusion after the CONFIG-mode writes


def test_malformed_calibration_file_is_a_clear_error(tmp_path):
    path = tmp_path / 'bad.json'
    path.write_text(json.dumps({'offsets': {'accelerometer': [1, 2]}}))
    with pytest.raises(ValueError, match='bad.json is not a BNO055 calibration file'):
        load_offsets(path)
    path.write_text(json.dumps({'offsets': dict(accelerometer=[1, 2, 70000], magnetometer=[0, 0, 0],
                                                gyroscope=[0, 0, 0], accelerometer_radius=0,
                                                magnetometer_radius=0)}))
    with pytest.raises(ValueError, match='three 16-bit integers'):
        load_offsets(path)


def test_chip_found_reset_is_restored_and_the_read_retried(rig):
    reader = ImuReader(rig.chip, ImuConfig(read_retries=1))
    rig.source.sample = still(angular_velocity=np.array([0.0, 0.0, 0.5]))
    rig.model.power_cycle()                    # a brown-out: CONFIG mode, offsets lost
    sample = reader.read()
    assert sample is not None and abs(sample.angular_velocity[2] - 0.5) <= GYRO_LSB / 2 + EPS
    assert reader.stats.i2c_errors == 1 and rig.chip.recoveries == 1
    assert rig.model.mode == 0x0C
    assert rig.model.offsets()['magnetometer'] == (210, -87, 402)   # from the file again


def test_chip_recovery_raises_read_error_when_called_directly(rig):
    rig.model.power_cycle()
    with pytest.raises(ImuReadError, match='restarted in ndof'):
        rig.chip.read(stamp=0.0)
    assert rig.model.mode == 0x0C


def test_i2c_errors_are_retried_counted_and_never_raise(rig):
    reader = ImuReader(rig.chip, ImuConfig(read_retries=2))
    rig.source.sample = still(angular_velocity=np.array([0.0, 0.0, 0.25]))
    n, rate = 300, 0.05
    rig.bus.error_rate = rate
    before = rig.bus.injected_errors
    try:
        samples = [reader.read() for _ in range(n)]
    finally:
        rig.bus.error_rate = 0.0
    good = [s for s in samples if s is not None]
    assert reader.stats.i2c_errors == rig.bus.injected_errors - before
    assert reader.stats.reads == len(good) and reader.stats.failed_reads == n - len(good)
    # a read is 6 transactions; it fails when all 3 attempts do
    p_fail = (1 - (1 - rate) ** 6) ** 3
    assert reader.stats.failed_reads <= n * p_fail + 4 * math.sqrt(n * p_fail) + 1
    assert all(abs(s.angular_velocity[2] - 0.25) <= GYRO_LSB / 2 + EPS for s in good)


# Register-level behaviour of the model, through plain bus transactions (no library sleeps).
class FakeClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def write(bus, register, *values):
    assert bus.try_lock()
    try:
        bus.writeto(0x28, bytes([register, *values]))
    finally:
        bus.unlock()


def read(bus, register, count):
    buf = bytearray(count)
    assert bus.try_lock()
    try:
        bus.writeto_then_readfrom(0x28, bytes([register]), buf)
    finally:
        bus.unlock()
    return bytes(buf)


def bare_model(sample, clock=None):
    model = Bno055Model(lambda: sample, clock=clock or FakeClock(), output_rate=None)
    return model, EmulatedI2C({0x28: model})


def test_chip_id_and_config_mode_zeroes_all_data():
    _, bus = bare_model(still(angular_velocity=np.array([1.0, 1.0, 1.0])))
    assert read(bus, 0x00, 1) == b'\xa0'
    assert read(bus, regs.ACC_DATA, regs.GRV_DATA + 6 - regs.ACC_DATA) == bytes(44)


def test_non_fusion_mode_gives_only_its_sensors():
    _, bus = bare_model(still(angular_velocity=np.array([0.0, 0.0, 1.0])))
    write(bus, regs.OPR_MODE, 0x03)             # GYRONLY
    gyro_z = struct.unpack('<h', read(bus, regs.GYR_DATA + 4, 2))[0]
    assert gyro_z == round(math.degrees(1.0) * 16)
    assert read(bus, regs.ACC_DATA, 6) == bytes(6)
    assert read(bus, regs.QUA_DATA, 8) == bytes(8)


def test_unit_selection_scales_the_data_registers():
    yawed = np.array([0.0, 0.0, math.sin(-0.25), math.cos(-0.25)])       # yaw -0.5 rad
    sample = still(angular_velocity=np.array([0.0, 0.0, 1.0]), orientation=yawed)
    _, bus = bare_model(sample)
    write(bus, regs.UNIT_SEL, 0x07)             # mg, rad/s, radians (CONFIG mode: accepted)
    write(bus, regs.OPR_MODE, 0x0C)
    assert struct.unpack('<h', read(bus, regs.GYR_DATA + 4, 2))[0] == 900          # 900 LSB per rad/s
    assert struct.unpack('<h', read(bus, regs.ACC_DATA + 4, 2))[0] == 1000         # 1 LSB per mg
    heading = struct.unpack('<h', read(bus, regs.EUL_DATA, 2))[0]
    assert heading == round(0.5 * 900)          # yaw -0.5 rad is heading +0.5 rad (clockwise)


def test_configuration_writes_outside_config_mode_are_ignored():
    model, bus = bare_model(still())
    write(bus, regs.OPR_MODE, 0x0C)
    write(bus, 0x55, 0x12, 0x34)               # accelerometer offset x
    write(bus, regs.UNIT_SEL, 0x07)
    assert model.offsets()['accelerometer'] == (0, 0, 0)
    assert read(bus, regs.UNIT_SEL, 1) == b'\x80'
    assert model.ignored_writes == 3
    write(bus, regs.OPR_MODE, 0x00)
    write(bus, 0x55, 0x12, 0x34)
    assert model.offsets()['accelerometer'] == (0x3412, 0, 0)


def test_page_one_holds_the_sensor_configuration():
    _, bus = bare_model(still())
    write(bus, regs.PAGE_ID, 1)
    assert read(bus, regs.ACC_CONFIG, 1) == b'\x0d'       # 4 g, 62.5 Hz, normal
    write(bus, regs.ACC_CONFIG, 0x0C)                     # 2 g
    write(bus, regs.PAGE_ID, 0)
    assert read(bus, regs.ACC_CONFIG, 1) == bytes(1)      # page 0: accelerometer data, CONFIG mode


def test_sys_trigger_reset_restores_power_on_values_and_nacks_while_busy():
    clock = FakeClock()
    model, bus = bare_model(still(), clock)
    write(bus, regs.OPR_MODE, 0x00)
    write(bus, 0x55, 0x01, 0x02)
    write(bus, regs.OPR_MODE, 0x0C)
    write(bus, regs.SYS_TRIGGER, 0x20)
    clock.t = model.reset_duration / 2
    with pytest.raises(OSError):
        read(bus, 0x00, 1)
    clock.t = model.reset_duration
    assert read(bus, 0x00, 1) == b'\xa0'
    assert model.mode == 0x00 and model.offsets()['accelerometer'] == (0, 0, 0)


def test_gyro_saturates_at_the_configured_range_outside_fusion():
    _, bus = bare_model(still(angular_velocity=np.array([0.0, 0.0, math.radians(400.0)])))
    write(bus, regs.PAGE_ID, 1)
    write(bus, regs.GYR_CONFIG_0, 0x3B)        # 250 deg/s
    write(bus, regs.PAGE_ID, 0)
    write(bus, regs.OPR_MODE, 0x03)
    assert struct.unpack('<h', read(bus, regs.GYR_DATA + 4, 2))[0] == 250 * 16


def test_gravity_and_linear_acceleration_split_the_specific_force():
    upside_down = np.array([1.0, 0.0, 0.0, 0.0])   # 180 deg about x
    a = np.array([0.5, 0.0, -9.80665])
    _, bus = bare_model(still(orientation=upside_down, linear_acceleration=a))
    write(bus, regs.OPR_MODE, 0x0C)
    gravity = np.array(struct.unpack('<3h', read(bus, regs.GRV_DATA, 6))) / 100
    linear = np.array(struct.unpack('<3h', read(bus, regs.LIA_DATA, 6))) / 100
    assert np.allclose(gravity, [0.0, 0.0, -9.81], atol=0.005)
    assert np.allclose(linear, [0.5, 0.0, 0.0], atol=0.005)
