"""From raw core readings to estimates: one door per sensor kind, then one estimator.

A ``Pipeline`` checks each reading (finite values, a stamp that moves forward, a clock that does
not jump back), turns wheel angles into wheel motions and IMU samples into base_link yaw readings
once, and hands them to its estimator. Rejections are counted by reason in ``rejected``. The ROS
nodes, the offline replay and the closed-loop simulation all use this same class.
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from diffbot import config as cfg
from diffbot.estimation.dead_reckoning import DeadReckoning, DeadReckoningConfig
from diffbot.estimation.ekf import Ekf, EkfConfig
from diffbot.estimation.ekf_paper import PaperEkf, PaperEkfConfig
from diffbot.estimation.imu_mount import ImuMount, MountConfig
from diffbot.estimation.sensors import SensorModels, SensorsConfig
from diffbot.kinematics import RobotGeometry, WheelMotionTracker
from diffbot.types import BodyTwist, Estimate, ImuSample, Pose2D, WheelAngles, WheelMotion, YawReading

ESTIMATORS = ('ekf', 'dead_reckoning', 'ekf_paper')

#: The sensors each estimator takes readings from: dead reckoning integrates the encoders alone
#: (its IMU door ignores every sample), so a node or a simulation need not read the IMU for it.
SENSORS_USED = {'ekf': ('encoders', 'imu'), 'ekf_paper': ('encoders', 'imu'), 'dead_reckoning': ('encoders',)}

#: Beyond these a reading is not physical for a small ground robot: rejected, not integrated.
MAX_SPEED = 20.0          # m/s, body or wheel
MAX_RATE = 50.0           # rad/s, body yaw rate (a 2000 deg/s gyro saturates at 35)


@dataclass(frozen=True)
class EstimationConfig:
    """Everything config/estimation.yaml holds, one section per part.

    reorder_wait: s of message time a reading waits for the other sensors' readings so that all
    are fed in stamp order (diffbot.estimation.ordering), online and in the replay alike (the
    replay first undoes the recorder's interleaving of the topics: replay.TopicInterleave); a
    sensor silent for longer is not waited for.
    """
    reorder_wait: float = 0.1
    ekf: EkfConfig = EkfConfig()
    ekf_paper: PaperEkfConfig = PaperEkfConfig()
    dead_reckoning: DeadReckoningConfig = DeadReckoningConfig()
    sensors: SensorsConfig = SensorsConfig()
    imu_mount: MountConfig = MountConfig(roll=math.pi)


def load_estimation_config(path=None) -> EstimationConfig:
    """config/estimation.yaml (or ``path``) as an EstimationConfig."""
    path = cfg.CONFIG_DIR / 'estimation.yaml' if path is None else path
    return cfg.from_mapping(EstimationConfig, cfg.load_yaml(path))


def load_geometry(path=None) -> RobotGeometry:
    """config/robot.yaml (or ``path``) as a RobotGeometry."""
    path = cfg.CONFIG_DIR / 'robot.yaml' if path is None else path
    return cfg.from_mapping(RobotGeometry, cfg.load_yaml(path))


class FilterFusion:
    """Gives a measurement-door filter (Ekf, PaperEkf) the per-sensor interface of an estimator."""

    def __init__(self, filt, sensors: SensorModels):
        self.filter = filt
        self.sensors = sensors
        self.name = filt.name

    def _fuse(self, measurement) -> Optional[Estimate]:
        if measurement is None:
            return None
        return self.filter.estimate() if self.filter.update(measurement) else None

    def on_wheel_motion(self, m: WheelMotion) -> Optional[Estimate]:
        return self._fuse(self.sensors.encoders(m))

    def on_yaw(self, r: YawReading) -> Optional[Estimate]:
        rate = self._fuse(self.sensors.gyro(r))
        absolute = self._fuse(self.sensors.imu_orientation(r))
        return absolute or rate

    def on_odometry(self, t: BodyTwist) -> Optional[Estimate]:
        return self._fuse(self.sensors.odometry(t))

    def on_command(self, cmd: BodyTwist) -> None:
        self.filter.set_command(cmd)

    def reset(self, t=None) -> None:
        self.filter.reset(t)

    @property
    def rejected(self) -> Counter:
        return self.filter.rejected

    def estimate(self) -> Estimate:
        return self.filter.estimate()


@dataclass
class InputStats:
    """Counts of what a pipeline took and rejected, by sensor and reason."""
    accepted: Counter = field(default_factory=Counter)
    rejected: Counter = field(default_factory=Counter)


class Pipeline:
    """One estimator fed through one door per sensor kind.

    wheels(WheelAngles), imu(ImuSample), odometry(BodyTwist) return the estimate the reading
    produced (None when it produced none); command(BodyTwist) sets the input.
    """

    def __init__(self, estimator, geometry: RobotGeometry, mount: ImuMount, clock_jump_back: float = 1.0):
        self.estimator = estimator
        self.name = estimator.name
        self.geometry = geometry
        self.mount = mount
        self.clock_jump_back = clock_jump_back
        self.tracker = WheelMotionTracker(geometry)
        self.stats = InputStats()
        self._latest: Optional[Estimate] = None
        self._last_stamp: Optional[float] = None

    def _admit(self, kind: str, stamp: float, values: Sequence[float], bound: float = math.inf) -> bool:
        """Reject unstamped, non-finite or unphysical (beyond ``bound``) readings; reset
        everything when the clock jumps back. values: the reading's numbers, as floats."""
        if not (math.isfinite(stamp) and stamp > 0.0):
            self.stats.rejected[f'{kind}/stamp'] += 1
            return False
        if not all(map(math.isfinite, values)):
            self.stats.rejected[f'{kind}/non_finite'] += 1
            return False
        if max(map(abs, values)) > bound:
            self.stats.rejected[f'{kind}/out_of_range'] += 1
            return False
        if self._last_stamp is not None and stamp < self._last_stamp - self.clock_jump_back:
            self.stats.rejected['clock/jumped_back'] += 1
            self.estimator.reset(None)
            self.tracker.reset()
            self._last_stamp = None
        self._last_stamp = stamp if self._last_stamp is None else max(self._last_stamp, stamp)
        self.stats.accepted[kind] += 1
        return True

    def _keep(self, estimate: Optional[Estimate]) -> Optional[Estimate]:
        if estimate is not None:
            self._latest = estimate
        return estimate

    def wheels(self, angles: WheelAngles) -> Optional[Estimate]:
        if not self._admit('wheels', angles.stamp, (angles.left, angles.right)):
            return None
        before = self.tracker.rejections
        motion = self.tracker.update(angles)
        if self.tracker.rejections > before:
            self.stats.rejected['wheels/jump_or_stamp'] += 1
        return self._keep(self.estimator.on_wheel_motion(motion)) if motion else None

    def imu(self, sample: ImuSample) -> Optional[Estimate]:
        if not self._admit('imu', sample.stamp, np.ravel(sample.angular_velocity).tolist(), MAX_RATE):
            return None
        return self._keep(self.estimator.on_yaw(self.mount.to_base(sample)))

    def yaw(self, reading: YawReading) -> Optional[Estimate]:
        """A yaw reading already in base_link (the IMU sample's mount already applied)."""
        if not self._admit('imu', reading.stamp, (reading.yaw_rate,), MAX_RATE):
            return None
        return self._keep(self.estimator.on_yaw(reading))

    def odometry(self, twist: BodyTwist) -> Optional[Estimate]:
        if not self._admit('odometry', twist.stamp, (twist.v / MAX_SPEED, twist.omega / MAX_RATE), 1.0):
            return None
        return self._keep(self.estimator.on_odometry(twist))

    def command(self, cmd: BodyTwist) -> None:
        if not (math.isfinite(cmd.v) and math.isfinite(cmd.omega)):
            self.stats.rejected['command/non_finite'] += 1
        elif abs(cmd.v) > MAX_SPEED or abs(cmd.omega) > MAX_RATE:
            self.stats.rejected['command/out_of_range'] += 1
        else:
            self.estimator.on_command(cmd)

    def feed(self, readings, due=None) -> list[Estimate]:
        """Feed (kind, reading) pairs in their order, kind 'wheels', 'imu', 'odometry' or
        'cmd_vel' (a command); the estimates they produced, those whose stamp ``due`` accepts
        when it is given (it is asked of each in order)."""
        out = []
        for kind, reading in readings:
            if kind == 'cmd_vel':
                self.command(reading)
                continue
            estimate = getattr(self, kind)(reading)      # wheels, imu or odometry
            if estimate is not None and (due is None or due(estimate.stamp)):
                out.append(estimate)
        return out

    def latest(self) -> Optional[Estimate]:
        return self._latest

    @property
    def rejections(self) -> Counter:
        """All rejections: the door's and the estimator's own (gating, late stamps)."""
        return self.stats.rejected + self.estimator.rejected


class PublishSlots:
    """A ``due`` for ``feed``: the first estimate of each 1 / ``rate`` s slot of message time
    is due (every estimate with a rate of 0). Called with each estimate's stamp (s) in order, it
    says whether that one is due and takes its slot; ``select(stamps)`` does so for several in
    order; ``opens(stamp)`` says whether an estimate of that stamp would be, taking nothing. A
    stamp more than a second's slots behind the last one taken (a clock that jumped back)
    starts the slots over."""

    def __init__(self, rate: float):
        self.rate = rate
        self.last: Optional[int] = None          # the slot taken last

    def reset(self) -> None:
        self.last = None

    def opens(self, stamp: float) -> bool:
        return self.rate <= 0.0 or _opens(math.floor(stamp * self.rate), self.last, self.rate)

    def __call__(self, stamp: float) -> bool:
        return bool(self.select((stamp,)))

    def select(self, stamps) -> list[int]:
        """The positions in ``stamps`` (s, in order) of the estimates that are due."""
        rate, last = self.rate, self.last
        if rate <= 0.0:
            return list(range(len(stamps)))
        due = []
        for i, stamp in enumerate(stamps):
            slot = math.floor(stamp * rate)
            if _opens(slot, last, rate):
                last = slot
                due.append(i)
        self.last = last
        return due


def _opens(slot: int, last: Optional[int], rate: float) -> bool:
    """Whether ``slot`` opens after ``last`` was taken (PublishSlots)."""
    return last is None or slot > last or slot < last - rate


def make_pipeline(name: str, geometry: Optional[RobotGeometry] = None,
                  config: Optional[EstimationConfig] = None,
                  initial_pose: Pose2D = Pose2D(0.0, 0.0, 0.0),
                  mount: Optional[ImuMount] = None) -> Pipeline:
    """A pipeline for estimator ``name`` (one of ESTIMATORS), from config files by default."""
    geometry = load_geometry() if geometry is None else geometry
    config = load_estimation_config() if config is None else config
    mount = ImuMount(config.imu_mount) if mount is None else mount
    sensors = SensorModels(geometry, config.sensors, geometry.track_width * config.ekf.track_width_multiplier)
    if name == 'ekf':
        estimator = FilterFusion(Ekf(geometry, config.ekf, initial_pose), sensors)
    elif name == 'ekf_paper':
        estimator = FilterFusion(PaperEkf(geometry, config.ekf_paper, initial_pose), sensors)
    elif name == 'dead_reckoning':
        estimator = DeadReckoning(geometry, config.dead_reckoning, initial_pose)
    else:
        raise ValueError(f'unknown estimator {name!r} (known: {", ".join(ESTIMATORS)})')
    return Pipeline(estimator, geometry, mount, config.ekf.clock_jump_back)
