"""An estimator fed with readings: the facade over the compiled per-reading code.

A ``Pipeline`` holds one estimator's settings and state (records.SETTINGS, STATE) and feeds it
readings (records.READING arrays) through diffbot.estimation.step, optionally in stamp order
(diffbot.estimation.ordering): the ROS nodes, the offline replay and the closed-loop simulation
all run it. ``wheels``, ``imu``, ``odometry`` and ``command`` take one core reading
(diffbot.types) for callers that have them one at a time.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from diffbot.estimation import records, step
from diffbot.estimation.config import EstimationConfig, load_estimation_config, load_geometry
from diffbot.estimation.ekf import Ekf
from diffbot.estimation.measurement import Measurement
from diffbot.estimation.mount import ImuMount
from diffbot.estimation.ordering import Ordering
from diffbot.estimation.records import COMMAND, ESTIMATE, KINDS, ODOMETRY
from diffbot.estimation.settings import initial_state, settings
from diffbot.kinematics import RobotGeometry
from diffbot.types import BodyTwist, Estimate, ImuSample, Pose2D, WheelAngles

#: The sensors each estimator takes readings from: dead reckoning integrates the encoders alone
#: (it ignores every IMU reading), so a node or a simulation need not read the IMU for it.
SENSORS_USED = {'ekf': ('encoders', 'imu'), 'ekf_paper': ('encoders', 'imu'), 'dead_reckoning': ('encoders',),
                'gyro_odometry': ('encoders', 'imu')}


@dataclass
class InputStats:
    """Counts of what a pipeline let in and what its input checks rejected, by kind and reason."""
    accepted: Counter = field(default_factory=Counter)
    rejected: Counter = field(default_factory=Counter)


class Pipeline:
    """One estimator (``name``, of records.ESTIMATORS) and its state.

    geometry, config: config/robot.yaml's and config/estimation.yaml's by default. initial_pose:
    in odom. mount: the IMU's (an ImuMount), the configuration's by default. ordered: feed the
    readings in stamp order (with config.reorder_wait), as the nodes and the replay do.
    """

    def __init__(self, name: str, geometry: Optional[RobotGeometry] = None,
                 config: Optional[EstimationConfig] = None, initial_pose: Pose2D = Pose2D(0.0, 0.0, 0.0),
                 mount: Optional[ImuMount] = None, ordered: bool = False):
        self.name = name
        self.geometry = load_geometry() if geometry is None else geometry
        self.config = load_estimation_config() if config is None else config
        self.settings = settings(name, self.geometry, self.config, initial_pose)
        self._mount = ImuMount(self.config.imu_mount) if mount is None else mount
        self.state = initial_state(self.settings, self._mount)
        self.ordering = Ordering(self.config.reorder_wait) if ordered else None
        self._scratch = records.readings(1)
        self._latest: Optional[np.ndarray] = None     # the last ESTIMATE made
        self._out = np.zeros(64, ESTIMATE)
        self._load_compiled()

    def _load_compiled(self) -> None:
        """Load the compiled code (from numba's cache; compiled there first if it must be) now,
        not at the first reading: a node that took a second over its first readings would see
        its sensor streams' threads fall out of step."""
        none, nowhere = records.readings(0), np.zeros(0, np.int64)
        self.stamped_ahead(0.0, 0.0)
        if self.ordering is None:
            step.feed(self.settings, self.state.copy(), none, nowhere, 0, self._out)
        else:
            scratch = Ordering(self.config.reorder_wait)
            step.feed_ordered(self.settings, self.state.copy(), scratch.order, scratch.waiting, none, nowhere, 0,
                              self._out, self._scratch)
            step.flush(self.settings, self.state.copy(), scratch.order, scratch.waiting, self._out, self._scratch)

    # ------------------------------------------------------------------------------- feeding
    def feed(self, readings: np.ndarray, index: Optional[np.ndarray] = None) -> np.ndarray:
        """Run readings (a READING array) through the estimator, in arrival order: as they are,
        or those of ``index`` (positions in readings) in its order; the estimates they produced
        (an ESTIMATE array). A mount among them is applied at its place."""
        index = np.arange(readings.size) if index is None else index
        out = self._buffer(index.size)
        made, start = 0, 0
        while True:
            if self.ordering is None:
                n, stop = step.feed(self.settings, self.state, readings, index, start, out[made:])
            else:
                n, stop = step.feed_ordered(self.settings, self.state, self.ordering.order, self.ordering.waiting,
                                            readings, index, start, out[made:], self._scratch)
            made += n
            if stop == index.size:
                break
            self.mount = ImuMount.from_quaternion(readings[index[stop]]['orientation'])
            start = stop + 1
        return self._keep(out[:made])

    def flush(self) -> np.ndarray:
        """Run every reading the stamp order still holds (the end of a bag, a shutdown)."""
        if self.ordering is None:
            return np.zeros(0, ESTIMATE)
        out = self._buffer(len(self.ordering))
        n = step.flush(self.settings, self.state, self.ordering.order, self.ordering.waiting, out, self._scratch)
        return self._keep(out[:n])

    def restart_ordering(self) -> None:
        """Forget the readings the stamp order holds and order afresh (a clock that jumped back)."""
        if self.ordering is not None:
            self.ordering = Ordering(self.config.reorder_wait)

    def stamped_ahead(self, stamp: float, arrival: float) -> bool:
        """Whether a reading stamped ``stamp`` that arrived at ``arrival`` (s, ROS time) is one the
        pipeline rejects as from the future (step.from_future)."""
        return bool(step.stamped_ahead_of(self.settings, stamp, arrival))

    def _buffer(self, n: int) -> np.ndarray:
        """Room for the estimates of n readings (and of those the order holds)."""
        need = n + (len(self.ordering) if self.ordering is not None else 0)
        if need > self._out.size:
            self._out = np.zeros(max(need, 2 * self._out.size), ESTIMATE)
        return self._out

    def _keep(self, made: np.ndarray) -> np.ndarray:
        if made.size:
            self._latest = made[-1].copy()
        return made.copy()

    def wheels(self, angles: WheelAngles) -> Optional[Estimate]:
        return self._one(records.reading_of(angles))

    def imu(self, sample: ImuSample) -> Optional[Estimate]:
        return self._one(records.reading_of(sample))

    def odometry(self, twist: BodyTwist) -> Optional[Estimate]:
        return self._one(records.reading_of(twist, ODOMETRY))

    def command(self, cmd: BodyTwist) -> None:
        self.feed(records.reading_of(cmd, COMMAND))

    def _one(self, reading: np.ndarray) -> Optional[Estimate]:
        made = self.feed(reading)
        return records.estimate_of(made[-1], self.name) if made.size else None

    # ------------------------------------------------------------------------------- results
    def latest(self) -> Optional[Estimate]:
        """The last estimate made; None before the first."""
        return None if self._latest is None else records.estimate_of(self._latest, self.name)

    @property
    def mount(self) -> ImuMount:
        return self._mount

    @mount.setter
    def mount(self, mount: ImuMount) -> None:
        """A new IMU mount, for the readings from now on."""
        self._mount = mount
        self.state[0]['mount'] = mount.R

    @property
    def rejections(self) -> Counter:
        """Every rejection so far by 'source/reason': the input checks', the estimator's and the stamp
        order's drops ('order/out_of_order')."""
        counts = Counter(records.rejection_counts(self.state[0]['rejected']))
        if self.ordering is not None and self.ordering.dropped:
            counts['order/out_of_order'] = self.ordering.dropped
        return counts

    @property
    def stats(self) -> InputStats:
        """The readings let in by kind, and the input checks' rejections."""
        accepted = Counter({kind: int(n) for kind, n in zip(KINDS, self.state[0]['accepted'].tolist()) if n})
        checks = Counter({k: v for k, v in self.rejections.items() if k in records.INPUT_CHECK_KEYS})
        return InputStats(accepted, checks)

    @property
    def x(self) -> np.ndarray:
        """The estimator's state vector (a view)."""
        return self.state[0]['x'][:int(self.settings[0]['n'])]

    @property
    def P(self) -> np.ndarray:
        """Its covariance (a view)."""
        n = int(self.settings[0]['n'])
        return self.state[0]['P'][:n, :n]

    @property
    def gyro_bias(self) -> float:
        """The EKF's gyro bias estimate, rad/s (0 without the bias state)."""
        return float(self.x[5]) if self.settings[0]['estimator'] == records.EKF and self.x.size == 6 else 0.0

    @property
    def resets(self) -> int:
        return int(self.state[0]['resets'])


def make_pipeline(name: str, geometry: Optional[RobotGeometry] = None, config: Optional[EstimationConfig] = None,
                  initial_pose: Pose2D = Pose2D(0.0, 0.0, 0.0), mount: Optional[ImuMount] = None,
                  ordered: bool = False) -> Pipeline:
    """A pipeline for estimator ``name`` (one of ESTIMATORS), from config files by default."""
    return Pipeline(name, geometry, config, initial_pose, mount, ordered)





def compile_all() -> None:
    """Compile (or load from numba's cache) the compiled code pipelines run: readings of every
    kind fed in order and in stamp order, and a filter fed measurements (diffbot.estimation.ekf)."""
    values = [WheelAngles(1.0, 0.0, 0.0), ImuSample(1.001, np.zeros(3), np.eye(3), np.array([0.0, 0.0, 0.0, 1.0]),
                                                    np.eye(3)),
              BodyTwist(1.002, 0.1, 0.0, np.eye(2)), BodyTwist(1.003, 0.1, 0.0), WheelAngles(1.01, 0.001, 0.001)]
    readings = records.readings_of(values, [None, None, ODOMETRY, COMMAND, None])
    for ordered in (False, True):
        pipeline = Pipeline('ekf', ordered=ordered)
        pipeline.feed(readings)
        pipeline.flush()
    filt = Ekf()
    filt.set_command(BodyTwist(1.0, 0.1, 0.0))
    filt.predict(1.0)
    filt.update(Measurement(1.0, 'gyro', ('yaw_rate',), [0.0], [[1e-4]]))
    filt.transition(filt.x, 0.01)
    filt.estimate()
