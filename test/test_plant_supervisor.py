"""The plant's supervisor without a master (diffbot.plant.supervisor): allow-list, competing
publishers, a name taken over, stalls and encoder faults as they reach the setpoint and the
plant's health.

Times are plant seconds passed in; nothing here sleeps. The stall and freeze bounds follow from
StallConfig / EncoderWatchConfig: a stall is found at the first reading at least ``time`` s after
the wheel last rolled ``min_travel`` while driven, so within one reading period of ``time``.
"""
import math

import pytest

from diffbot.diagnostics import Level
from diffbot.kinematics import RobotGeometry
from diffbot.plant.config import AllowListConfig, PlantSupervisionConfig, StallConfig
from diffbot.plant.gate import NOT_ALLOWED
from diffbot.plant.supervisor import (COMPETING, ENCODERS_LOST, GUARD_STATUS, PUBLISHERS_STATUS,
                                      STALLED, TAKEOVER, PlantSupervisor)
from diffbot.safety import NON_FINITE, PASSED, TIMEOUT, CommandGuardConfig
from diffbot.types import BodyTwist, WheelAngles

OK, WARN, ERROR = Level.OK, Level.WARN, Level.ERROR
GEOMETRY = RobotGeometry()
R = GEOMETRY.wheel_radius
PERIOD = 0.01                   # s, the plant loop and encoder period
A, B, X = '/controller_a', '/controller_b', '/intruder'
GUARD = GUARD_STATUS


def supervisor(publishers=(A, B), blind_stop=False, **stall):
    config = PlantSupervisionConfig(allow_list=AllowListConfig(publishers=tuple(publishers)),
                                    stall=StallConfig(**stall))
    return PlantSupervisor(config, CommandGuardConfig(), GEOMETRY.track_width, 1 / PERIOD,
                           stop_when_blind=blind_stop)


def cmd(now, v=0.2):
    return BodyTwist(now, v, 0.0)


def status(sup, now, name):
    setpoint = sup.update(now)
    return {h.name: h for h in sup.health(now, setpoint)}[name]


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
    assert s.value(f'ignored/{X}') == '30'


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
    assert status(sup, 0.0, GUARD).value('command_age') is None
    assert sup.command(A, cmd(0.25), 0.25) == PASSED
    s = status(sup, 0.9, GUARD)                       # timed out 0.5 s after the command
    assert s.value('reason') == TIMEOUT and float(s.value('command_age')) == pytest.approx(0.65)


def test_a_non_finite_command_is_reported_as_such():
    sup = supervisor()
    assert sup.command(A, BodyTwist(0.0, math.nan, 0.0), 0.0) == NON_FINITE
    assert sup.update(0.01).reason == NON_FINITE




# ----------------------------------------------------------------------------- a name taken over
def test_a_name_taken_over_mid_run_holds_the_robot_and_names_both_addresses():
    sup = supervisor(publishers=(A,))
    window = sup.config.allow_list.takeover_window
    t = 0.0
    for k in range(100):                                    # A drives from its address for 1 s
        t = k * PERIOD
        if k % 5 == 0:
            assert sup.command(A, cmd(t), t, '10.0.0.2:40001') == PASSED
        sup.update(t)
    assert status(sup, t, PUBLISHERS_STATUS).message.endswith('at 10.0.0.2:40001')
    t += 0.3                                                # a new process under A's name
    assert sup.command(A, cmd(t, 0.5), t, '10.0.0.9:51234') == TAKEOVER
    setpoint = sup.update(t)
    assert setpoint.reason == TAKEOVER and setpoint.v_left == setpoint.v_right == 0.0
    s = status(sup, t, PUBLISHERS_STATUS)
    assert s.level == ERROR and '10.0.0.2:40001' in s.message and '10.0.0.9:51234' in s.message
    assert s.value('takeover/old_address') == '10.0.0.2:40001'
    assert status(sup, t, GUARD).level == ERROR
    for k in range(1, 300):                                 # the newcomer keeps publishing: held
        t += PERIOD
        if k % 5 == 0:
            assert sup.command(A, cmd(t, 0.5), t, '10.0.0.9:51234') == TAKEOVER
        assert sup.update(t).reason == TAKEOVER
    assert sup.command(A, cmd(t), t, '10.0.0.2:40001') == TAKEOVER   # the old one as well
    assert sup.refused[TAKEOVER] == 61
    t += window + PERIOD                                    # a pause: the run is over
    assert status(sup, t, PUBLISHERS_STATUS).level == WARN       # reported, no longer holding
    assert sup.command(A, cmd(t), t, '10.0.0.7:40500') == PASSED  # a new run, a new process
    assert sup.update(t + PERIOD).reason == PASSED
    assert status(sup, t + PERIOD, PUBLISHERS_STATUS).value('runs') == '2'


def test_an_ignored_publisher_neither_keeps_a_run_going_nor_takes_it_over():
    sup = supervisor(publishers=(A,))
    window = sup.config.allow_list.takeover_window
    assert sup.command(A, cmd(0.0), 0.0, '10.0.0.2:40001') == PASSED
    for k in range(1, 40):                                  # X from its own address, ignored
        assert sup.command(X, cmd(k * 0.1), k * 0.1, '10.0.0.9:51234') == NOT_ALLOWED
    t = 4.0                                                 # > window after A's last: a new run
    assert t > window
    assert sup.command(A, cmd(t), t, '10.0.0.3:40002') == PASSED
