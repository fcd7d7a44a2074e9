"""The paper's EKF, literally (section III, eqs 5-12), for comparison with diffbot's ``Ekf``.

Written as the paper states it and as its authors' code ran it: a fixed-period loop (10 Hz),
the state in the course robot's frame (heading measured from +y, forward = (-sin th, cos th)),
A of eq 8 used both to move the state and as its Jacobian (no theta derivatives), B of eq 9 adding
the commanded wheel speeds on top of the current ones, H_enc of eq 11, H_gyr of eq 12 (the rate
times dt over l), Q = 0.05 I, P0 = 0, R_enc = 0.0005 I, R_gyr = 0.00236^2, a matrix inverse per
update. Each step fuses the latest encoder speeds and gyro rate. The estimate is reported in
REP-103 (theta = th + pi/2) so it can be compared with the others. docs/math.md lists what is
wrong with each equation.

The step (``paper_step``) is the paper's numpy expressions compiled by numba, shared by the
class and the replay's kernel (estimation.ekf_batch), so that the two give the same floats
(numba's and numpy's matrix products round differently).
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from typing import Optional

import numpy as np
from diffbot.jit import njit

from diffbot.estimation.measurement import Measurement
from diffbot.kinematics import RobotGeometry, body_from_wheels, wheels_from_body
from diffbot.types import BodyTwist, Estimate, Pose2D

COURSE_FRAME_OFFSET = math.pi / 2  # REP-103 heading = course-frame heading + pi/2
CLOCK_JUMP_BACK = 1.0              # s: a reading this much older than the filter's time restarts it


@dataclass(frozen=True)
class PaperEkfConfig:
    """config/estimation.yaml, section ``ekf_paper``; defaults are the authors' values.

    period: s, the fixed loop period (its dt). l: m, the l of eqs 8 and 12; 0 means the track
    width, as the original code used (eq 4 calls the half track l). process_noise: Q's diagonal.
    encoder_variance, gyro_variance: R's diagonals. literal_eq12: True fuses eq 12 as printed
    (dt/l); False uses the original code's 1/l.
    """
    period: float = 0.1
    l: float = 0.0
    process_noise: float = 0.05
    encoder_variance: float = 0.0005
    gyro_variance: float = 0.00236 ** 2
    literal_eq12: bool = True


class PaperEkf:
    """The paper's filter behind the same measurement door as ``Ekf``."""

    name = 'ekf_paper'

    def __init__(self, geometry: RobotGeometry = RobotGeometry(), config: PaperEkfConfig = PaperEkfConfig(),
                 initial_pose: Pose2D = Pose2D(0.0, 0.0, 0.0)):
        self.geometry = geometry
        self.config = config
        self.initial_pose = initial_pose
        self.l = config.l or geometry.track_width
        self.rejected: Counter = Counter()
        self.resets = 0
        self.reset()

    def reset(self, t: Optional[float] = None) -> None:
        p = self.initial_pose
        self.x = np.array([p.x, p.y, p.theta - COURSE_FRAME_OFFSET, 0.0, 0.0])   # eq 6
        self.P = np.zeros((5, 5))
        self.t = t
        self.u = np.zeros(2)
        self._enc: Optional[np.ndarray] = None
        self._gyro: Optional[float] = None
        self._estimate: Optional[Estimate] = None    # of the present x, P, t (made when asked)

    def set_command(self, cmd: BodyTwist) -> None:
        """u of eq 7: commanded (v_r, v_l)."""
        if math.isfinite(cmd.v) and math.isfinite(cmd.omega):
            self.u = np.array(wheels_from_body(cmd.v, cmd.omega, self.geometry.track_width))

    def update(self, m: Measurement) -> bool:
        """Keep the latest encoder speeds and gyro rate; run every fixed-period step that is due."""
        if self.t is None:
            self.t = m.stamp
            self._estimate = None
        if m.stamp < self.t - CLOCK_JUMP_BACK:
            self.resets += 1
            self.reset(m.stamp)
        values = dict(zip(m.quantities, m.z))
        if 'v_right' in values and 'v_left' in values:
            self._enc = np.array([values['v_right'], values['v_left']])
        elif 'v' in values and 'omega' in values and m.source == 'encoders':   # the same pair, mixed
            self._enc = np.array(wheels_from_body(values['v'], values['omega'], self.geometry.track_width))
        elif 'yaw_rate' in values:
            self._gyro = float(values['yaw_rate'])
        else:
            self.rejected[f'{m.source}/unsupported'] += 1   # the paper fuses encoders and gyro only
            return False
        while m.stamp >= self.t + self.config.period:
            self._step()
        return True

    def _step(self) -> None:
        c = self.config
        none = np.zeros(0)
        paper_step(self.x, self.P, self.u, none if self._enc is None else self._enc,
                   none if self._gyro is None else np.array([self._gyro]), c.period, self.l, c.process_noise,
                   c.encoder_variance, c.gyro_variance, gyro_gain(c, self.l))
        self.t += c.period
        self._estimate = None

    def estimate(self) -> Estimate:
        """The estimate of the present state; between the fixed-period steps, the same one
        (most readings only store their values: the state moves at the steps)."""
        if self._estimate is None:
            x = self.x
            v, omega = body_from_wheels(x[3], x[4], self.geometry.track_width)
            self._estimate = Estimate(
                stamp=self.t if self.t is not None else 0.0, x=float(x[0]), y=float(x[1]),
                theta=float(x[2] + COURSE_FRAME_OFFSET), v=float(v), omega=float(omega),
                pose_cov=self.P[:3, :3].copy(), source=self.name)
        return self._estimate


