"""Dead reckoning: wheel motions (or another base's twist) integrated along exact arcs.

Its covariance grows with distance travelled: each wheel's ground distance has a variance
proportional to the distance it rolled (the usual odometry error model, e.g. Siegwart et al.,
section 5.2.4), propagated through the arc's Jacobians. No other sensor is used.
"""
from __future__ import annotations

import functools
from collections import Counter
from dataclasses import dataclass
from typing import Optional

import numpy as np
from diffbot.jit import njit

from diffbot.estimation.ekf_math import mat
from diffbot.kinematics import RobotGeometry, arc_step, arc_step_jacobians, matrix, wheel_to_arc_matrix
from diffbot.types import BodyTwist, Estimate, Pose2D, WheelMotion, YawReading


@dataclass(frozen=True)
class DeadReckoningConfig:
    """config/estimation.yaml, section ``dead_reckoning``.

    left_variance_per_metre, right_variance_per_metre: m^2 of ground-distance variance per metre
    that wheel rolls (1e-4: 1 cm standard deviation after 1 m).
    twist_variance: (v, omega) variances per second, (m/s)^2 s and (rad/s)^2 s, used when a
    base's odometry twist is integrated instead of wheel motions.
    max_twist_gap: s, an odometry gap longer than this is not integrated across.
    track_width_multiplier: effective over geometric track width for turns (as the EKF's); 1, the
      paper's dead reckoning, takes the wheels' claim at its word.
    """
    left_variance_per_metre: float = 1e-4
    right_variance_per_metre: float = 1e-4
    twist_variance: tuple = (1e-4, 1e-4)
    max_twist_gap: float = 1.0
    track_width_multiplier: float = 1.0

    def __post_init__(self):
        if self.left_variance_per_metre < 0 or self.right_variance_per_metre < 0:
            raise ValueError('wheel variances per metre must not be negative')


@njit
def wheel_arc(d_right, d_left, M, right_variance_per_metre, left_variance_per_metre):
    """(ds, dtheta) = M (d_r, d_l) of one wheel motion (m, m) and its covariance M W M^T, where W
    holds each wheel's ground-distance variance: its variance per metre times the distance rolled."""
    ds = M[0, 0] * d_right + M[0, 1] * d_left
    dtheta = M[1, 0] * d_right + M[1, 1] * d_left
    wheel_var = matrix(2, 2, (right_variance_per_metre * abs(d_right), 0.0,
                              0.0, left_variance_per_metre * abs(d_left)))
    return ds, dtheta, mat(mat(M, wheel_var), M.T)


@njit
def move(pose, P, ds, dtheta, Q_arc):
    """pose (x, y, theta) <- arc_step, P <- F P F^T + G Q_arc G^T, in place; Q_arc is the
    covariance of (ds, dtheta)."""
    F, G = arc_step_jacobians(pose[2], ds, dtheta)
    pose[0], pose[1], pose[2] = arc_step(pose[0], pose[1], pose[2], ds, dtheta)
    P_new = mat(mat(F, P), F.T) + mat(mat(G, Q_arc), G.T)
    P[:, :] = 0.5 * (P_new + P_new.T)


@functools.lru_cache(maxsize=None)
def compile_all() -> None:
    """Compile (or load from numba's cache) the kernels, once per process: ``DeadReckoning``
    calls it when it is made, so that a node's first reading does not wait for it."""
    M = wheel_to_arc_matrix(0.15)
    ds, dtheta, Q_arc = wheel_arc(0.01, 0.012, M, 1e-4, 1e-4)
    move(np.zeros(3), np.zeros((3, 3)), ds, dtheta, Q_arc)


class DeadReckoning:
    """Integrates wheel motions into a pose in odom, with a covariance that grows with distance."""

    name = 'dead_reckoning'

    def __init__(self, geometry: RobotGeometry = RobotGeometry(),
                 config: DeadReckoningConfig = DeadReckoningConfig(),
                 initial_pose: Pose2D = Pose2D(0.0, 0.0, 0.0)):
        self.geometry = geometry
        self.config = config
        self.initial_pose = initial_pose
        self.arc_matrix = wheel_to_arc_matrix(   # (ds, dtheta) from (d_r, d_l)
            geometry.track_width * config.track_width_multiplier)
        self.rejected: Counter = Counter()
        self.resets = 0
        self.reset()
        compile_all()

    def reset(self, t: Optional[float] = None) -> None:
        p = self.initial_pose
        self.pose = np.array([p.x, p.y, p.theta], dtype=float)
        self.P = np.zeros((3, 3))
        self.t = t
        self.v = 0.0
        self.omega = 0.0
        self.twist_cov = np.zeros((2, 2))
        self._last_twist: Optional[BodyTwist] = None

    def on_wheel_motion(self, m: WheelMotion) -> Estimate:
        """Advance by one wheel motion (m in metres over m.dt seconds)."""
        if self.t is None:
            self.t = m.stamp - m.dt
        c = self.config
        ds, dth, Q_arc = wheel_arc(m.d_right, m.d_left, self.arc_matrix, c.right_variance_per_metre,
                                   c.left_variance_per_metre)
        move(self.pose, self.P, ds, dth, Q_arc)
        self.t = m.stamp
        self.v, self.omega = ds / m.dt, dth / m.dt
        self.twist_cov = Q_arc / (m.dt * m.dt)
        return self.estimate()

    def on_odometry(self, twist: BodyTwist) -> Optional[Estimate]:
        """Integrate another base's twist (v, omega) from its previous message to this one."""
        prev, self._last_twist = self._last_twist, twist
        if prev is None:
            self.t = twist.stamp if self.t is None else self.t
            return None
        dt = twist.stamp - prev.stamp
        if not 0.0 < dt <= self.config.max_twist_gap:
            self.rejected['odometry/gap' if dt > 0 else 'odometry/stamp'] += 1
            return None
        qv, qw = self.config.twist_variance
        move(self.pose, self.P, prev.v * dt, prev.omega * dt, np.diag([qv * dt, qw * dt]))
        self.t = twist.stamp
        self.v, self.omega = twist.v, twist.omega
        return self.estimate()

    def on_yaw(self, reading: YawReading) -> None:
        """Dead reckoning uses no IMU."""
        return None

    def on_command(self, cmd: BodyTwist) -> None:
        """Dead reckoning uses no commands."""
        return None

    def estimate(self) -> Estimate:
        return Estimate(stamp=self.t if self.t is not None else 0.0, x=float(self.pose[0]),
                        y=float(self.pose[1]), theta=float(self.pose[2]), v=float(self.v),
                        omega=float(self.omega), pose_cov=self.P.copy(),
                        twist_cov=self.twist_cov.copy(), source=self.name)
