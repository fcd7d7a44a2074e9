"""LQR on the tracking-error dynamics linearised about the reference (the paper's LQR, corrected).

Error of the robot against a reference point moving along the path at speed v_r with turn rate
omega_r = v_r kappa, in the reference's path frame (e_s along, e_y left, e_theta heading):

    de_s/dt     = v cos(e_theta) - v_r + omega_r e_y
    de_y/dt     = v sin(e_theta) - omega_r e_s
    de_theta/dt = omega - omega_r

Linearised about e = 0, with the inputs' deviations du = (v - v_r, omega - omega_r):

    de/dt = A(v_r, kappa) e + B du,  A = [[0, w, 0], [-w, 0, v_r], [0, 0, 0]] (w = v_r kappa),
                                     B = [[1, 0], [0, 0], [0, 1]].

[B, AB] has rank 3 whenever v_r != 0 (the lateral error is reached through the heading, via
v_r), unlike the paper's model. A and B are discretised exactly (zero-order hold over the control
period, by the matrix exponential), the gain comes from scipy.linalg.solve_discrete_are, and
the gains are tabulated on a grid of (v_r, kappa) when the controller is built, so a control step
only interpolates (bilinearly). Below ``speed_min`` the gains of speed_min are used: at v_r = 0
the lateral error is uncontrollable and the Riccati equation has no stabilising solution.

Command: v = v_r - K[0] e, omega = omega_r - K[1] e (feedforward of the reference speed and turn
rate). The reference runs along the path at the speed profile's pace (a timed reference, so that
e_s means something), but never more than ``max_lead`` metres ahead of the closest point, so a
robot held back by saturation is not dragged outside the linearisation's range. The shared
wheel-speed limit scales v and omega together, keeping the commanded curvature.
"""
from __future__ import annotations

import bisect
import functools
from dataclasses import dataclass
from typing import Optional

import numpy as np
from scipy.linalg import expm, solve_discrete_are

from diffbot.control.base import CommonConfig, Controller
from diffbot.kinematics import RobotGeometry, wrap_angle_float
from diffbot.trajectory import ReferencePoint, Trajectory
from diffbot.types import Estimate


@dataclass(frozen=True)
class LqrConfig:
    """Weights, gain grid and reference leash.

    Q: diagonal state weight (e_s m, e_y m, e_theta rad). R: diagonal input weight (dv m/s,
    domega rad/s). speed_min, speed_max, speed_count: m/s, the grid of v_r. curvature_max,
    curvature_count: 1/m, the grid of kappa over [-curvature_max, curvature_max] (odd count,
    so kappa = 0 is on it). max_lead: m, how far the reference may run ahead of the closest point.
    """
    Q: tuple[float, ...] = (4.0, 100.0, 1.0)
    R: tuple[float, ...] = (1.0, 0.1)
    speed_min: float = 0.02
    speed_max: float = 0.4
    speed_count: int = 12
    curvature_max: float = 15.0
    curvature_count: int = 31
    max_lead: float = 0.05

    def __post_init__(self):
        if len(self.Q) != 3 or len(self.R) != 2:
            raise ValueError('Q needs 3 diagonal entries and R 2')
        if min(self.Q) <= 0.0 or min(self.R) <= 0.0:
            raise ValueError('Q and R must be positive')
        if not 0.0 < self.speed_min < self.speed_max or self.speed_count < 2:
            raise ValueError('need 0 < speed_min < speed_max and speed_count >= 2')
        if not self.curvature_max > 0.0 or self.curvature_count < 3 or not self.curvature_count % 2:
            raise ValueError('need curvature_max > 0 and an odd curvature_count >= 3')
        if not self.max_lead > 0.0:
            raise ValueError('max_lead must be positive')