def gyro_gain(config: PaperEkfConfig, l: float) -> float:
    """H_gyr's gain on the wheel speeds: dt/l (s/m) as eq 12 prints it, 1/l (1/m) as the original code ran."""
    return config.period / l if config.literal_eq12 else 1.0 / l


@njit
def paper_step(x, P, u, encoders, gyro, dt, l, process_noise, encoder_variance, gyro_variance, gain):
    """One fixed-period step in place: predict (eqs 5, 8, 9), then fuse the encoders (eq 11) and
    the gyro (eq 12) where given. x (5,): x, y (m), th (rad, course frame), v_r, v_l (m/s); P
    (5, 5); u (2,): commanded v_r, v_l (m/s); encoders: () or measured (v_r, v_l) m/s; gyro: ()
    or (yaw rate,) rad/s; dt s; l m; the variances SI; gain: H_gyr's (gyro_gain)."""
    th = x[2]
    A = np.array([[1.0, 0.0, 0.0, -0.5 * math.sin(th) * dt, -0.5 * math.sin(th) * dt],   # eq 8
                  [0.0, 1.0, 0.0, 0.5 * math.cos(th) * dt, 0.5 * math.cos(th) * dt],
                  [0.0, 0.0, 1.0, dt / l, -dt / l],
                  [0.0, 0.0, 0.0, 1.0, 0.0],
                  [0.0, 0.0, 0.0, 0.0, 1.0]])
    B = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])       # eq 9
    x[:] = A @ x + B @ u                                                              # eq 5
    P[:, :] = A @ P @ A.T + process_noise * np.eye(5)
    if encoders.size:                                                                 # eq 11
        H = np.array([[0.0, 0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 0.0, 1.0]])
        _correct(x, P, H, encoders, encoder_variance * np.eye(2))
    if gyro.size:                                                                     # eq 12
        H = np.array([[0.0, 0.0, 0.0, gain, -gain]])
        _correct(x, P, H, gyro, np.array([[gyro_variance]]))


@njit
def _correct(x, P, H, z, R):
    """The Kalman update with the gain through a matrix inverse, as the original code did it."""
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    x[:] = x + K @ (z - H @ x)
    P[:, :] = (np.eye(5) - K @ H) @ P


def compile_all() -> None:
    """Compile (or load from numba's cache) the step as the class calls it (scripts/setup.sh)."""
    f = PaperEkf()
    f.t, f._enc, f._gyro = 0.0, np.zeros(2), 0.0
    f._step()
