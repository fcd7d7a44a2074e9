"""What both plant nodes share (the simulated one and the one on the robot's hardware).

One plant loop, in plant time (s: the simulator's clock, or ROS time on the robot):

    /cmd_vel --> CommandGate: is its publisher allowed, and alone? --> PlantGuard --> WheelSetpoint
    encoder readings, motor commands --> StallWatch per wheel, encoder monitor --> hold the guard, cut

- ``CommandGate``: the allow-list of publisher node names (empty: any node). A command from a node
  not on it is ignored and reported. While two publishers both commanded within
  ``compete_window``, every command is refused and the robot stops, until one of them falls silent.
- ``StallWatch``: a wheel whose motor is driven with at least ``min_command`` (of +-480) for
  ``time`` s without rolling ``min_travel`` is stalled: the plant cuts both motors (a stalled
  gearmotor draws its stall current and heats; the robot would pivot about the blocked wheel),
  reports it, refuses commands for ``cooldown`` s and then drives again on the next command.
- ``encoder_monitor``, ``imu_monitor``: diffbot.diagnostics.SensorMonitor (rate, age, delay,
  rejections, frozen and clipped readings) set up for the robot's streams; the encoders count as
  frozen when both wheels' readings stay identical while a motor is driven.
- ``PlantSupervisor``: the above around the command guard; ``statuses`` gives the plant's
  diagnostic_msgs/DiagnosticStatus list, each with a level and a sentence saying what to do.
- ``PlantRos``: the ROS side: /cmd_vel through the resubscribing watchdog, the publisher's name
  from the connection header (``callerid``), and /diagnostics.
- ``GroundTruthPublisher``: /ground_truth/odom, its TF and /ground_truth/path (the simulated and
  the emulated robot).
Configuration: ``PlantSupervisionConfig``, /diffbot/plant_supervision (set by plant.launch); the
hardware nodes' devices, ``load_hardware``: config/hardware.yaml with private overrides.
"""
from __future__ import annotations

import dataclasses
import math
import threading
from collections import Counter
from dataclasses import dataclass, field
from typing import Callable, Optional, Sequence

import rospy
import tf2_ros
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry, Path

from diffbot.config import require_positive
from diffbot import config as cfg
from diffbot.diagnostics import Health, Level, SensorHealthConfig, SensorMonitor
from diffbot.drivers.config import HardwareConfig, load_hardware_config
from diffbot.drivers.errors import HardwareUnavailable
from diffbot.drivers.imu import BiasCalibrationError
from diffbot.kinematics import RobotGeometry
from diffbot.ros.runner import run_node
from diffbot.ros import convert, frames, params
from diffbot.ros.path_trail import PathTrail
from diffbot.ros.watchdog import SubscriberWatchdog, publisher
from diffbot.safety import NON_FINITE, PASSED, SHUTDOWN, CommandGuard, WheelSetpoint
from diffbot.types import BodyTwist, GroundTruth, Pose2D, WheelAngles

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR

#: Reasons the plant holds the wheels still, besides the guard's own (WheelSetpoint.reason).
COMPETING = 'competing publishers'
STALLED = 'wheel stalled'
ENCODERS_LOST = 'no encoder readings'

#: What CommandGate.admit says of one command.
ADMITTED = 'admitted'
NOT_ALLOWED = 'not allowed'

SUPERVISION_PARAM = 'plant_supervision'     # /diffbot/plant_supervision
IMU_FROZEN_AFTER = 0.25                     # s of identical IMU samples that mean a stuck chip


# ----------------------------------------------------------------------------- configuration

@dataclass(frozen=True)
class AllowListConfig:
    """Who may drive. publishers: resolved ROS node names (``/robot_controller/lqr_DR``) whose
    /cmd_vel the plant obeys; empty: any node. compete_window: s of plant time; two publishers
    that both sent a command within it compete, and every command is refused until one of them
    has been silent that long."""
    publishers: tuple[str, ...] = ()
    compete_window: float = 0.5

    def __post_init__(self):
        for name in self.publishers:
            if not (isinstance(name, str) and name.startswith('/') and len(name) > 1):
                raise ValueError(f'publishers: {name!r} is not a resolved node name (e.g. '
                                 f'/robot_controller/lqr_DR)')
        require_positive(self, 'compete_window')