def error_dynamics(v_r: float, kappa: float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous (A, B) of the tracking error about a reference at speed v_r (m/s) and
    curvature kappa (1/m); see the module docstring."""
    w = v_r * kappa
    A = np.array([[0.0, w, 0.0],
                  [-w, 0.0, v_r],
                  [0.0, 0.0, 0.0]])
    B = np.array([[1.0, 0.0],
                  [0.0, 0.0],
                  [0.0, 1.0]])
    return A, B


def discretise(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation: expm([[A, B], [0, 0]] dt) = [[Ad, Bd], [0, I]]."""
    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = A, B
    phi = expm(block * dt)
    return phi[:n, :n], phi[:n, n:]


def lqr_gain(v_r: float, kappa: float, dt: float, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Discrete LQR gain K (2, 3) at (v_r, kappa) for period dt: du = -K e."""
    Ad, Bd = discretise(*error_dynamics(v_r, kappa), dt)
    P = solve_discrete_are(Ad, Bd, Q, R)
    return np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)


@dataclass(frozen=True)
class GainSchedule:
    """Gains K (speed_count, curvature_count, 2, 3) on the grid speeds x curvatures."""
    speeds: np.ndarray
    curvatures: np.ndarray
    K: np.ndarray

    def __post_init__(self):
        # Python floats for the per-step lookup (indexing numpy arrays for a few scalars costs
        # more than the arithmetic on them): each node's K as 6 floats, row by row.
        object.__setattr__(self, '_grid', (self.speeds.tolist(), self.curvatures.tolist()))
        object.__setattr__(self, '_K_flat', self.K.reshape(*self.K.shape[:2], 6).tolist())

    def gain(self, v_r: float, kappa: float) -> np.ndarray:
        """Bilinear interpolation of K at (v_r, kappa), clamped to the grid, (2, 3)."""
        return np.array(self._interpolated(v_r, kappa)).reshape(2, 3)

    def feedback(self, v_r: float, kappa: float, e: tuple[float, float, float]
                 ) -> tuple[float, float]:
        """du = -K(v_r, kappa) e: (dv m/s, domega rad/s) for e = (e_s m, e_y m, e_theta rad).

        Summed on floats; numpy's product (BLAS, fused multiply-adds) differs from it in the
        last bit.
        """
        e_s, e_y, e_theta = e
        k = self._interpolated(v_r, kappa)
        return (-(k[0] * e_s + k[1] * e_y + k[2] * e_theta),
                -(k[3] * e_s + k[4] * e_y + k[5] * e_theta))

    def _interpolated(self, v_r: float, kappa: float) -> list[float]:
        """K at (v_r, kappa) as 6 floats, row by row."""
        speeds, curvatures = self._grid
        (i, a), (j, b) = _cell(speeds, v_r), _cell(curvatures, kappa)
        K, not_a, not_b = self._K_flat, 1 - a, 1 - b
        return [not_a * (not_b * k00 + b * k01) + a * (not_b * k10 + b * k11)
                for k00, k01, k10, k11 in zip(K[i][j], K[i][j + 1], K[i + 1][j], K[i + 1][j + 1])]


def _cell(grid: list[float], value: float) -> tuple[int, float]:
    """Index of the grid cell holding value (clamped) and the fraction across it."""
    value = min(max(value, grid[0]), grid[-1])
    i = min(bisect.bisect_right(grid, value) - 1, len(grid) - 2)
    return i, (value - grid[i]) / (grid[i + 1] - grid[i])


# Mirror symmetry: a left turn is a right turn seen in a mirror. With S_x = diag(1, -1, -1) and
# S_u = diag(1, -1), A(-kappa) = S_x A(kappa) S_x and B = S_x B S_u, and diagonal Q, R are
# unchanged, so K(-kappa) = S_u K(kappa) S_x: only kappa >= 0 needs solving.
_S_X, _S_U = np.diag([1.0, -1.0, -1.0]), np.diag([1.0, -1.0])


@functools.lru_cache(maxsize=16)
def gain_schedule(config: LqrConfig, dt: float) -> GainSchedule:
    """Solve the Riccati equation once per grid node with kappa >= 0, mirror the rest (cached
    per config and period)."""
    speeds = np.linspace(config.speed_min, config.speed_max, config.speed_count)
    curvatures = np.linspace(-config.curvature_max, config.curvature_max, config.curvature_count)
    middle = config.curvature_count // 2                    # kappa = 0 (odd count)
    Q, R = np.diag(config.Q), np.diag(config.R)
    K = np.empty((len(speeds), len(curvatures), 2, 3))
    for i, v in enumerate(speeds):
        for j in range(middle, len(curvatures)):
            K[i, j] = lqr_gain(v, curvatures[j], dt, Q, R)
            K[i, 2 * middle - j] = _S_U @ K[i, j] @ _S_X
    return GainSchedule(speeds, curvatures, K)


class LqrController(Controller):
    """Gain-scheduled LQR with feedforward on a timed, leashed reference (module docstring)."""

    name = 'lqr'

    def __init__(self, config: LqrConfig = LqrConfig(), common: CommonConfig = CommonConfig(),
                 geometry: RobotGeometry = RobotGeometry()):
        super().__init__(common, geometry)
        self.config = config
        self.schedule = gain_schedule(config, self.period)

    def _reset(self, trajectory: Trajectory) -> None:
        self._reference: Optional[ReferencePoint] = None     # last step's tracked point

    def _command(self, estimate: Estimate, dt: float,
                 closest: ReferencePoint) -> tuple[float, float, ReferencePoint]:
        trajectory, period = self.trajectory, self.period
        if self._reference is None:
            s_ref = closest.s
        else:
            s_timed = trajectory.s_at_time(self._reference.t + dt)
            s_ref = min(s_timed, closest.s + self.config.max_lead)
        reference = self._reference = trajectory.sample(s_ref)
        s_ahead = trajectory.s_at_time(reference.t + period)
        v_ff = (s_ahead - reference.s) / period
        omega_ff = wrap_angle_float(trajectory.heading_at(s_ahead) - reference.theta) / period
        error = reference.error_of(estimate.x, estimate.y, estimate.theta)
        dv, domega = self.schedule.feedback(reference.v, reference.kappa,
                                            (error.along, error.cross, error.heading))
        return v_ff + dv, omega_ff + domega, reference
