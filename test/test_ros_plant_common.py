"""The plant's supervision without a master: allow-list, competing publishers, stalls, encoder
faults, and the hardware plant's wheel drive on emulated motor pins.

Times are plant seconds passed in; nothing here sleeps. The stall and freeze bounds follow from
StallConfig / EncoderWatchConfig: a stall is found at the first reading at least ``time`` s after
the wheel last rolled ``min_travel`` while driven, so within one reading period of ``time``.
"""
import math

import pytest

from diffbot.drivers.config import MotorConfig
from diffbot.drivers.emulated import MotorPins, mock_pin_factory
from diffbot.drivers.encoders import EncoderError
from diffbot.drivers.motors import DRV8835Motors
from diffbot.kinematics import RobotGeometry
from diffbot.ros.plant_common import (COMPETING, ENCODERS_LOST, ERROR, NOT_ALLOWED, OK, STALLED,
                                      WARN, AllowListConfig, PlantSupervisionConfig,
                                      PlantSupervisor, StallConfig, StallWatch)
from diffbot.ros.plant_hw_node import WheelDrive
from diffbot.safety import NON_FINITE, PASSED, TIMEOUT, CommandGuardConfig
from diffbot.types import BodyTwist, WheelAngles, WheelTicks
from diffbot.wheel_loop import WheelLoopConfig

GEOMETRY = RobotGeometry()
R = GEOMETRY.wheel_radius
PERIOD = 0.01                   # s, the plant loop and encoder period
A, B, X = '/controller_a', '/controller_b', '/intruder'
GUARD = 'diffbot plant: command guard'


def supervisor(publishers=(A, B), blind_stop=False, **stall):
    config = PlantSupervisionConfig(allow_list=AllowListConfig(publishers=tuple(publishers)),
                                    stall=StallConfig(**stall))
    return PlantSupervisor(config, CommandGuardConfig(), GEOMETRY.track_width, 1 / PERIOD,
                           'test', stop_when_blind=blind_stop)


def cmd(now, v=0.2):
    return BodyTwist(now, v, 0.0)


def status(sup, now, name):
    setpoint = sup.update(now)
    return {s.name: s for s in sup.statuses(now, setpoint)}[name]


# ----------------------------------------------------------------------------- who may drive
def test_commands_from_a_node_not_on_the_allow_list_are_ignored_and_reported():
    sup = supervisor()
    setpoint = None
    for k in range(30):                             # both publish; the plant obeys A
        t = k * PERIOD
        assert sup.command(X, cmd(t, 0.5), t) == NOT_ALLOWED
        assert sup.command(A, cmd(t), t) == PASSED
        setpoint = sup.update(t)
    assert setpoint.reason == PASSED and setpoint.v_left == pytest.approx(0.2)
    s = status(sup, t, 'diffbot cmd_vel: publishers')
    assert s.level == WARN and X in s.message and 'allow-list' in s.message
    assert {kv.key: kv.value for kv in s.values}[f'ignored/{X}'] == '30'


def test_an_empty_allow_list_lets_any_node_drive():
    sup = supervisor(publishers=())
    assert sup.command(X, cmd(0.0), 0.0) == PASSED


def test_two_allowed_publishers_competing_stop_the_robot_until_one_falls_silent():
    sup = supervisor()
    window = sup.config.allow_list.compete_window
    accel = sup.guard.config.max_wheel_acceleration

    def run(start, end, publishers):
        """The plant loop every PERIOD, each publisher commanding every 5 periods."""
        outcomes, setpoints = [], []
        for k in range(round((end - start) / PERIOD)):
            t = start + k * PERIOD
            if k % 5 == 0:
                outcomes += [sup.command(p, cmd(t), t) for p in publishers]
            setpoints.append(sup.update(t))
        return outcomes, setpoints

    _, driving = run(0.0, 1.0, [A])
    assert driving[-1].reason == PASSED and driving[-1].v_left == pytest.approx(0.2)
    outcomes, held = run(1.0, 2.0, [A, B])
    assert outcomes[0] == PASSED and set(outcomes[1:]) == {COMPETING}    # A came first
    assert all(s.reason == COMPETING and s.v_left == s.v_right == 0.0 for s in held)
    assert status(sup, 2.0, 'diffbot cmd_vel: publishers').level == ERROR
    outcomes, resumed = run(2.0, 3.0, [A])                     # B fell silent at 1.95 s
    first = outcomes.index(PASSED)
    assert 1.95 + window <= 2.0 + 5 * PERIOD * first <= 1.95 + window + 5 * PERIOD + 1e-9
    speeds = [s.v_left for s in resumed]
    assert speeds[-1] == pytest.approx(0.2)
    assert max(b - a for a, b in zip(speeds, speeds[1:])) <= accel * PERIOD + 1e-9   # from rest


def test_allow_list_names_must_be_resolved_node_names():
    with pytest.raises(ValueError, match='resolved node name'):
        AllowListConfig(publishers=('lqr_DR',))