@dataclass(frozen=True)
class StallConfig:
    """A wheel is stalled when its motor command stays at least min_command (driver units of
    +-480) for time s while the wheel rolls less than min_travel (m). Both motors are then cut
    and commands refused for cooldown s; the next command after it drives again. Defaults: 150
    of 480 is 1.9 V, 0.5 A into a blocked 120:1 motor; a free wheel at that command rolls about
    0.25 m/s, 12 cm in 0.5 s, far beyond 3 mm (23 encoder counts)."""
    min_command: float = 150.0
    min_travel: float = 0.003
    time: float = 0.5
    cooldown: float = 2.0

    def __post_init__(self):
        require_positive(self, 'min_command', 'min_travel', 'time')
        if not (math.isfinite(self.cooldown) and self.cooldown >= 0.0):
            raise ValueError(f'cooldown must be 0 or more seconds, got {self.cooldown!r}')


@dataclass(frozen=True)
class EncoderWatchConfig:
    """timeout: s without an encoder reading before they count as lost (ERROR; the hardware
    plant stops its motors, its wheel-speed loop being blind). frozen_time: s both wheels'
    readings may stay exactly the same while a motor is driven with at least
    stall.min_command before they count as frozen (ERROR)."""
    timeout: float = 0.2
    frozen_time: float = 0.3

    def __post_init__(self):
        require_positive(self, 'timeout', 'frozen_time')


@dataclass(frozen=True)
class PlantDiagnosticsConfig:
    """The robot side's diagnostics (the laptop side's are diffbot.diagnostics.DiagnosticsConfig).

    period: s between /diagnostics messages (a change of level is published at once).
    rate_window: s over which sensor rates are measured. min_rate_fraction: a sensor slower than
    this fraction of its nominal rate is reported (WARN). report_time: s a past fault (a stall,
    an ignored publisher) stays reported as WARN. imu_timeout: s without an IMU sample before
    the IMU counts as lost (ERROR)."""
    period: float = 1.0
    rate_window: float = 2.0
    min_rate_fraction: float = 0.8
    report_time: float = 5.0
    imu_timeout: float = 0.5

    def __post_init__(self):
        require_positive(self, 'period', 'rate_window', 'report_time', 'imu_timeout')
        if not 0.0 < self.min_rate_fraction <= 1.0:
            raise ValueError(f'min_rate_fraction must be in (0, 1], got {self.min_rate_fraction!r}')


@dataclass(frozen=True)
class PlantSupervisionConfig:
    """/diffbot/plant_supervision: who may drive, stalls, encoder faults, diagnostics."""
    allow_list: AllowListConfig = field(default_factory=AllowListConfig)
    stall: StallConfig = field(default_factory=StallConfig)
    encoders: EncoderWatchConfig = field(default_factory=EncoderWatchConfig)
    diagnostics: PlantDiagnosticsConfig = field(default_factory=PlantDiagnosticsConfig)


def load_supervision() -> PlantSupervisionConfig:
    """PlantSupervisionConfig from /diffbot/plant_supervision (defaults where absent)."""
    return params.load(PlantSupervisionConfig, SUPERVISION_PARAM)


def load_hardware(geometry: RobotGeometry) -> HardwareConfig:
    """The devices' configuration of a hardware node: the file ``~hardware_config`` (default
    config/hardware.yaml; the motors' signs from ``geometry`` unless it sets them), with the
    private overrides ``~imu`` (imu.type) and ``~encoders`` (encoders.backend) when not empty.
    (Not the parameter server: the file's nulls, "the chip's default", cannot travel over it.)"""
    path = params.private('hardware_config', '', str) or None
    hardware = load_hardware_config(path, geometry)
    imu_type = params.private('imu', '', str)
    backend = params.private('encoders', '', str)
    try:
        if imu_type:
            hardware = dataclasses.replace(hardware, imu=dataclasses.replace(hardware.imu, type=imu_type))
        if backend:
            hardware = dataclasses.replace(hardware, encoders=dataclasses.replace(hardware.encoders,
                                                                                  backend=backend))
    except ValueError as exc:
        raise cfg.ConfigError(f'{rospy.get_name()}: {exc}') from None
    return hardware


def run_hardware_node(name: str, build: Callable[[], object]) -> None:
    """run_node for nodes that open devices: an absent device (HardwareUnavailable) or a robot
    that never stood still for the gyro-bias calibration (BiasCalibrationError) also ends the
    process with one fatal line and exit code 2."""
    run_node(name, build, fatal=(HardwareUnavailable, BiasCalibrationError))


