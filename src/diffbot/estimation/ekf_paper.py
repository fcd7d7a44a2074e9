"""The paper's EKF, literally (section III, eqs 5-12), for comparison with diffbot's ``Ekf``.

Written as the paper states it and as its authors' code ran it: a fixed-period loop (10 Hz),
the state in the course robot's frame (heading measured from +y, forward = (-sin th, cos th)),
A of eq 8 used both to move the state and as its Jacobian (no theta derivatives), B of eq 9 adding
the commanded wheel speeds on top of the current ones, H_enc of eq 11, H_gyr of eq 12 (the rate
times dt over l), Q = 0.05 I, P0 = 0, R_enc = 0.0005 I, R_gyr = 0.00236^2, a matrix inverse per
update. Each step fuses the latest encoder speeds and gyro rate. The estimate is reported in
REP-103 (theta = th + pi/2) so it can be compared with the others. docs/math.md lists what is
wrong with each equation.
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from typing import Optional

import numpy as np

from diffbot.estimation.measurement import Measurement
from diffbot.kinematics import RobotGeometry, body_from_wheels, wheels_from_body
from diffbot.types import BodyTwist, Estimate, Pose2D

COURSE_FRAME_OFFSET = math.pi / 2  # REP-103 heading = course-frame heading + pi/2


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
        if m.stamp < self.t - 1.0:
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
        dt, l, th = c.period, self.l, self.x[2]
        A = np.array([[1, 0, 0, -0.5 * math.sin(th) * dt, -0.5 * math.sin(th) * dt],   # eq 8
                      [0, 1, 0, 0.5 * math.cos(th) * dt, 0.5 * math.cos(th) * dt],
                      [0, 0, 1, dt / l, -dt / l],
                      [0, 0, 0, 1, 0],
                      [0, 0, 0, 0, 1]])
        B = np.array([[0, 0], [0, 0], [0, 0], [1, 0], [0, 1]])                          # eq 9
        self.x = A @ self.x + B @ self.u                                                # eq 5
        self.P = A @ self.P @ A.T + c.process_noise * np.eye(5)
        if self._enc is not None:                                                       # eq 11
            H = np.array([[0, 0, 0, 1, 0], [0, 0, 0, 0, 1]], dtype=float)
            self._correct(H, self._enc, c.encoder_variance * np.eye(2))
        if self._gyro is not None:                                                      # eq 12
            g = dt / l if c.literal_eq12 else 1.0 / l
            H = np.array([[0, 0, 0, g, -g]])
            self._correct(H, np.array([self._gyro]), np.array([[c.gyro_variance]]))
        self.t += dt
        self._estimate = None

    def _correct(self, H, z, R) -> None:
        S = H @ self.P @ H.T + R
        K = self.P @ H.T @ np.linalg.inv(S)
        self.x = self.x + K @ (z - H @ self.x)
        self.P = (np.eye(5) - K @ H) @ self.P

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
