"""The hardware plant's wheel drive (diffbot.plant.drive) on emulated motor pins: wheel speeds
with the robot's signs, the motors stopped on an exception, a NaN target or close, and failed
encoder reads counted."""
import math

import pytest

from diffbot.drivers.config import MotorConfig
from diffbot.drivers.emulated import MotorPins, mock_pin_factory
from diffbot.drivers.encoders import EncoderError
from diffbot.drivers.motors import DRV8835Motors
from diffbot.kinematics import RobotGeometry
from diffbot.plant.drive import WheelDrive
from diffbot.types import WheelTicks
from diffbot.wheel_loop import WheelLoopConfig

GEOMETRY = RobotGeometry()
PERIOD = 0.01                   # s, the plant loop and encoder period


class FakeEncoders:
    """Raw counts set by the test; ``fail`` makes the next read raise that exception."""

    def __init__(self):
        self.left = self.right = 0
        self.t = 0.0
        self.fail = None
        self.closed = False

    def read(self):
        if self.fail is not None:
            raise self.fail
        return WheelTicks(self.t, self.left, self.right)

    def close(self):
        self.closed = True


@pytest.fixture
def drive():
    factory = mock_pin_factory()
    config = MotorConfig(left_sign=GEOMETRY.left_motor_sign, right_sign=GEOMETRY.right_motor_sign)
    encoders = FakeEncoders()
    wheel_drive = WheelDrive(encoders, DRV8835Motors(config, pin_factory=factory), GEOMETRY,
                             WheelLoopConfig())
    yield wheel_drive, encoders, MotorPins(factory, config)
    wheel_drive.close()


def spin_up(wheel_drive, encoders, pins):
    for k in range(5):
        encoders.t = k * PERIOD
        wheel_drive.read()
        wheel_drive.drive(0.2, 0.2, encoders.t)
    left, right = pins.commands()
    assert left > 0.0 and right > 0.0      # driving forward, through the mirrored left motor


def test_the_drive_measures_wheel_speeds_with_the_robot_signs(drive):
    wheel_drive, encoders, _ = drive
    counts = round(0.2 * PERIOD / GEOMETRY.metres_per_count)     # 0.2 m/s per period
    wheel_drive.read()
    encoders.t, encoders.left, encoders.right = PERIOD, -counts, counts   # left counts down
    wheel_drive.read()
    quantum = GEOMETRY.metres_per_count / PERIOD
    assert wheel_drive.speeds == pytest.approx((0.2, 0.2), abs=quantum)


def test_an_exception_in_the_drive_stops_the_motors_before_it_propagates(drive):
    wheel_drive, encoders, pins = drive
    spin_up(wheel_drive, encoders, pins)
    encoders.fail = RuntimeError('encoder driver bug')
    with pytest.raises(RuntimeError):
        wheel_drive.read()
    assert pins.commands() == (0.0, 0.0)


def test_a_failed_encoder_read_is_counted_not_raised(drive):
    wheel_drive, encoders, _ = drive
    encoders.fail = EncoderError('no frame')
    assert wheel_drive.read() is None and wheel_drive.read_errors == 1


def test_a_non_finite_target_stops_the_motors(drive):
    wheel_drive, encoders, pins = drive
    spin_up(wheel_drive, encoders, pins)
    with pytest.raises(ValueError):
        wheel_drive.drive(math.nan, 0.2, 1.0)
    assert pins.commands() == (0.0, 0.0)


def test_closing_the_drive_stops_the_motors_and_releases_everything(drive):
    wheel_drive, encoders, pins = drive
    spin_up(wheel_drive, encoders, pins)
    wheel_drive.close()
    assert pins.commands() == (0.0, 0.0) and encoders.closed
