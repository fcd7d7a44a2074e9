"""An estimator's pipeline with its per-reading work compiled: what the estimator nodes run.

A ``Pipeline`` spends some twenty Python calls on each reading (the door, the wheel tracker, the
sensor models, the mount, the filter's time handling), tens of microseconds, several times the
filter's arithmetic. ``CompiledPipeline`` takes the same readings and gives the same estimates
and the same counts, computed by ekf_batch's kernel, the replay's, one call for each batch of
readings the stamp ordering releases (``feed``). The kernel's state (x, P and the door's and the
tracker's) stays between calls. The Pipeline it is made from is the reference:
test/test_compiled_pipeline.py holds the two to the same floats.

Given a ``PublishSlots`` as ``due`` (the nodes'), it holds readings back until one could give a
due estimate, then runs them all: an estimator node publishes 50 of the ~350 estimates a second,
and one call for all the readings between two publications costs less than one call per batch.
The estimates that are due are the same, made as soon as their reading comes (none of those
held could be due: the slots move only when they run); the counts, the latest estimate and a
change of mount take in the readings held first. A PublishSlots serves one pipeline.

It takes what ekf_batch takes (``supports``): the EKF fusing the encoders and the gyro, without
the IMU's absolute yaw, and dead reckoning, both without odometry. One difference from the Pipeline: a measurement
that is not finite (which the door's checks leave no way to, short of overflow) is counted as
its source's ``numeric`` rejection, where the Pipeline's Measurement raises.
"""
from __future__ import annotations

import math
from collections import Counter
from typing import Optional

import numpy as np

from diffbot.estimation import ekf_batch
from diffbot.estimation.ekf import estimate_from_state
from diffbot.estimation.ekf_paper import PaperEkf
from diffbot.estimation.imu_mount import ImuMount
from diffbot.estimation.pipeline import InputStats, Pipeline, PublishSlots
from diffbot.replay_order import COMMAND, IMU, WHEELS
from diffbot.types import NO_RATE_COVARIANCE, BodyTwist, Estimate, ImuRates, ImuSample, WheelAngles

_NO_MOUNTS = np.zeros((0, 3))
_WIDTH = 13                    # columns of the IMU's row, the widest
_PADDING = (0.0,) * (_WIDTH - 3)   # after a wheels' or a command's three columns
_MAX_HELD = 1000                # readings held back at most (stamps that never open a slot)
_DOOR_REASONS = ekf_batch.REASONS[:ekf_batch.ENCODERS_LATE]   # the Pipeline's own; then its filter's


def supports(pipeline: Pipeline) -> bool:
    """Whether a CompiledPipeline can stand in for ``pipeline``: the EKF or dead reckoning as
    ekf_batch takes them (the paper's filter, which the replay's kernel also takes, has no full
    rows and runs through its classes in the nodes)."""
    return ekf_batch.supports(pipeline) and not isinstance(getattr(pipeline.estimator, 'filter', None), PaperEkf)


def imu_row(reading) -> tuple:
    """An ImuRates or ImuSample as a row of the kernel's IMU table (bag_decode.TABLE_COLUMNS['imu'])."""
    if isinstance(reading, ImuRates):
        return (reading.stamp,) + tuple(reading.rate) + tuple(reading.cov)
    cov = NO_RATE_COVARIANCE if reading.angular_velocity_cov is None else tuple(np.ravel(reading.angular_velocity_cov).tolist())
    return (reading.stamp,) + tuple(np.ravel(reading.angular_velocity).tolist()) + cov


