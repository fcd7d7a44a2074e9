"""Does the gyro turn the way the wheels do? The IMU's yaw rate against the wheels', in base_link.

A gyro whose rate runs opposite to the wheels' (an IMU mount whose roll is wrong for the robot), a
mount whose z axis is not the robot's vertical, or a rate in the wrong units is fused by the
filters as if it were right, and the estimate ends metres off. ``GyroWheelCheck`` compares the two
over the robot's turns, in windows of ``window`` s: the heading each says the robot turned in a
window, the wheels' from the encoder angles (or a base odometry's yaw rate where there are no
encoder readings) over the nominal track width, the gyro's from its rate in base_link through the
mount the estimators use. Over the windows in which the wheels turned at least ``min_turn_rate``:

    correlation = sum(w g) / sqrt(sum(w^2) sum(g^2))      (through zero: -1 opposite, +1 alike)
    scale       = sum(w g) / sum(w^2)                      (gyro per wheel turn, least squares)

w and g being the wheels' and the gyro's turn in each window (rad), g less the gyro's bias: its
mean turn over the windows in which the wheels did not turn (below a tenth of min_turn_rate;
none such, no bias removed). Scrub makes the wheels claim
more turn than the robot made (scale a little below 1), a gyro's bias and scale error move it a
few per cent: the check looks for what no calibration explains. The replay and the estimator
nodes run it on the readings they take (``records.READING``), so its verdict is the same offline
and online; it does not change what is fused.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from diffbot.estimation import records
from diffbot.estimation.config import GyroCheckConfig, MountConfig
from diffbot.estimation.mount import ImuMount
from diffbot.kinematics import RobotGeometry

#: A verdict's names: not yet judged (too little turning), agreeing, and the three problems.
UNJUDGED, AGREES, OPPOSITE, UNRELATED, SCALE = 'unjudged', 'agrees', 'opposite', 'unrelated', 'scale'
PROBLEMS = (OPPOSITE, UNRELATED, SCALE)
KEPT = 4096        # readings ``keep`` holds before it adds them


@dataclass(frozen=True)
class GyroVerdict:
    """What the check found. turning: s of windows with the wheels turning; correlation and scale
    as in the module docstring (NaN before any turning); message: one sentence for a person."""
    verdict: str
    turning: float
    correlation: float
    scale: float
    message: str

    @property
    def problem(self) -> bool:
        return self.verdict in PROBLEMS

    def as_dict(self) -> dict:
        """For metrics.json and /diagnostics."""
        return {'verdict': self.verdict, 'turning_s': round(self.turning, 3),
                'correlation': None if math.isnan(self.correlation) else round(self.correlation, 4),
                'scale': None if math.isnan(self.scale) else round(self.scale, 4)}


def flipped_mount(mount: ImuMount) -> ImuMount:
    """The mount turned half a turn about the IMU's own x axis: the gyro's yaw rate of the other
    sign for an IMU whose z axis is near the vertical (roll pi <-> roll 0)."""
    yaw, pitch, roll = (mount.rotation * ImuMount(MountConfig(roll=math.pi)).rotation).as_euler('ZYX')
    return ImuMount(MountConfig(*(0.0 if abs(a) < 1e-9 else float(a) for a in (yaw, pitch, roll))))


def mount_text(mount: ImuMount) -> str:
    """The mount as the "YAW PITCH ROLL" text the replay's --imu-mount and the nodes' imu_mount take."""
    m = mount.config
    return ' '.join(f'{a:.4g}' for a in (m.yaw, m.pitch, m.roll))


class GyroWheelCheck:
    """The gyro's turns against the wheels' (module docstring), fed readings batch by batch.

    geometry: the wheels (nominal track width: no scrub multiplier). mount: the IMU mount the
    estimators use (``set_mount`` when it changes). fix: how the user sets a mount, with ``{mount}``
    for the "YAW PITCH ROLL" text, e.g. "--imu-mount '{mount}'".
    """

    def __init__(self, geometry: RobotGeometry, mount: ImuMount, config: GyroCheckConfig = GyroCheckConfig(),
                 fix: str = "imu_mount '{mount}'"):
        self.config = config
        self.fix = fix
        self._wheel_radius = geometry.wheel_diameter / 2.0
        self._track = geometry.track_width
        self._max_speed = geometry.max_wheel_speed
        self.set_mount(mount)
        self._wheels: Optional[tuple] = None        # last encoder reading: stamp, left, right
        self._last: dict = {}                       # reading kind -> stamp of its last reading (odometry, IMU)
        self._open = None                           # the window still filling: index, sums (1, 3), counts (1, 3)
        self._kept = None                           # readings kept for add_kept (records.READING), and how many
        self._kept_count = 0
        self.windows = 0                            # windows with the wheels turning
        self._sums = np.zeros(5)                    # sum w g, w^2, g^2, w, g over them
        self._still = np.zeros(2)                   # sum g and the count of windows without a turn

    def set_mount(self, mount: ImuMount) -> None:
        """The mount the estimators use from now on (base_link <- imu_link)."""
        self.mount = mount
        self._yaw_row = np.asarray(mount.R)[2].copy()

    def add(self, readings: np.ndarray) -> None:
        """Readings (records.READING, any kinds, any order within the batch) into the windows.
        Each turn between two readings of one sensor counts in the window of the later one; a
        gap above the config's max_gap, a wheel step faster than the geometry's max_wheel_speed
        (a glitch) and a value that is not finite count nothing."""
        kind = readings['kind']
        odometry, imu = readings[kind == records.ODOMETRY], readings[kind == records.IMU]
        parts = [self._wheel_turns(readings[kind == records.WHEELS]),
                 self._rate_turns(records.ODOMETRY, odometry, odometry['omega']),
                 self._rate_turns(records.IMU, imu, imu['rate'] @ self._yaw_row)]
        index = np.concatenate([p[0] for p in parts])
        if not index.size:
            return
        turn = np.full((index.size, 3), math.nan)       # columns: wheels, odometry, gyro
        start = 0
        for column, (idx, value) in enumerate(parts):
            turn[start:start + idx.size, column] = value
            start += idx.size
        self._close(index, turn)

    def keep(self, readings: np.ndarray) -> None:
        """Readings to add later, at ``add_kept``: for a caller that has them in many small
        batches (a node's passes), so that they are added a few thousand at a time."""
        if self._kept is None:
            self._kept = records.readings(KEPT)
        n = len(readings)
        if self._kept_count + n > KEPT:
            self.add_kept()
            if n > KEPT:
                return self.add(readings)
        self._kept[self._kept_count:self._kept_count + n] = readings
        self._kept_count += n

    def add_kept(self) -> None:
        """Add the readings kept so far (``keep``)."""
        if self._kept_count:
            self.add(self._kept[:self._kept_count])
            self._kept_count = 0

    def _wheel_turns(self, rows: np.ndarray):
        rows = rows[np.argsort(rows['stamp'], kind='stable')]
        t, left, right = rows['stamp'], rows['left'], rows['right']
        if self._wheels is not None:
            t, left, right = (np.concatenate([[a], b]) for a, b in zip(self._wheels, (t, left, right)))
        if t.size:
            self._wheels = (t[-1], left[-1], right[-1])
        d_left, d_right = np.diff(left), np.diff(right)
        dtheta = self._wheel_radius * (d_right - d_left) / self._track
        with np.errstate(invalid='ignore', divide='ignore'):       # a glitch, not motion: counts nothing
            fast = self._wheel_radius * np.maximum(np.abs(d_left), np.abs(d_right)) > self._max_speed * np.diff(t)
        dtheta[fast] = math.nan
        return self._windowed(t, dtheta)

    def _rate_turns(self, kind: int, rows: np.ndarray, rate: np.ndarray):
        """The turns of a sensor that gives a yaw rate (rad/s, one per row): each rate held until
        the next reading of its kind (the last one of the previous batch's included)."""
        order = np.argsort(rows['stamp'], kind='stable')
        t, rate = rows['stamp'][order], rate[order]
        last = self._last.get(kind)
        if last is not None:
            t, rate = np.concatenate([[last], t]), np.concatenate([[math.nan], rate])
        if t.size:
            self._last[kind] = t[-1]
        return self._windowed(t, rate[1:] * np.diff(t))

    def _windowed(self, t: np.ndarray, turn: np.ndarray):
        """(window index, turn) of the intervals between consecutive stamps ``t`` that are usable."""
        if t.size < 2:
            return np.zeros(0, np.int64), np.zeros(0)
        dt = np.diff(t)
        ok = np.isfinite(turn) & (dt > 0) & (dt <= self.config.max_gap)
        return np.floor(t[1:][ok] / self.config.window).astype(np.int64), turn[ok]

    def _close(self, index: np.ndarray, turn: np.ndarray) -> None:
        """Sum the turns by window, the open one's carried in; close every window before the newest."""
        counted = np.isfinite(turn).astype(float)
        turn = np.nan_to_num(turn)
        if self._open is not None:
            index = np.concatenate([[self._open[0]], index])
            turn = np.vstack([self._open[1], turn])
            counted = np.vstack([self._open[2], counted])
        windows, at = np.unique(index, return_inverse=True)
        sums = np.zeros((windows.size, 3))
        counts = np.zeros((windows.size, 3))
        np.add.at(sums, at, turn)
        np.add.at(counts, at, counted)
        self._open = (windows[-1], sums[-1:], counts[-1:])
        wheels = np.where(counts[:-1, 0] > 0, sums[:-1, 0], np.where(counts[:-1, 1] > 0, sums[:-1, 1], math.nan))
        gyro = np.where(counts[:-1, 2] > 0, sums[:-1, 2], math.nan)
        both = np.isfinite(wheels) & np.isfinite(gyro)
        least = self.config.min_turn_rate * self.config.window
        turning = both & (np.abs(wheels) >= least)
        still = both & (np.abs(wheels) < least / 10.0)
        w, g = wheels[turning], gyro[turning]
        self.windows += int(w.size)
        self._sums += (float(w @ g), float(w @ w), float(g @ g), float(w.sum()), float(g.sum()))
        self._still += (float(gyro[still].sum()), float(np.count_nonzero(still)))

    def verdict(self) -> GyroVerdict:
        """What the windows closed so far say (module docstring)."""
        c = self.config
        turning = self.windows * c.window
        bias = self._still[0] / self._still[1] if self._still[1] else 0.0     # rad per window
        wg, ww, gg, w, g = self._sums
        wg, gg = wg - bias * w, gg - 2.0 * bias * g + self.windows * bias * bias
        correlation = wg / math.sqrt(ww * gg) if ww > 0 and gg > 0 else math.nan
        scale = wg / ww if ww > 0 else math.nan
        over = f'over {turning:.0f} s of turning (correlation {correlation:.2f}'
        if turning < c.min_turning:
            return GyroVerdict(UNJUDGED, turning, correlation, scale,
                               f'not judged yet: {turning:.1f} s of turning of the {c.min_turning:g} s it needs')
        if abs(correlation) < c.min_correlation:
            return GyroVerdict(UNRELATED, turning, correlation, scale,
                               f"the gyro's yaw rate does not follow the wheels' {over}, scale "
                               f"{scale:.2f}): the IMU mount '{mount_text(self.mount)}' probably does not "
                               f"put the IMU's axes on the robot's (its yaw axis must be the robot's "
                               f"vertical); set it with {self.fix.format(mount='YAW PITCH ROLL')}")
        if not 1.0 / c.max_scale <= abs(scale) <= c.max_scale:
            return GyroVerdict(SCALE, turning, correlation, scale,
                               f"the gyro turns {scale:.2f} times as far as the wheels {over}): check the "
                               f"IMU's rate units (rad/s) and config/robot.yaml's wheel_diameter and "
                               f"track_width")
        if correlation < 0:
            fix = self.fix.format(mount=mount_text(flipped_mount(self.mount)))
            return GyroVerdict(OPPOSITE, turning, correlation, scale,
                               f"the gyro's yaw rate runs opposite to the wheels' {over}): the IMU mount's "
                               f"roll is probably wrong for this robot (the estimators use "
                               f"'{mount_text(self.mount)}'); try {fix}")
        return GyroVerdict(AGREES, turning, correlation, scale,
                           f"the gyro agrees with the wheels {over}, scale {scale:.2f})")
