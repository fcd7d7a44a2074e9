"""Health of sensors, clocks and estimators, as a level and a sentence a person can act on.

The core of diffbot's /diagnostics (the ROS layer turns a ``Health`` into a
diagnostic_msgs/DiagnosticStatus: diffbot.ros.diagnostics). Nothing here reads a clock: every
call takes the caller's time, in seconds of whatever clock the caller runs on (ROS time in the
nodes, so simulated time under use_sim_time).

- ``SensorMonitor``: one input stream (a sensor topic, the commands, the pose estimate). Fed
  with every reading as it is received, it knows the stream's rate over a window, the age of
  its newest reading, the delay from a reading's stamp to its arrival, the readings rejected
  (by reason), whether the sensor is frozen (the same values repeated while they should change),
  how many readings reached the sensor's range (clipped, saturated), a stream far above its
  rate (a flood), and which publishers send it (two at once: a rogue node, or a driver started
  twice; the one whose stamps lead its arrival most is named where readings from the future
  are rejected).
- ``ClockMonitor``: the ROS clock itself, which under use_sim_time comes from the simulated
  plant's /clock and stops with it.
- ``estimator_health``: what the sensors' health means for an estimator (degraded when one of
  its sensors is unusable, stopped when all are).

Levels are OK, WARN and ERROR, with the numbers of diagnostic_msgs/DiagnosticStatus. A plant or
driver node uses the same monitor for its own sensors: construct one ``SensorMonitor`` per
stream, call ``reading`` for every reading (and ``rejected`` for every reading it throws away),
and publish ``health(now)`` about once a second.
"""
from __future__ import annotations

import math
import threading
from collections import Counter, deque
from dataclasses import dataclass
from enum import IntEnum
from typing import Iterable, Mapping, Optional, Sequence

from diffbot.types import Estimate


class Level(IntEnum):
    """How bad it is; the values of diagnostic_msgs/DiagnosticStatus."""
    OK = 0
    WARN = 1
    ERROR = 2


@dataclass(frozen=True)
class Health:
    """One component's state: level, a sentence saying what is wrong and what to do, and the
    figures behind it as (key, value) string pairs (the DiagnosticStatus key/values)."""
    name: str
    level: Level
    message: str
    values: tuple[tuple[str, str], ...] = ()

    def value(self, key: str) -> Optional[str]:
        """The value under ``key``, or None."""
        return next((v for k, v in self.values if k == key), None)


def worst(levels: Iterable[Level]) -> Level:
    """The most severe of ``levels`` (OK for none)."""
    return max(levels, default=Level.OK)


#: Why ``SensorMonitor.reading`` says a reading should not be used.
FROZEN = 'frozen'
SATURATED = 'saturated'
#: The rejection reason of readings stamped ahead of their arrival (the estimation's 'future').
FUTURE = 'future'

FROZEN_HINT = ('(a real sensor\'s noise differs from one reading to the next): the sensor or its '
               'driver is stuck and its readings are not used until they change; restart its '
               'driver node or check its wiring')