# ----------------------------------------------------------------------------- the pieces
class PlantGuard(CommandGuard):
    """The command guard with the plant's own stops: ``hold(reason)`` drops the command at once,
    as a NaN command does, under that reason; the next command accepted drives again, from the
    zero setpoint and within the acceleration limit."""

    def hold(self, reason: str) -> None:
        self.drop(reason)


class CommandGate:
    """Which /cmd_vel publishers the plant obeys (see AllowListConfig); no clock of its own.

    ignored: commands dropped by publisher (not on the allow-list). last_publisher: the node
    whose command was last admitted.
    """

    def __init__(self, config: AllowListConfig):
        self.config = config
        self.allowed = frozenset(config.publishers)
        self.ignored: Counter = Counter()
        self.last_publisher = ''
        self._heard: dict[str, float] = {}          # admitted publisher -> plant time last heard
        self._ignored_at: dict[str, float] = {}

    def admit(self, publisher: str, now: float) -> str:
        """ADMITTED or NOT_ALLOWED for a command from node ``publisher`` at plant time now."""
        if self.allowed and publisher not in self.allowed:
            self.ignored[publisher] += 1
            self._ignored_at[publisher] = now
            return NOT_ALLOWED
        self._heard[publisher] = now
        self.last_publisher = publisher
        return ADMITTED

    def competing(self, now: float) -> tuple[str, ...]:
        """The admitted publishers heard within compete_window, when there are two or more."""
        window = self.config.compete_window
        active = tuple(sorted(p for p, t in self._heard.items() if 0.0 <= now - t <= window))
        return active if len(active) >= 2 else ()

    def recently_ignored(self, now: float, within: float) -> tuple[str, ...]:
        return tuple(sorted(p for p, t in self._ignored_at.items() if 0.0 <= now - t <= within))


class StallWatch:
    """One wheel's stall detection (see StallConfig); times in s of plant time.

    ``update(now, command, position)`` after each encoder reading, with the motor command
    (driver units) and the wheel's ground travel so far (m); ``cutting(now)`` is True from the
    stall until the cool-down is over. stalls: how many so far.
    """

    def __init__(self, config: StallConfig, wheel: str):
        self.config = config
        self.wheel = wheel
        self.stalls = 0
        self.cut_at: Optional[float] = None
        self.last_stall: Optional[tuple[float, float, float]] = None   # (t, command, travel m)
        self._anchor: Optional[tuple[float, float]] = None             # (t, position) driven since

    def update(self, now: float, command: float, position: float) -> bool:
        """True when this reading finds the wheel stalled (once per stall)."""
        if self.cut_at is not None:
            return False
        c = self.config
        if abs(command) < c.min_command:
            self._anchor = None
            return False
        if self._anchor is None or abs(position - self._anchor[1]) >= c.min_travel:
            self._anchor = (now, position)
            return False
        if now - self._anchor[0] < c.time:
            return False
        self.stalls += 1
        self.cut_at = now
        self.last_stall = (now, command, abs(position - self._anchor[1]))
        self._anchor = None
        return True

    def cutting(self, now: float) -> bool:
        """While stalled and cooling down; after the cool-down the wheel may be driven again."""
        if self.cut_at is None:
            return False
        if now - self.cut_at >= self.config.cooldown or now < self.cut_at:
            self.cut_at = None
            return False
        return True


def encoder_monitor(config: PlantSupervisionConfig, nominal_rate: float,
                    stop_when_blind: bool) -> SensorMonitor:
    """The encoder stream's diffbot.diagnostics.SensorMonitor: lost after encoders.timeout s
    (late after half of it), frozen when both wheels' readings stay identical for
    encoders.frozen_time s while a motor is driven (feed ``changing`` accordingly), slow below
    diagnostics.min_rate_fraction of ``nominal_rate`` (Hz)."""
    e, d = config.encoders, config.diagnostics
    health = SensorHealthConfig(min_rate=d.min_rate_fraction * nominal_rate, window=d.rate_window,
                                stale_after=0.5 * e.timeout, silent_after=e.timeout,
                                frozen_after=e.frozen_time)
    stopped = '; the motors are stopped until they come back' if stop_when_blind else ''
    return SensorMonitor('wheel encoder', health,
                         check=f'check the encoder driver and its wiring (docs/hardware.md){stopped}',
                         frozen_hint='while the motors are driven: the encoder driver has stopped '
                                     'updating (kernel module, microcontroller, cable) or both '
                                     'wheels are blocked',
                         frozen_level=Level.ERROR)


