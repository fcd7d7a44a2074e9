"""The plant's supervisor: the command guard (diffbot.safety) with who may drive
(diffbot.plant.gate), the stall watch per wheel and the encoders' health around it, and the
plant's state as diffbot.diagnostics.Health, each with a level and a sentence saying what to do.
Times in s of plant time (the simulator's clock, or ROS time on the robot)."""
from __future__ import annotations

import threading
from collections import Counter
from typing import Optional, Sequence

from diffbot.diagnostics import Health, Level
from diffbot.plant.config import PlantSupervisionConfig
from diffbot.plant.gate import NOT_ALLOWED, TAKEN_OVER, CommandGate
from diffbot.plant.health import DiagnosticsSchedule, encoder_monitor
from diffbot.plant.stall import StallWatch
from diffbot.safety import NON_FINITE, PASSED, SHUTDOWN, CommandGuard, CommandGuardConfig, WheelSetpoint
from diffbot.types import BodyTwist, WheelAngles

#: Reasons the plant holds the wheels still, besides the guard's own (WheelSetpoint.reason).
TAKEOVER = 'publisher taken over'
COMPETING = 'competing publishers'
STALLED = 'wheel stalled'
ENCODERS_LOST = 'no encoder readings'

#: The plant's Health names (the DiagnosticStatus names on /diagnostics).
GUARD_STATUS = 'diffbot plant: command guard'
PUBLISHERS_STATUS = 'diffbot cmd_vel: publishers'
WHEELS_STATUS = 'diffbot wheels'
ENCODERS_STATUS = 'diffbot encoders'


class PlantGuard(CommandGuard):
    """The command guard with the plant's own stops: ``hold(reason)`` drops the command at once,
    as a NaN command does, under that reason; the next command accepted drives again, from the
    zero setpoint and within the acceleration limit."""

    def hold(self, reason: str) -> None:
        self.drop(reason)


def _values(pairs: dict) -> tuple[tuple[str, str], ...]:
    return tuple((k, str(v)) for k, v in pairs.items())