def _check_non_negative(obj, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not value >= 0.0:        # NaN fails too; inf means "never"
            raise ValueError(f'{name} must be zero or positive (inf: never), got {value!r}')


@dataclass(frozen=True)
class SensorHealthConfig:
    """Thresholds of one input stream (a section of the ``diagnostics`` configuration).

    min_rate: Hz; fewer readings per second over the window is WARN (0: no minimum).
    window: s over which the rate, the rejections and the clipped readings are counted.
    stale_after: s since the newest reading arrived before the stream is late (WARN).
    silent_after: s since the newest reading arrived before the stream counts as gone (ERROR:
      the sensor, its node or the link is down); inf: never.
    frozen_after: s over which readings with exactly the same values, while they should change,
      mean a stuck sensor (ERROR; its readings are not to be used); inf: not checked.
    clip_level: the magnitude a reading's ranged values reach when the sensor's range clips them
      (just below the full scale, in the values' unit); inf: no range.
    max_rejected_fraction: share of the window's readings that may be rejected before WARN.
    max_rate: Hz; more readings per second over a full window is WARN (a flood: a node
      publishing far more than the sensor does, or a second publisher); inf: no maximum.
    """
    min_rate: float = 0.0
    window: float = 2.0
    stale_after: float = 0.25
    silent_after: float = 1.0
    frozen_after: float = math.inf
    clip_level: float = math.inf
    max_rejected_fraction: float = 0.05
    max_rate: float = math.inf

    def __post_init__(self):
        _check_non_negative(self, 'min_rate', 'stale_after', 'silent_after', 'frozen_after',
                            'clip_level', 'max_rejected_fraction', 'max_rate')
        if self.max_rate < self.min_rate:
            raise ValueError(f'max_rate must not be below min_rate, got {self.max_rate!r} < {self.min_rate!r}')
        if not (self.window > 0.0 and math.isfinite(self.window)):
            raise ValueError(f'window must be a positive number of seconds, got {self.window!r}')
        if self.silent_after < self.stale_after:
            raise ValueError('silent_after must not be shorter than stale_after')
        if not self.clip_level > 0.0:
            raise ValueError('clip_level must be positive (inf: no range)')


@dataclass(frozen=True)
class ClockOffsetConfig:
    """How far the robot's clock may be from this computer's (section ``clock_offset``; the
    measurement is diffbot.clock_offset's).

    window: s of arrival time over which the smallest delay from a reading's stamp to its
      arrival is taken (the offset plus the link's smallest latency): long enough that a busy
      link lets one reading through quickly (over an emulated busy WiFi every reading of some
      5 s windows was 0.1 s late, none of a 30 s one), short enough to follow a clock that is
      set back within it (one set forward shows at once).
    min_span: s of arrivals in the window before the offset is judged (a connection's first
      readings can all be late: over the emulated WiFi, those of the first half second by 0.1 s,
      TCP still starting); the controller waits that long for its estimates before it drives.
    warn_above, error_above: s; an offset of a larger magnitude is WARN, ERROR. At ERROR the
      controller holds the robot still: the default is half its pose_timeout (0.5 s), past which
      the stamps' error hides a stale estimate or eats most of the margin before one is stale.
    """
    window: float = 30.0
    min_span: float = 1.0
    warn_above: float = 0.05
    error_above: float = 0.25

    def __post_init__(self):
        if not (self.window > 0.0 and math.isfinite(self.window)):
            raise ValueError(f'window must be a positive number of seconds, got {self.window!r}')
        if not 0.0 <= self.min_span < self.window:
            raise ValueError(f'min_span must be at least 0 and shorter than the window, got '
                             f'{self.min_span!r}')
        if not 0.0 < self.warn_above <= self.error_above:
            raise ValueError(f'need 0 < warn_above <= error_above, got {self.warn_above!r} and '
                             f'{self.error_above!r}')


@dataclass(frozen=True)
class DiagnosticsConfig:
    """The ``diagnostics`` configuration: how often nodes report and each stream's thresholds.

    period: s of wall time between /diagnostics messages of a node (a change of level is
    published at once). clock_stall: s of wall time without the ROS clock advancing before it
    counts as stopped (under use_sim_time: the simulated plant or the link is gone).
    joint_states, imu, odometry, cmd_vel: the estimators' inputs. pose: the controller's input.
    clock_offset: the robot's clock against this computer's (ClockOffsetConfig).

    Defaults for the paper's robot: encoders at 100 Hz and the IMU at 250 Hz (the simulator's
    rates; the warnings start at a fifth of them and above twice them, a silence of 50 and
    125 readings is an error); an MPU6050 at +-500 deg/s clips at
    8.73 rad/s; a real IMU's readings differ in their noise from one sample to the next, so
    0.25 s of identical readings is a stuck driver or bus, while encoders legitimately repeat
    while the robot stands: they are checked only while a motion is commanded.
    """
    period: float = 1.0
    clock_stall: float = 2.0
    joint_states: SensorHealthConfig = SensorHealthConfig(min_rate=20.0, stale_after=0.1,
                                                          silent_after=0.5, frozen_after=0.5,
                                                          max_rate=200.0)
    imu: SensorHealthConfig = SensorHealthConfig(min_rate=50.0, stale_after=0.1, silent_after=0.5,
                                                 frozen_after=0.25, clip_level=8.7, max_rate=500.0)
    odometry: SensorHealthConfig = SensorHealthConfig(min_rate=5.0)
    cmd_vel: SensorHealthConfig = SensorHealthConfig(stale_after=math.inf, silent_after=math.inf)
    pose: SensorHealthConfig = SensorHealthConfig(min_rate=10.0, stale_after=0.2, silent_after=0.5)
    clock_offset: ClockOffsetConfig = ClockOffsetConfig()

    def __post_init__(self):
        if not (self.period > 0.0 and math.isfinite(self.period)):
            raise ValueError(f'period must be a positive number of seconds, got {self.period!r}')
        if not (self.clock_stall > 0.0):
            raise ValueError(f'clock_stall must be positive, got {self.clock_stall!r}')


def _reaches(values: Sequence[float], level: float) -> bool:
    """Whether any of ``values`` has a magnitude of ``level`` or more (NaN has none)."""
    return any(map(float(level).__le__, map(abs, values)))


class SensorMonitor:
    """The health of one input stream; see the module docstring. Thread-safe.

    name: the stream as people know it (a topic). check: what to look at when the stream is
    silent, as a clause ("is the plant running and the link to the robot up?"). frozen_hint:
    what frozen readings mean and what to do; frozen_level: how bad they are (ERROR: they are
    not used; WARN for encoders, whose readings may be right: both wheels blocked).
    """

    def __init__(self, name: str, config: SensorHealthConfig = SensorHealthConfig(), check: str = '',
                 frozen_hint: str = FROZEN_HINT, frozen_level: Level = Level.ERROR):
        self.name = name
        self.config = config
        self.check = check
        self.frozen_hint = frozen_hint
        self.frozen_level = frozen_level
        self.received = 0
        self.rejections: Counter = Counter()     # totals by reason
        self.saturated = 0                       # total clipped readings
        self.frozen = 0                          # total readings judged frozen
        self._lock = threading.Lock()
        self._since: Optional[float] = None      # first call: the stream is expected from then
        self._arrivals: deque = deque()          # receipt times within the window
        self._rejected: deque = deque()          # (time, count, reason) within the window
        self._clipped: deque = deque()           # times of clipped readings within the window
        self._last_arrival: Optional[float] = None
        self._last_delay = math.nan              # s, arrival - stamp of the newest reading
        self._values: Optional[tuple] = None
        self._same_since: Optional[float] = None  # arrival time the current values first came
        self._is_frozen = False
        #: publisher (its node name) -> [newest arrival, s; most its stamps led their arrival in
        #: the window, s; when that was]
        self._publishers: dict[str, list] = {}

    # ------------------------------------------------------------------ input
    def reading(self, now: float, stamp: Optional[float] = None, values: Sequence[float] = (),
                ranged: Sequence[float] = (), changing: bool = True, publisher: str = '') -> Optional[str]:
        """Count one reading received at ``now`` (s), measured at ``stamp`` (s, None if unknown).

        values: the reading's numbers, compared with the previous reading's to find a frozen
        sensor; only while ``changing`` (the readings should differ: e.g. encoders while a motion
        is commanded). ranged: the numbers the sensor's range applies to (clip_level).
        publisher: the node that sent it ('' unknown).
        Returns FROZEN or SATURATED when the reading should not be used, None otherwise.
        """
        verdict = None
        config = self.config
        with self._lock:
            if self._since is None or now < self._since:
                self._start(now)
            if self._last_arrival is not None and now - self._last_arrival > config.silent_after:
                self._since = now               # back after a silence: its rate counts from now
                self._arrivals.clear()
            self.received += 1
            self._arrivals.append(now)
            self._last_arrival = now
            self._last_delay = now - stamp if stamp is not None else math.nan
            if publisher:
                self._heard_from(publisher, now, -self._last_delay)
            values = tuple(values)
            if values and changing and values == self._values:
                if now - self._same_since >= config.frozen_after:
                    self._is_frozen = True
                    self.frozen += 1
                    verdict = FROZEN
            else:
                self._same_since = now
                self._is_frozen = False
            self._values = values
            if verdict is None and ranged and _reaches(ranged, config.clip_level):
                self.saturated += 1
                self._clipped.append(now)
                verdict = SATURATED
            self._trim(now)
        return verdict

    def _heard_from(self, publisher: str, now: float, lead: float) -> None:
        seen = self._publishers.get(publisher)
        if seen is None:
            self._publishers[publisher] = [now, lead, now]
            return
        seen[0] = now
        if not lead <= seen[1] or now - seen[2] > self.config.window:     # NaN: no stamp
            seen[1], seen[2] = lead, now

    def rejected(self, reason: str, now: float, count: int = 1) -> None:
        """Count ``count`` readings thrown away at ``now`` for ``reason`` (a short key)."""
        if count <= 0:
            return
        with self._lock:
            self._start(now)
            self.rejections[reason] += count
            self._rejected.append((now, count, reason))
            self._trim(now)

    def _start(self, now: float) -> None:
        if self._since is None or now < self._since:    # the first call, or a clock reset
            self._since = now
            self._arrivals.clear()
            self._rejected.clear()
            self._clipped.clear()
            if self._last_arrival is not None and now < self._last_arrival:
                self._last_arrival = None

    def _trim(self, now: float) -> None:
        start = now - self.config.window
        for queue in (self._arrivals, self._clipped):
            while queue and queue[0] < start:
                queue.popleft()
        while self._rejected and self._rejected[0][0] < start:
            self._rejected.popleft()

    # ------------------------------------------------------------------ output
    def _future_source(self, reasons: Counter, now: float) -> str:
        """Where readings stamped in the future were rejected: the publisher whose stamps led
        their arrival most in the window, as a clause; '' otherwise."""
        if not any(r.endswith(FUTURE) for r in reasons):
            return ''
        recent = [(seen[1], p) for p, seen in self._publishers.items()
                  if now - seen[2] <= self.config.window and math.isfinite(seen[1])]
        if not recent:
            return ''
        lead, publisher = max(recent)
        return f'; stamped in the future: {publisher} sent readings {lead:.1f} s ahead of this node\'s clock'

    def rate(self, now: float) -> float:
        """Readings per second over the window (or since the first call, if shorter)."""
        with self._lock:
            self._start(now)
            self._trim(now)
            return self._rate(now)

    def _rate(self, now: float) -> float:
        span = min(self.config.window, now - self._since)
        return len(self._arrivals) / span if span > 0.0 else 0.0

    def age(self, now: float) -> float:
        """s since the newest reading arrived (inf before the first)."""
        return math.inf if self._last_arrival is None else max(0.0, now - self._last_arrival)

    def health(self, now: float) -> Health:
        """The stream's level and sentence at ``now``."""
        with self._lock:
            self._start(now)
            self._trim(now)
            return self._health(now)

    def _health(self, now: float) -> Health:
        c, name = self.config, self.name
        age = self.age(now)
        rate = self._rate(now)
        watched = now - self._since
        check = f'; {self.check}' if self.check else ''
        problems: list[tuple[Level, str]] = []
        if self._last_arrival is None:
            if watched > c.silent_after:
                problems.append((Level.ERROR, f'no {name} reading received in {watched:.1f} s{check}'))
        elif age > c.silent_after:
            problems.append((Level.ERROR, f'no {name} reading for {age:.1f} s{check}'))
        elif age > c.stale_after:
            problems.append((Level.WARN, f'{name} is late: its newest reading arrived '
                                         f'{age:.2f} s ago{check}'))
        if self._is_frozen:
            problems.append((self.frozen_level, f'{name} has repeated exactly the same reading '
                                                f'for {now - self._same_since:.1f} s {self.frozen_hint}'))
        full_window = watched >= c.window
        if full_window and c.min_rate > 0.0 and self._last_arrival is not None \
                and age <= c.silent_after and rate < c.min_rate:
            problems.append((Level.WARN, f'{name} arrives at {rate:.1f} Hz, below the '
                                         f'{c.min_rate:g} Hz expected: its publisher or the link '
                                         f'is overloaded'))
        if full_window and rate > c.max_rate:
            problems.append((Level.WARN, f'{name} arrives at {rate:.0f} Hz, more than the '
                                         f'{c.max_rate:g} Hz expected: a flood (a node publishing '
                                         f'far more than the sensor does, or a second publisher); '
                                         f'check what publishes {name}'))
        publishers = sorted(p for p, seen in self._publishers.items() if now - seen[0] <= c.window)
        if len(publishers) > 1:
            problems.append((Level.WARN, f'{name} has {len(publishers)} publishers at once: '
                                         f'{", ".join(publishers)}; only one should publish it'))
        if self._clipped:
            problems.append((Level.WARN, f'{len(self._clipped)} {name} readings in the last '
                                         f'{c.window:g} s reached the sensor\'s range '
                                         f'(+-{c.clip_level:g}): they are clipped, the motion '
                                         f'was faster; configure a larger full scale'))
        rejected = sum(n for _, n, _ in self._rejected)
        seen = rejected + len(self._arrivals)
        reasons = Counter()
        for _, n, reason in self._rejected:
            reasons[reason] += n
        forged = any(r.endswith(FUTURE) for r in reasons)      # one is already a hostile publisher
        if rejected and (rejected > c.max_rejected_fraction * seen or forged):
            top = ', '.join(f'{r} {n}' for r, n in reasons.most_common(3))
            problems.append((Level.WARN, f'{rejected} of the last {seen} {name} readings were '
                                         f'rejected ({top}){self._future_source(reasons, now)}: '
                                         f'see this node\'s log for why, and check what publishes '
                                         f'{name}'))
        problems.sort(key=lambda p: -p[0])
        if problems:
            level = problems[0][0]
            message = '; '.join(p[1] for p in problems)
        else:
            level = Level.OK
            message = f'{name}: {rate:.0f} Hz, newest reading {1000.0 * age:.0f} ms old'
        values = [('rate_hz', f'{rate:.1f}'), ('age_s', _seconds(age)),
                  ('delay_s', _seconds(self._last_delay)), ('received', str(self.received)),
                  ('rejected', str(sum(self.rejections.values()))),
                  ('publishers', ' '.join(sorted(p for p, s in self._publishers.items()
                                                 if now - s[0] <= c.window)))]
        values += [(f'rejected/{k}', str(v)) for k, v in sorted(self.rejections.items())]
        values += [('frozen', str(self.frozen)), ('saturated', str(self.saturated)),
                   ('saturated_in_window', str(len(self._clipped)))]
        return Health(name, level, message, tuple(values))


def _seconds(t: float) -> str:
    return f'{t:.3f}' if math.isfinite(t) else 'inf' if t > 0 else 'nan'


class ClockMonitor:
    """Whether the ROS clock advances: fed (wall, ros) time pairs, both s. Not thread-safe."""

    def __init__(self, stall_after: float = 2.0, jump_back: float = 1.0):
        self.stall_after = stall_after
        self.jump_back = jump_back
        self.jumps_back = 0
        self._ros: Optional[float] = None
        self._advanced_at: Optional[float] = None    # wall time the ROS clock last moved
        self._last_jump: Optional[float] = None      # ROS time it jumped back by, s

    def tick(self, wall: float, ros: float) -> bool:
        """Take one observation; True when the ROS clock jumped back since the last one."""
        jumped = self._ros is not None and ros < self._ros - self.jump_back
        if jumped:
            self.jumps_back += 1
            self._last_jump = self._ros - ros
        if self._ros is None or ros != self._ros:
            self._advanced_at = wall
        self._ros = ros
        return jumped

    def stalled_for(self, wall: float) -> float:
        """s of wall time since the ROS clock last advanced (0 before the first tick)."""
        return 0.0 if self._advanced_at is None else max(0.0, wall - self._advanced_at)

    def is_stalled(self, wall: float) -> bool:
        return self.stalled_for(wall) > self.stall_after

    def health(self, wall: float, name: str = 'clock') -> Health:
        stalled = self.stalled_for(wall)
        values = (('ros_time', _seconds(self._ros if self._ros is not None else math.nan)),
                  ('stalled_s', f'{stalled:.1f}'), ('jumps_back', str(self.jumps_back)))
        if self._ros is None or self._ros <= 0.0:
            return Health(name, Level.WARN, 'no ROS time yet: under use_sim_time the simulated '
                                            'plant publishes /clock; start it', values)
        if stalled > self.stall_after:
            return Health(name, Level.ERROR, f'the ROS clock has not advanced for {stalled:.1f} s: '
                                             f'under use_sim_time it comes from /clock, which the '
                                             f'simulated plant publishes; is the plant running '
                                             f'and the link to it up?', values)
        if self._last_jump is not None:
            return Health(name, Level.OK, f'ROS time advancing (it jumped back by '
                                          f'{self._last_jump:.1f} s once: a new simulation run)',
                          values)
        return Health(name, Level.OK, 'ROS time advancing', values)


def estimator_health(name: str, inputs: Mapping[str, Health], estimate: Optional[Estimate],
                     extra: Sequence[tuple[str, str]] = ()) -> Health:
    """An estimator's health from that of the sensors it fuses.

    inputs: each fused sensor's Health by the sensor's name. A sensor at ERROR (silent, frozen)
    gives the estimator nothing: with some sensors left the estimator is degraded (WARN) and
    says what it goes on with; with none, it stands still (ERROR). estimate: the newest one,
    whose heading and position standard deviations are reported.
    """
    lost = [s for s, h in inputs.items() if h.level == Level.ERROR]
    poor = [s for s, h in inputs.items() if h.level == Level.WARN]
    kept = [s for s in inputs if s not in lost]
    values = list(extra)
    spread = ''
    if estimate is not None:
        heading_sd = math.sqrt(max(float(estimate.pose_cov[2, 2]), 0.0))
        position_sd = math.sqrt(max(float(estimate.pose_cov[0, 0] + estimate.pose_cov[1, 1]), 0.0))
        values += [('heading_std_rad', f'{heading_sd:.6g}'), ('position_std_m', f'{position_sd:.6g}'),
                   ('estimate_stamp', f'{estimate.stamp:.3f}')]
        spread = (f'; heading +-{math.degrees(heading_sd):.1f} deg, position '
                  f'+-{100.0 * position_sd:.1f} cm')
    if inputs and not kept:
        return Health(name, Level.ERROR, f'no usable sensor readings ({", ".join(lost)}): the '
                                         f'estimate is not updated; see the sensors\' status'
                                         f'{spread}', tuple(values))
    if lost:
        return Health(name, Level.WARN, f'degraded: {", ".join(lost)} not usable; going on with '
                                        f'{", ".join(kept)} and the commands, the uncertainty '
                                        f'grows{spread}', tuple(values))
    if poor:
        return Health(name, Level.WARN, f'fusing {", ".join(kept)}, but {", ".join(poor)} '
                                        f'degraded (see its status){spread}', tuple(values))
    return Health(name, Level.OK, f'fusing {", ".join(kept) or "nothing"}{spread}', tuple(values))