def imu_monitor(config: PlantSupervisionConfig, name: str, nominal_rate: float,
                gyro_full_scale: float = math.inf) -> SensorMonitor:
    """An IMU stream's SensorMonitor: lost after diagnostics.imu_timeout s, frozen after 0.25 s
    of identical samples (a real IMU's noise differs from one sample to the next; at 100 Hz,
    25 equal samples are a stuck chip or bus), clipped at 99.5 % of gyro_full_scale (rad/s)."""
    d = config.diagnostics
    health = SensorHealthConfig(min_rate=d.min_rate_fraction * nominal_rate, window=d.rate_window,
                                stale_after=0.5 * d.imu_timeout, silent_after=d.imu_timeout,
                                frozen_after=IMU_FROZEN_AFTER,
                                clip_level=0.995 * gyro_full_scale)
    return SensorMonitor(name, health, check='check its wiring and the I2C bus (docs/hardware.md)')


def status_from_health(health: Health, name: str, hardware_id: str) -> DiagnosticStatus:
    """A core Health (diffbot.diagnostics) as a DiagnosticStatus named ``name``."""
    return diagnostic_status(name, int(health.level), health.message, hardware_id,
                             dict(health.values))


def diagnostic_status(name: str, level: int, message: str, hardware_id: str,
                      values: dict) -> DiagnosticStatus:
    status = DiagnosticStatus()
    status.name = name
    status.level = level
    status.message = message
    status.hardware_id = hardware_id
    status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
    return status


class DiagnosticsSchedule:
    """When to publish: every period s of plant time, and at once when ``key`` changes."""

    def __init__(self, period: float):
        self.period = period
        self._next = -math.inf
        self._key = None

    def due(self, now: float, key) -> bool:
        if now >= self._next or key != self._key or now < self._next - self.period:
            self._next = now + self.period
            self._key = key
            return True
        return False