# ----------------------------------------------------------------------------- stalls
def test_a_driven_wheel_that_does_not_roll_stalls_within_the_configured_time():
    config = StallConfig()
    watch = StallWatch(config, 'left')
    t, position = 0.0, 0.0
    while not watch.update(t, 300.0, position):
        t += PERIOD
        assert t <= config.time + PERIOD + 1e-9
    assert t >= config.time - 1e-9 and watch.cutting(t)
    assert watch.cutting(t + config.cooldown - PERIOD)
    assert not watch.cutting(t + config.cooldown + 1e-9)


def test_a_wheel_rolling_or_barely_driven_is_not_stalled():
    config = StallConfig()
    watch = StallWatch(config, 'left')
    for k in range(300):                                    # 3 s rolling at 0.02 m/s
        assert not watch.update(k * PERIOD, 300.0, 0.02 * k * PERIOD)
    for k in range(300):                                    # 3 s blocked below min_command
        assert not watch.update(3.0 + k * PERIOD, config.min_command - 1.0, 0.06)


def test_a_stall_holds_the_robot_and_refuses_commands_until_the_cool_down_is_over():
    sup = supervisor()
    cooldown = sup.config.stall.cooldown
    t = -PERIOD
    stalled = ()
    while not stalled:                                      # left wheel blocked, right rolling
        t += PERIOD
        sup.command(A, cmd(t), t)
        sup.update(t)
        stalled = sup.encoder_reading(t, WheelAngles(t, 0.0, 0.2 * t / R), (300.0, 100.0),
                                      (0.0, 0.2), R)
    assert stalled == ('left',) and t <= sup.config.stall.time + PERIOD + 1e-9
    cut_at = t
    assert sup.motors_cut(t) and sup.update(t).reason == STALLED
    wheels = status(sup, t, 'diffbot wheels')
    assert wheels.level == ERROR and 'left wheel stalled' in wheels.message
    assert sup.command(A, cmd(t), t) == STALLED
    assert sup.command(A, cmd(cut_at + cooldown - PERIOD), cut_at + cooldown - PERIOD) == STALLED
    after = cut_at + cooldown + PERIOD
    assert not sup.motors_cut(after)
    assert sup.command(A, cmd(after), after) == PASSED           # a fresh command drives again
    assert sup.update(after + PERIOD).reason == PASSED
    assert status(sup, after + PERIOD, 'diffbot wheels').level == WARN   # reported for a while


# ----------------------------------------------------------------------------- encoders
def test_identical_encoder_readings_while_driven_are_reported_frozen():
    sup = supervisor()
    frozen_time = sup.config.encoders.frozen_time
    t = 0.0
    for k in range(100):                                    # rolling: fine
        t = k * PERIOD
        sup.encoder_reading(t, WheelAngles(t, k * 0.01, k * 0.01), (200.0, 200.0), (0.3, 0.3), R)
    assert status(sup, t, 'diffbot encoders').level == OK
    last_change = t
    while status(sup, t, 'diffbot encoders').level != ERROR:
        t += PERIOD
        assert t - last_change <= frozen_time + PERIOD + 1e-9
        sup.encoder_reading(t, WheelAngles(t, 0.99, 0.99), (200.0, 200.0), (0.0, 0.0), R)
    assert t - last_change >= frozen_time - 1e-9
    assert 'same reading' in status(sup, t, 'diffbot encoders').message
    t += PERIOD                                             # standing still is not frozen
    sup.encoder_reading(t, WheelAngles(t, 0.99, 0.99), (0.0, 0.0), (0.0, 0.0), R)
    assert status(sup, t, 'diffbot encoders').level == OK


def test_encoders_lost_stop_a_plant_that_needs_them():
    sup = supervisor(blind_stop=True)
    sup.encoder_reading(0.0, WheelAngles(0.0, 0.0, 0.0), (0.0, 0.0), (0.0, 0.0), R)
    sup.command(A, cmd(0.05), 0.05)
    assert sup.update(0.1).reason == PASSED
    timeout = sup.config.encoders.timeout
    lost = timeout + 2 * PERIOD
    assert sup.update(lost).reason == ENCODERS_LOST
    assert sup.command(A, cmd(lost), lost) == ENCODERS_LOST
    s = status(sup, lost, 'diffbot encoders')
    assert s.level == ERROR and 'motors are stopped' in s.message


def test_the_guard_status_gives_the_age_of_the_command_it_holds():
    sup = supervisor()
    assert 'command_age' not in {kv.key for kv in status(sup, 0.0, GUARD).values}
    assert sup.command(A, cmd(0.25), 0.25) == PASSED
    s = status(sup, 0.9, GUARD)                       # timed out 0.5 s after the command
    values = {kv.key: kv.value for kv in s.values}
    assert values['reason'] == TIMEOUT and float(values['command_age']) == pytest.approx(0.65)


def test_a_non_finite_command_is_reported_as_such():
    sup = supervisor()
    assert sup.command(A, BodyTwist(0.0, math.nan, 0.0), 0.0) == NON_FINITE
    assert sup.update(0.01).reason == NON_FINITE


# ----------------------------------------------------------------------------- the wheel drive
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
