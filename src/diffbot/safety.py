"""The plant's command guard: what reaches the wheels is always a safe, bounded wheel-speed setpoint.

The guard sits between the command the plant receives (``/cmd_vel``, a BodyTwist) and the
wheel-speed loop. It stops the wheels (zero setpoint, at once) when:
- no command has arrived for ``command_timeout`` seconds (a lost link or a dead controller),
- a command holds a NaN or infinite value (the command is dropped, not repaired),
- the plant shuts down (``shutdown()``; latched, nothing moves the wheels afterwards),
- the plant's clock runs backwards (a restarted simulation: the old command is stale).
Otherwise it passes the command on, clamped to the wheel-speed limit (both wheels scaled by the same
factor, so the commanded path curvature is kept) and to the wheel-acceleration limit (each wheel's
change per update bounded by ``max_wheel_acceleration * dt``, dt from the caller's clock).

Time is whatever clock the plant runs on (s); the guard never reads a clock itself.
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from typing import Optional

from diffbot.kinematics import wheels_from_body
from diffbot.types import BodyTwist

#: Why the guard's last setpoint is what it is (``WheelSetpoint.reason``).
PASSED = 'command'
NO_COMMAND = 'no command yet'
TIMEOUT = 'command timed out'
NON_FINITE = 'non-finite command'
SHUTDOWN = 'shutdown'
CLOCK_JUMP = 'clock jumped backwards'


@dataclass(frozen=True)
class CommandGuardConfig:
    """command_timeout: s without a command before the wheels stop (the plant's watchdog).
    max_wheel_speed: m/s, largest ground speed either wheel is commanded (the 120:1 motor's top
    speed at 6 V is about 0.6 m/s). max_wheel_acceleration: m/s^2, largest change rate of either
    wheel's setpoint while driving (stops are immediate).
    """
    command_timeout: float = 0.5
    max_wheel_speed: float = 0.6
    max_wheel_acceleration: float = 2.0

    def __post_init__(self):
        for name in ('command_timeout', 'max_wheel_speed', 'max_wheel_acceleration'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be a positive number, got {value!r}')


@dataclass(frozen=True)
class WheelSetpoint:
    """What the guard lets through to the wheel-speed loop.

    stamp: s, plant clock. v_left, v_right: m/s, wheel ground speeds, forward positive.
    reason: one of the module's reason strings; anything but PASSED means the wheels are stopped.
    clamped: True when the speed or acceleration limit changed the command.
    """
    stamp: float
    v_left: float
    v_right: float
    reason: str
    clamped: bool = False

    @property
    def stopped(self) -> bool:
        return self.reason != PASSED

    def body_twist(self, track_width: float) -> BodyTwist:
        """The setpoint as a body velocity (paper eqs 3 and 4); track_width in m."""
        return BodyTwist(self.stamp, 0.5 * (self.v_right + self.v_left),
                         (self.v_right - self.v_left) / track_width)


class CommandGuard:
    """Turns received commands into safe wheel setpoints; see the module docstring.

    Call ``command(cmd, now)`` for every command received and ``update(now)`` once per plant loop;
    ``rejected`` counts dropped commands by reason, ``stops`` counts transitions into a stop.
    """

    def __init__(self, config: CommandGuardConfig, track_width: float):
        if not (math.isfinite(track_width) and track_width > 0.0):
            raise ValueError(f'track_width must be a positive number of metres, got {track_width!r}')
        self.config = config
        self.track_width = track_width
        self.rejected: Counter = Counter()
        self.stops: Counter = Counter()
        self._target: Optional[tuple[float, float]] = None   # (v_left, v_right), m/s, unclamped
        self._received_at: Optional[float] = None
        self._last: Optional[WheelSetpoint] = None
        self._idle_reason = NO_COMMAND                       # why there is no target
        self._shut_down = False

    @property
    def last(self) -> Optional[WheelSetpoint]:
        """The most recent setpoint from ``update``, or None before the first."""
        return self._last

    @property
    def last_command_at(self) -> Optional[float]:
        """Plant time (s) the command now held was received; None when there is none."""
        return self._received_at

    def command(self, cmd: BodyTwist, now: float) -> bool:
        """Take one received command (v m/s, omega rad/s) at plant time ``now``; False if dropped.

        A non-finite command is dropped and stops the wheels until the next good command arrives.
        """
        if self._shut_down:
            self.rejected[SHUTDOWN] += 1
            return False
        if not (math.isfinite(cmd.v) and math.isfinite(cmd.omega) and math.isfinite(now)):
            self.rejected[NON_FINITE] += 1
            self._drop_target(NON_FINITE)
            return False
        v_right, v_left = wheels_from_body(cmd.v, cmd.omega, self.track_width)
        self._target = (v_left, v_right)
        self._received_at = now
        return True

    def shutdown(self, now: float) -> WheelSetpoint:
        """Stop for good (node shutdown); returns the zero setpoint to send."""
        self._shut_down = True
        return self.update(now)

    def update(self, now: float) -> WheelSetpoint:
        """The setpoint for the wheel-speed loop at plant time ``now`` (s)."""
        reason = self._stop_reason_at(now)
        if reason is not None:
            return self._emit(WheelSetpoint(now, 0.0, 0.0, reason))
        v_left, v_right = self._target
        clamped = False
        # Speed limit: scale both wheels alike so the path's curvature v/omega is kept.
        peak = max(abs(v_left), abs(v_right))
        if peak > self.config.max_wheel_speed:
            scale = self.config.max_wheel_speed / peak
            v_left, v_right = v_left * scale, v_right * scale
            clamped = True
        # Acceleration limit against the previous setpoint (at rest before the first), dt from the
        # caller's clock; the change is scaled as a whole, so both wheels reach the target together.
        prev = self._last or WheelSetpoint(now, 0.0, 0.0, NO_COMMAND)
        max_step = self.config.max_wheel_acceleration * max(0.0, now - prev.stamp)
        step_left, step_right = v_left - prev.v_left, v_right - prev.v_right
        peak_step = max(abs(step_left), abs(step_right))
        if peak_step > max_step:
            scale = max_step / peak_step
            v_left = prev.v_left + step_left * scale
            v_right = prev.v_right + step_right * scale
            clamped = True
        return self._emit(WheelSetpoint(now, v_left, v_right, PASSED, clamped))

    def _stop_reason_at(self, now: float) -> Optional[str]:
        if self._shut_down:
            return SHUTDOWN
        if not math.isfinite(now):
            return CLOCK_JUMP
        if self._last is not None and now < self._last.stamp:
            self._drop_target(CLOCK_JUMP)
            self._last = None
        if self._target is None:
            return self._idle_reason
        if now - self._received_at > self.config.command_timeout:
            return TIMEOUT
        return None

    def drop(self, reason: str) -> None:
        """Drop the command now, as a NaN command does, under ``reason``; the next command
        accepted drives again from the zero setpoint, within the acceleration limit."""
        self._drop_target(reason)

    def _drop_target(self, reason: str) -> None:
        self._target = None
        self._received_at = None
        self._idle_reason = reason

    def _emit(self, setpoint: WheelSetpoint) -> WheelSetpoint:
        if setpoint.stopped and (self._last is None or not self._last.stopped
                                 or self._last.reason != setpoint.reason):
            self.stops[setpoint.reason] += 1
        self._last = setpoint
        return setpoint
