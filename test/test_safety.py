"""The plant's command guard: stops on timeout, bad commands and shutdown; clamps to the limits."""
import math

import pytest

from diffbot.config import ConfigError, from_mapping
from diffbot.safety import (CLOCK_JUMP, NO_COMMAND, NON_FINITE, PASSED, SHUTDOWN, TIMEOUT,
                            CommandGuard, CommandGuardConfig)
from diffbot.types import BodyTwist

W = 0.151          # m, the paper robot's track width
DT = 0.01          # s, the plant loop period (100 Hz)


def make_guard(**overrides):
    return CommandGuard(CommandGuardConfig(**overrides), W)


def drive(guard, cmd, t0, duration, resend=True):
    """Run the plant loop from t0 for duration, resending cmd every loop when resend; last setpoint."""
    t = t0
    setpoint = None
    for _ in range(int(round(duration / DT))):
        if resend:
            guard.command(cmd, t)
        setpoint = guard.update(t)
        t += DT
    return setpoint


def test_wheels_stay_still_before_any_command():
    setpoint = make_guard().update(0.0)
    assert (setpoint.v_left, setpoint.v_right, setpoint.reason) == (0.0, 0.0, NO_COMMAND)


def test_steady_command_passes_unchanged_within_limits():
    guard = make_guard(max_wheel_acceleration=100.0)
    cmd = BodyTwist(0.0, 0.2, 0.5)
    setpoint = drive(guard, cmd, 0.0, 1.0)
    # wheels_from_body: v +- omega W / 2
    assert setpoint.reason == PASSED and not setpoint.clamped
    assert setpoint.v_right == pytest.approx(0.2 + 0.5 * W / 2, abs=1e-12)
    assert setpoint.v_left == pytest.approx(0.2 - 0.5 * W / 2, abs=1e-12)


def test_stops_when_no_command_arrives_within_the_timeout():
    guard = make_guard(command_timeout=0.5)
    cmd = BodyTwist(0.0, 0.2, 0.0)
    drive(guard, cmd, 0.0, 1.0)
    last_command_at = 0.99
    before = guard.update(last_command_at + 0.5)
    after = guard.update(last_command_at + 0.5 + DT)
    assert before.reason == PASSED and before.v_left == pytest.approx(0.2)
    assert (after.v_left, after.v_right, after.reason) == (0.0, 0.0, TIMEOUT)
    assert guard.last_command_at == pytest.approx(last_command_at)
    # The stale command never comes back by itself.
    assert drive(guard, cmd, 2.0, 1.0, resend=False).reason == TIMEOUT


def test_fresh_command_after_a_timeout_drives_again_from_rest():
    guard = make_guard(max_wheel_acceleration=2.0)
    cmd = BodyTwist(0.0, 0.2, 0.0)
    drive(guard, cmd, 0.0, 1.0)
    guard.update(5.0)
    guard.command(cmd, 5.0 + DT)
    setpoint = guard.update(5.0 + DT)
    # From rest (the stop) the ramp allows at most a * dt in the first loop.
    assert setpoint.reason == PASSED
    assert setpoint.v_left == pytest.approx(2.0 * DT)


@pytest.mark.parametrize('v, omega', [(math.nan, 0.0), (0.1, math.inf), (-math.inf, 0.0),
                                      (math.nan, math.nan)])
def test_non_finite_command_stops_the_wheels_at_once(v, omega):
    guard = make_guard()
    drive(guard, BodyTwist(0.0, 0.3, 0.0), 0.0, 1.0)
    assert guard.command(BodyTwist(1.0, v, omega), 1.0) is False
    setpoint = guard.update(1.0)
    assert (setpoint.v_left, setpoint.v_right, setpoint.reason) == (0.0, 0.0, NON_FINITE)
    assert guard.rejected[NON_FINITE] == 1
    assert all(math.isfinite(x) for x in (setpoint.v_left, setpoint.v_right))


def test_shutdown_stops_and_stays_stopped():
    guard = make_guard()
    cmd = BodyTwist(0.0, 0.3, 0.0)
    drive(guard, cmd, 0.0, 1.0)
    final = guard.shutdown(1.0)
    assert (final.v_left, final.v_right, final.reason) == (0.0, 0.0, SHUTDOWN)
    assert guard.command(cmd, 1.01) is False
    assert guard.update(1.01).reason == SHUTDOWN


def test_speed_limit_scales_both_wheels_and_keeps_the_curvature():
    guard = make_guard(max_wheel_speed=0.5, max_wheel_acceleration=100.0)
    cmd = BodyTwist(0.0, 0.8, 2.0)          # right wheel 0.951 m/s, left 0.649 m/s
    setpoint = drive(guard, cmd, 0.0, 1.0)
    assert setpoint.clamped
    assert max(abs(setpoint.v_left), abs(setpoint.v_right)) == pytest.approx(0.5)
    twist = setpoint.body_twist(W)
    assert twist.omega / twist.v == pytest.approx(cmd.omega / cmd.v)


def test_acceleration_limit_ramps_each_wheel_at_most_a_dt_per_loop():
    a_max = 1.0
    guard = make_guard(max_wheel_acceleration=a_max)
    cmd = BodyTwist(0.0, 0.5, 0.0)
    speeds = []
    for k in range(101):
        guard.command(cmd, k * DT)
        speeds.append(guard.update(k * DT).v_right)
    steps = [b - a for a, b in zip(speeds, speeds[1:])]
    assert speeds[0] == 0.0                  # the first loop starts from rest
    assert max(steps) <= a_max * DT + 1e-12
    # 0.5 m/s at 1 m/s^2 is reached after 0.5 s and then held.
    assert speeds[49] < 0.5 and speeds[-1] == pytest.approx(0.5)


def test_acceleration_limit_uses_the_measured_loop_period():
    guard = make_guard(max_wheel_acceleration=1.0)
    guard.command(BodyTwist(0.0, 0.5, 0.0), 0.0)
    guard.update(0.0)
    late = guard.update(0.1)                 # a late loop: 100 ms, not 10 ms
    assert late.v_left == pytest.approx(0.1)


def test_clock_running_backwards_drops_the_old_command():
    guard = make_guard()
    drive(guard, BodyTwist(0.0, 0.2, 0.0), 10.0, 1.0)
    setpoint = guard.update(0.0)
    assert (setpoint.v_left, setpoint.v_right, setpoint.reason) == (0.0, 0.0, CLOCK_JUMP)


def test_stop_transitions_are_counted_once_per_stop():
    guard = make_guard()
    drive(guard, BodyTwist(0.0, 0.2, 0.0), 0.0, 0.2)
    for k in range(100):
        guard.update(1.0 + k * DT)
    assert guard.stops[TIMEOUT] == 1


def test_config_rejects_non_positive_limits_naming_the_key():
    with pytest.raises(ConfigError, match='command_timeout'):
        from_mapping(CommandGuardConfig, {'command_timeout': 0.0}, 'command_guard')
    with pytest.raises(ConfigError, match='max_wheel_speedd'):
        from_mapping(CommandGuardConfig, {'max_wheel_speedd': 1.0}, 'command_guard')