class PlantSupervisor:
    """The command guard with the gate, stall and encoder watch around it; thread safe.

    config: PlantSupervisionConfig. guard_config: CommandGuardConfig. track_width: m.
    encoder_rate: Hz of the encoder readings. stop_when_blind: hold the wheels while the
    encoders are lost (the hardware plant, whose wheel-speed loop needs them; the simulator's
    loops read their counters directly).
    """

    def __init__(self, config: PlantSupervisionConfig, guard_config: CommandGuardConfig,
                 track_width: float, encoder_rate: float, stop_when_blind: bool):
        self.config = config
        self.stop_when_blind = stop_when_blind
        self.guard = PlantGuard(guard_config, track_width)
        self.gate = CommandGate(config.allow_list)
        self.stalls = (StallWatch(config.stall, 'left'), StallWatch(config.stall, 'right'))
        self.encoders = encoder_monitor(config, encoder_rate, stop_when_blind)
        self.refused: Counter = Counter()      # admitted commands refused, by hold reason
        self.commands = (0.0, 0.0)             # motor commands at the last reading, driver units
        self.speeds = (0.0, 0.0)               # measured wheel ground speeds, m/s
        self.schedule = DiagnosticsSchedule(config.diagnostics.period)
        self._lock = threading.RLock()

    def hold_reason(self, now: float) -> Optional[str]:
        """Why the wheels must stay still now besides the guard's reasons, or None."""
        if self.gate.taken_over(now):
            return TAKEOVER
        if self.gate.competing(now):
            return COMPETING
        if any([s.cutting(now) for s in self.stalls]):
            return STALLED
        if self.stop_when_blind and self.encoders.age(now) > self.config.encoders.timeout:
            return ENCODERS_LOST
        return None

    def command(self, publisher: str, cmd: BodyTwist, now: float, address: str = '') -> str:
        """One /cmd_vel from node ``publisher`` over the connection from ``address`` (host:port,
        '' unknown) at plant time now; returns what became of it: PASSED, NOT_ALLOWED, a hold
        reason, or the guard's rejection (NON_FINITE, SHUTDOWN)."""
        with self._lock:
            admitted = self.gate.admit(publisher, now, address)
            if admitted == NOT_ALLOWED:
                return NOT_ALLOWED
            hold = TAKEOVER if admitted == TAKEN_OVER else self.hold_reason(now)
            if hold is not None:
                self.refused[hold] += 1
                self.guard.hold(hold)
                return hold
            shut_down = self.guard.rejected[SHUTDOWN]
            if self.guard.command(cmd, now):
                return PASSED
            return SHUTDOWN if self.guard.rejected[SHUTDOWN] > shut_down else NON_FINITE

    def update(self, now: float) -> WheelSetpoint:
        """The setpoint for this plant loop."""
        with self._lock:
            hold = self.hold_reason(now)
            if hold is not None:
                self.guard.hold(hold)
            return self.guard.update(now)

    def encoder_reading(self, now: float, angles: WheelAngles, commands: tuple[float, float],
                        speeds: tuple[float, float], wheel_radius: float) -> tuple[str, ...]:
        """One encoder reading (wheel angles, rad) with the motor commands applied meanwhile
        (driver units, forward positive) and the measured speeds (m/s); returns the wheels found
        stalled by it."""
        with self._lock:
            self.commands, self.speeds = commands, speeds
            driven = max(abs(commands[0]), abs(commands[1])) >= self.config.stall.min_command
            self.encoders.reading(now, angles.stamp, (angles.left, angles.right), changing=driven)
            stalled = []
            for watch, command, angle in zip(self.stalls, commands, (angles.left, angles.right)):
                if watch.update(now, command, angle * wheel_radius):
                    stalled.append(watch.wheel)
            if stalled:
                self.guard.hold(STALLED)
            return tuple(stalled)

    def encoder_failure(self, now: float, reason: str = 'read_failed') -> None:
        """A read that gave no reading (counted as rejected under ``reason``)."""
        with self._lock:
            self.encoders.rejected(reason, now)

    def motors_cut(self, now: float) -> bool:
        """True while a stall keeps the motors cut (the plant must not drive them at all)."""
        with self._lock:
            return any([s.cutting(now) for s in self.stalls])

    def shutdown(self, now: float) -> WheelSetpoint:
        with self._lock:
            return self.guard.shutdown(now)

    # ------------------------------------------------------------------ health
    def health(self, now: float, setpoint: WheelSetpoint) -> list[Health]:
        """The plant's health: command guard, cmd_vel publishers, wheels, encoders."""
        with self._lock:
            return [self._guard_health(setpoint), self._publishers_health(now),
                    self._wheels_health(now), self._encoders_health(now)]

    def due(self, now: float, healths: Sequence[Health], setpoint: WheelSetpoint) -> bool:
        """Whether to report ``healths`` now: every diagnostics.period, and at once when the
        setpoint's reason or a level changes."""
        key = (setpoint.reason,) + tuple((h.name, h.level) for h in healths)
        return self.schedule.due(now, key)

    def _guard_health(self, setpoint: WheelSetpoint) -> Health:
        reason = setpoint.reason
        if reason == PASSED:
            level, message = Level.OK, 'driving' + (' (command clamped to the limits)' if setpoint.clamped else '')
        elif reason == NON_FINITE:
            level, message = Level.ERROR, 'stopped: a cmd_vel held NaN or inf; check the controller'
        elif reason == SHUTDOWN:
            level, message = Level.WARN, 'stopped: the plant is shutting down'
        elif reason == TAKEOVER:
            level, message = Level.ERROR, ('stopped: another connection took over the name of the '
                                           'node driving (see "diffbot cmd_vel")')
        elif reason == COMPETING:
            level, message = Level.ERROR, 'stopped: two nodes publish cmd_vel (see "diffbot cmd_vel")'
        elif reason == STALLED:
            level, message = Level.ERROR, 'stopped: a wheel stalled (see "diffbot wheels")'
        elif reason == ENCODERS_LOST:
            level, message = Level.ERROR, 'stopped: no encoder readings (see "diffbot encoders")'
        else:
            level, message = Level.WARN, f'stopped: {reason}'
        values = {'reason': reason, 'clamped': 'true' if setpoint.clamped else 'false',
                  'v_left_setpoint': f'{setpoint.v_left:.4f}',
                  'v_right_setpoint': f'{setpoint.v_right:.4f}'}
        if self.guard.last_command_at is not None:       # s since the command held arrived
            values['command_age'] = f'{setpoint.stamp - self.guard.last_command_at:.4f}'
        values.update({f'rejected/{k}': v for k, v in self.guard.rejected.items()})
        values.update({f'refused/{k}': v for k, v in self.refused.items()})
        values.update({f'stops/{k}': v for k, v in self.guard.stops.items()})
        return Health(GUARD_STATUS, level, message, _values(values))

    def _publishers_health(self, now: float) -> Health:
        gate = self.gate
        allowed = ', '.join(sorted(gate.allowed)) or 'any node'
        report_time = self.config.diagnostics.report_time
        taken = gate.taken_over(now)
        past = gate.last_takeover
        competing = gate.competing(now)
        ignored = gate.recently_ignored(now, report_time)
        window = self.config.allow_list.takeover_window
        if taken:
            level = Level.ERROR
            message = (f'holding the robot still: {taken.publisher} drove this run from '
                       f'{taken.old}, and its cmd_vel now comes from {taken.new} (another node '
                       f'started under the same name; the master shuts the first one down). Stop '
                       f'the node at {taken.new}; a new run starts with the first cmd_vel after '
                       f'{window:g} s without any')
        elif competing:
            level = Level.ERROR
            message = (f'refusing every cmd_vel and holding the robot still: {" and ".join(competing)} '
                       f'both publish; stop all but one of them')
        elif past is not None and 0.0 <= now - past.at <= report_time + window:
            level = Level.WARN
            message = (f'{past.publisher}\'s name was taken over {now - past.at:.1f} s ago '
                       f'({past.old} replaced by {past.new}); a new run has started or starts '
                       f'with the next cmd_vel')
        elif ignored:
            level = Level.WARN
            message = (f'ignoring cmd_vel from {", ".join(ignored)}: not in the allow-list '
                       f'({allowed}); if that node should drive, add it to '
                       f'plant_supervision/allow_list/publishers, otherwise find who runs it')
        elif gate.last_publisher:
            address = gate.address(gate.last_publisher)
            level, message = Level.OK, f'obeying {gate.last_publisher}' + (f' at {address}' if address else '')
        else:
            level, message = Level.OK, 'no cmd_vel received yet'
        values = {'allowed': allowed, 'last_publisher': gate.last_publisher,
                  'address': gate.address(gate.last_publisher),
                  'competing': ' '.join(competing), 'refused/competing': self.refused[COMPETING],
                  'runs': gate.runs, 'takeovers': gate.takeovers,
                  'refused/taken_over': self.refused[TAKEOVER]}
        if past is not None:
            values.update({'takeover/publisher': past.publisher, 'takeover/old_address': past.old,
                           'takeover/new_address': past.new})
        values.update({f'ignored/{p}': n for p, n in gate.ignored.items()})
        return Health(PUBLISHERS_STATUS, level, message, _values(values))

    def _wheels_health(self, now: float) -> Health:
        c = self.config.stall
        cut = [s for s in self.stalls if s.cut_at is not None and s.cutting(now)]
        recent = [s for s in self.stalls if s.last_stall is not None
                  and 0.0 <= now - s.last_stall[0] <= self.config.diagnostics.report_time]
        if cut:
            s = cut[0]
            t, command, travel = s.last_stall
            left = max(0.0, c.cooldown - (now - t))
            level = Level.ERROR
            message = (f'{" and ".join(w.wheel for w in cut)} wheel stalled: commanded '
                       f'{abs(command):.0f} of 480 but rolled {1000 * travel:.1f} mm in {c.time:g} s; '
                       f'both motors cut. Free the wheel; the plant drives again on a new command '
                       f'in {left:.1f} s')
        elif recent:
            level = Level.WARN
            message = (f'{" and ".join(s.wheel for s in recent)} wheel stalled '
                       f'{now - recent[0].last_stall[0]:.1f} s ago; driving again on new commands')
        else:
            level, message = Level.OK, 'no stall'
        values = {'command_left': f'{self.commands[0]:.1f}', 'command_right': f'{self.commands[1]:.1f}',
                  'speed_left': f'{self.speeds[0]:.4f}', 'speed_right': f'{self.speeds[1]:.4f}',
                  'stalls_left': self.stalls[0].stalls, 'stalls_right': self.stalls[1].stalls,
                  'cut': 'true' if cut else 'false'}
        return Health(WHEELS_STATUS, level, message, _values(values))

    def _encoders_health(self, now: float) -> Health:
        h = self.encoders.health(now)
        return Health(ENCODERS_STATUS, h.level, h.message, h.values)