# ----------------------------------------------------------------------------- the supervisor
class PlantSupervisor:
    """The command guard with the allow-list, stall and encoder watch around it; thread safe.

    config: PlantSupervisionConfig. guard: CommandGuardConfig. track_width: m. encoder_rate: Hz
    of the encoder readings. hardware_id: for the diagnostics ('simulated', 'emulated', the
    robot). stop_when_blind: hold the wheels while the encoders are lost (the hardware plant,
    whose wheel-speed loop needs them; the simulator's loops read their counters directly).
    """

    def __init__(self, config: PlantSupervisionConfig, guard_config, track_width: float,
                 encoder_rate: float, hardware_id: str, stop_when_blind: bool):
        self.config = config
        self.hardware_id = hardware_id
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
        if self.gate.competing(now):
            return COMPETING
        if any([s.cutting(now) for s in self.stalls]):
            return STALLED
        if self.stop_when_blind and self.encoders.age(now) > self.config.encoders.timeout:
            return ENCODERS_LOST
        return None

    def command(self, publisher: str, cmd: BodyTwist, now: float) -> str:
        """One /cmd_vel from node ``publisher`` at plant time now; returns what became of it:
        PASSED, NOT_ALLOWED, a hold reason, or the guard's rejection (NON_FINITE, SHUTDOWN)."""
        with self._lock:
            if self.gate.admit(publisher, now) == NOT_ALLOWED:
                return NOT_ALLOWED
            hold = self.hold_reason(now)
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

    # ------------------------------------------------------------------ diagnostics
    def statuses(self, now: float, setpoint: WheelSetpoint) -> list[DiagnosticStatus]:
        """The plant's diagnostics: command guard, cmd_vel publishers, wheels, encoders."""
        with self._lock:
            return [self._guard_status(setpoint), self._publishers_status(now),
                    self._wheels_status(now), self._encoders_status(now)]

    def due(self, now: float, statuses: Sequence[DiagnosticStatus], setpoint: WheelSetpoint) -> bool:
        key = (setpoint.reason,) + tuple((s.name, s.level) for s in statuses)
        return self.schedule.due(now, key)

    def _guard_status(self, setpoint: WheelSetpoint) -> DiagnosticStatus:
        reason = setpoint.reason
        if reason == PASSED:
            level, message = OK, 'driving' + (' (command clamped to the limits)' if setpoint.clamped else '')
        elif reason == NON_FINITE:
            level, message = ERROR, 'stopped: a cmd_vel held NaN or inf; check the controller'
        elif reason == SHUTDOWN:
            level, message = WARN, 'stopped: the plant is shutting down'
        elif reason == COMPETING:
            level, message = ERROR, 'stopped: two nodes publish cmd_vel (see "diffbot cmd_vel")'
        elif reason == STALLED:
            level, message = ERROR, 'stopped: a wheel stalled (see "diffbot wheels")'
        elif reason == ENCODERS_LOST:
            level, message = ERROR, 'stopped: no encoder readings (see "diffbot encoders")'
        else:
            level, message = WARN, f'stopped: {reason}'
        values = {'reason': reason, 'clamped': 'true' if setpoint.clamped else 'false',
                  'v_left_setpoint': f'{setpoint.v_left:.4f}',
                  'v_right_setpoint': f'{setpoint.v_right:.4f}'}
        if self.guard.last_command_at is not None:       # s since the command held arrived
            values['command_age'] = f'{setpoint.stamp - self.guard.last_command_at:.4f}'
        values.update({f'rejected/{k}': v for k, v in self.guard.rejected.items()})
        values.update({f'refused/{k}': v for k, v in self.refused.items()})
        values.update({f'stops/{k}': v for k, v in self.guard.stops.items()})
        return diagnostic_status('diffbot plant: command guard', level, message, self.hardware_id,
                                 values)

    def _publishers_status(self, now: float) -> DiagnosticStatus:
        gate = self.gate
        allowed = ', '.join(sorted(gate.allowed)) or 'any node'
        competing = gate.competing(now)
        ignored = gate.recently_ignored(now, self.config.diagnostics.report_time)
        if competing:
            level = ERROR
            message = (f'refusing every cmd_vel and holding the robot still: {" and ".join(competing)} '
                       f'both publish; stop all but one of them')
        elif ignored:
            level = WARN
            message = (f'ignoring cmd_vel from {", ".join(ignored)}: not in the allow-list '
                       f'({allowed}); if that node should drive, add it to '
                       f'plant_supervision/allow_list/publishers, otherwise find who runs it')
        elif gate.last_publisher:
            level, message = OK, f'obeying {gate.last_publisher}'
        else:
            level, message = OK, 'no cmd_vel received yet'
        values = {'allowed': allowed, 'last_publisher': gate.last_publisher,
                  'competing': ' '.join(competing), 'refused/competing': self.refused[COMPETING]}
        values.update({f'ignored/{p}': n for p, n in gate.ignored.items()})
        return diagnostic_status('diffbot cmd_vel: publishers', level, message, self.hardware_id,
                                 values)

    def _wheels_status(self, now: float) -> DiagnosticStatus:
        c = self.config.stall
        cut = [s for s in self.stalls if s.cut_at is not None and s.cutting(now)]
        recent = [s for s in self.stalls if s.last_stall is not None
                  and 0.0 <= now - s.last_stall[0] <= self.config.diagnostics.report_time]
        if cut:
            s = cut[0]
            t, command, travel = s.last_stall
            left = max(0.0, c.cooldown - (now - t))
            level = ERROR
            message = (f'{" and ".join(w.wheel for w in cut)} wheel stalled: commanded '
                       f'{abs(command):.0f} of 480 but rolled {1000 * travel:.1f} mm in {c.time:g} s; '
                       f'both motors cut. Free the wheel; the plant drives again on a new command '
                       f'in {left:.1f} s')
        elif recent:
            level = WARN
            message = (f'{" and ".join(s.wheel for s in recent)} wheel stalled '
                       f'{now - recent[0].last_stall[0]:.1f} s ago; driving again on new commands')
        else:
            level, message = OK, 'no stall'
        values = {'command_left': f'{self.commands[0]:.1f}', 'command_right': f'{self.commands[1]:.1f}',
                  'speed_left': f'{self.speeds[0]:.4f}', 'speed_right': f'{self.speeds[1]:.4f}',
                  'stalls_left': self.stalls[0].stalls, 'stalls_right': self.stalls[1].stalls,
                  'cut': 'true' if cut else 'false'}
        return diagnostic_status('diffbot wheels', level, message, self.hardware_id, values)

    def _encoders_status(self, now: float) -> DiagnosticStatus:
        return status_from_health(self.encoders.health(now), 'diffbot encoders', self.hardware_id)