class CompiledPipeline:
    """A Pipeline (``supports``) whose readings go through the compiled kernel.

    feed([(kind, reading), ...]) with kind 'wheels' (WheelAngles), 'imu' (ImuRates or
    ImuSample) and 'cmd_vel' (BodyTwist) returns the estimates, as Pipeline.feed; so do
    wheels(), imu() and command() for one reading. ``mount`` may be replaced (an ImuMount, from
    TF); ``rejections`` and ``stats`` count as the Pipeline's do.
    """

    def __init__(self, pipeline: Pipeline):
        if not supports(pipeline):
            raise ValueError(f'the compiled pipeline takes the EKF fusing encoders and gyro alone, '
                             f'or dead reckoning, not {pipeline.name} as configured')
        self.name = pipeline.name
        setup = ekf_batch.setup(pipeline)
        self._setup = ekf_batch.pack(setup)
        self._dead_reckoning = setup.estimator == ekf_batch.DEAD_RECKONING
        self._turn_track_width = 0.0 if self._dead_reckoning else pipeline.estimator.filter.turn_track_width
        self._n = setup.x0.size
        self._x, self._P = setup.x0.copy(), setup.P0.copy()
        self._state = ekf_batch.initial_state(setup)
        self._counts = np.zeros(ekf_batch.N_COUNTS, np.int64)
        self._estimates = np.empty((_MAX_HELD, ekf_batch.estimate_width(setup, True)))   # the kernel's, a call's
        self._rows: list[tuple] = []                # the readings held (imu_row's columns)
        self._codes: list[int] = []                 # their kinds (replay_order's codes)
        self._held_due = None                       # the due of the readings held
        self.mount = pipeline.mount
        self._latest: Optional[Estimate] = None
        self._latest_row: Optional[np.ndarray] = None
        self._run_held()                    # loads the compiled kernel now, not at the first reading

    @property
    def mount(self) -> ImuMount:
        return self._mount

    @mount.setter
    def mount(self, mount: ImuMount) -> None:
        self._catch_up()                         # the readings so far, with the mount they came with
        self._mount = mount
        self._state[ekf_batch.Z_ROW_AT:ekf_batch.Z_ROW_AT + 3] = mount.z_row

    def feed(self, readings, due=None) -> list[Estimate]:
        """As Pipeline.feed; the Estimate objects (which cost more to make than the kernel's
        step) are made only of the estimates whose stamp ``due`` accepts (all without it). A
        PublishSlots ``due`` lets readings that cannot give a due estimate wait (the module's
        docstring)."""
        out = self._run_held() if self._rows and due is not self._held_due else []
        rows, codes = self._rows, self._codes
        start = len(rows)
        opens = not isinstance(due, PublishSlots) or start + len(readings) >= _MAX_HELD
        for kind, reading in readings:
            if kind == 'wheels':
                codes.append(WHEELS)
                rows.append((reading.stamp, reading.left, reading.right) + _PADDING)
            elif kind == 'imu':
                codes.append(IMU)
                rows.append(imu_row(reading))
            elif kind == 'cmd_vel':                 # gives no estimate
                codes.append(COMMAND)
                rows.append((reading.stamp, reading.v, reading.omega) + _PADDING)
                continue
            else:
                del rows[start:], codes[start:]
                raise ValueError(f'the compiled pipeline takes no {kind!r} readings')
            opens = opens or (math.isfinite(reading.stamp) and due.opens(reading.stamp))
        self._held_due = due
        return out + self._run_held() if opens else out

    def _catch_up(self) -> None:
        """Run the readings held, if any (none of their estimates is due: the module docstring)."""
        if self._rows:
            self._run_held()

    def _run_held(self) -> list[Estimate]:
        """Run the readings held through the kernel; the estimates their due accepts."""
        due = self._held_due
        # one table serves as the wheels', the IMU's and the commands' (the kernel reads each
        # kind's columns of its row)
        rows = np.array(self._rows, dtype=float).reshape(-1, _WIDTH)
        codes = np.array(self._codes, dtype=np.int64)
        self._rows, self._codes = [], []
        if codes.size > len(self._estimates):    # one feed of more than _MAX_HELD readings
            self._estimates = np.empty((codes.size, self._estimates.shape[1]))
        order = np.arange(codes.size)            # as given; reading i in row i
        estimates = self._estimates
        n, _ = ekf_batch._run(
            order, codes, order, rows, rows, rows, _NO_MOUNTS, *self._setup, self._x, self._P, self._state,
            self._counts, True, False, estimates)
        if not n:
            return []
        self._latest_row = estimates[n - 1].copy()      # the next call writes over the table
        self._latest = None
        stamps = estimates[:n, 0].tolist()
        if due is None:
            picked = range(n)
        elif isinstance(due, PublishSlots):
            picked = due.select(stamps)
        else:
            picked = [i for i, stamp in enumerate(stamps) if due(stamp)]
        return [self._estimate(estimates[i]) for i in picked]

    def _estimate(self, row: np.ndarray) -> Estimate:
        """The Estimate of a kernel's full row (t, x, P flattened; dead reckoning's twist)."""
        n = self._n
        k = 1 + n + n * n
        P = row[1 + n:k].reshape(n, n)
        if self._dead_reckoning:                 # DeadReckoning.estimate
            t, x, y, theta = row[:4].tolist()
            v, omega = row[k:k + 2].tolist()
            return Estimate(stamp=t, x=x, y=y, theta=theta, v=v, omega=omega, pose_cov=P.copy(),
                            twist_cov=row[k + 2:k + 6].reshape(2, 2).copy(), source=self.name)
        return estimate_from_state(float(row[0]), row[1:1 + n], P, self._turn_track_width, self.name)

    def wheels(self, angles: WheelAngles) -> Optional[Estimate]:
        return self._one('wheels', angles)

    def imu(self, sample: ImuRates | ImuSample) -> Optional[Estimate]:
        return self._one('imu', sample)

    def command(self, cmd: BodyTwist) -> None:
        self.feed([('cmd_vel', cmd)])

    def _one(self, kind: str, reading) -> Optional[Estimate]:
        out = self.feed([(kind, reading)])
        return out[-1] if out else None

    def latest(self) -> Optional[Estimate]:
        self._catch_up()
        if self._latest is None and self._latest_row is not None:
            self._latest = self._estimate(self._latest_row)
        return self._latest

    @property
    def rejections(self) -> Counter:
        """All rejections, by the Pipeline's keys: the door's and the filter's."""
        self._catch_up()
        return Counter(ekf_batch.rejections(self._counts))

    @property
    def stats(self) -> InputStats:
        """The readings let in and the door's rejections, as Pipeline.stats."""
        self._catch_up()
        accepted = dict(zip(ekf_batch.ACCEPTED, self._counts[ekf_batch.N_REASONS:].tolist()))
        door = {k: v for k, v in ekf_batch.rejections(self._counts).items() if k in _DOOR_REASONS}
        return InputStats(Counter({k: v for k, v in accepted.items() if v}), Counter(door))