# ----------------------------------------------------------------------------- ROS side
def publisher_name(msg) -> str:
    """The node that published a received message (rospy keeps the connection header)."""
    header = getattr(msg, '_connection_header', None) or {}
    return header.get('callerid', '')


class PlantRos:
    """/cmd_vel (through the resubscribing watchdog) into a PlantSupervisor, and /diagnostics.

    clock: the plant time now (s). ros_time: plant time -> ROS time (s), for stamps.
    """

    def __init__(self, ros, supervisor: PlantSupervisor, clock: Callable[[], float],
                 ros_time: Callable[[float], float] = lambda t: t, queue_size: int = 10):
        self.supervisor = supervisor
        self.clock = clock
        self.ros_time = ros_time
        self.diag_pub = publisher('/diagnostics', DiagnosticArray, queue_size=10)
        self.watchdog = SubscriberWatchdog(ros.watchdog.period, ros.watchdog.checks)
        self.cmd_sub = self.watchdog.subscribe(ros.topics.cmd_vel, Twist, self.on_cmd_vel, queue_size)
        self.watchdog.start()

    def on_cmd_vel(self, msg: Twist) -> None:
        now = self.clock()
        who = publisher_name(msg)
        outcome = self.supervisor.command(who, convert.body_twist_from_twist(msg, now), now)
        if outcome == NOT_ALLOWED:
            rospy.logwarn_throttle(5.0, f'cmd_vel from {who} ignored: not in the allow-list '
                                        f'({", ".join(sorted(self.supervisor.gate.allowed))})')
        elif outcome == COMPETING:
            rospy.logerr_throttle(5.0, f'cmd_vel refused: {" and ".join(self.supervisor.gate.competing(now))} '
                                       f'both publish; the robot is held still')
        elif outcome != PASSED:
            rospy.logwarn_throttle(5.0, f'cmd_vel ({msg.linear.x}, {msg.angular.z}) from {who} '
                                        f'dropped: {outcome}')

    def diagnostics(self, now: float, setpoint: WheelSetpoint, extra: Sequence[DiagnosticStatus] = (),
                    force: bool = False) -> None:
        """Publish the plant's statuses at plant time now (and ``extra``) when due, or at once
        with ``force``; stamped with the setpoint's time."""
        statuses = self.supervisor.statuses(now, setpoint) + list(extra)
        if self.supervisor.due(now, statuses, setpoint) or force:
            msg = DiagnosticArray()
            msg.header.stamp = convert.sec_to_stamp(self.ros_time(setpoint.stamp))
            msg.status = statuses
            self.diag_pub.publish(msg)


class GroundTruthPublisher:
    """/ground_truth/odom (and TF odom -> base_link_truth) at ground_truth_rate, and
    /ground_truth/path twice a second, of a simulated robot started at ``start`` (world)."""

    PATH_PERIOD = 0.5      # s between path messages

    def __init__(self, ros, start: Pose2D):
        plant = ros.plant
        self.frames = ros.frames
        self.start = start
        self.period = 1.0 / plant.ground_truth_rate
        self.pub = publisher(ros.topics.ground_truth, Odometry, queue_size=plant.queue_size)
        self.path_pub = publisher(ros.topics.ground_truth_path, Path, queue_size=2)
        self.tf = tf2_ros.TransformBroadcaster()
        self._path = PathTrail(plant.path_spacing, plant.path_poses)
        self._next = 0.0
        self._next_path = 0.0

    def maybe_publish(self, truth: GroundTruth, offset: float) -> None:
        """Publish if due; truth in the simulator's world and time, offset: ROS time of t = 0."""
        if truth.stamp < self._next:
            return
        self._next += self.period
        if self._next <= truth.stamp:          # fell behind: no burst to catch up
            self._next = truth.stamp + self.period
        truth = frames.truth_in(self.start, truth)
        stamp = truth.stamp + offset
        f = self.frames
        self.pub.publish(convert.odometry_from_ground_truth(
            GroundTruth(stamp, truth.pose, truth.v, truth.omega, truth.v_left, truth.v_right),
            f.odom, f.ground_truth))
        self.tf.sendTransform(convert.transform_from_pose(stamp, truth.pose, f.odom, f.ground_truth))
        self._path.add(truth.pose)
        if truth.stamp >= self._next_path:
            self._next_path = truth.stamp + self.PATH_PERIOD
            self.path_pub.publish(self._path.message(stamp, f.odom))
