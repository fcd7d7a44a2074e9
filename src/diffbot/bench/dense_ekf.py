"""diffbot's EKF written densely, as the paper's code computes a filter: the benchmark's reference.

The same model (diffbot.estimation.model), measurements, gate and Joseph form as diffbot's EKF,
but every step builds full matrices (F, Q, H, the identity) with numpy and inverts S with
``np.linalg.inv``, as the original code did. Its results equal the compiled filter's to rounding;
``python -m diffbot bench`` times both on the same measurements, in order (no late or reset
handling).
"""
from __future__ import annotations

import math
from collections import Counter
from typing import Optional

import numpy as np

from diffbot.estimation.config import EkfConfig
from diffbot.estimation.measurement import Measurement
from diffbot.estimation.model import BG, TH, VL, VR, X, Y
from diffbot.kinematics import RobotGeometry, arc_step, arc_step_jacobians, wheel_to_arc_matrix, wheels_from_body, \
    wrap_angle


class DenseEkf:
    """diffbot's EKF with dense matrix arithmetic throughout (for comparison only)."""

    name = 'ekf_dense'

    def __init__(self, geometry: RobotGeometry = RobotGeometry(), config: EkfConfig = EkfConfig()):
        self.geometry, self.config = geometry, config
        self.n = 6 if config.use_gyro_bias else 5
        self.turn_track_width = geometry.track_width * config.track_width_multiplier
        self.x = np.zeros(self.n)
        sig = [config.initial_position_sigma, config.initial_position_sigma, config.initial_heading_sigma,
               config.initial_speed_sigma, config.initial_speed_sigma, config.initial_bias_sigma][:self.n]
        self.P = np.diag(np.square(sig))
        self.t: Optional[float] = None
        self.u: Optional[np.ndarray] = None
        self.rejected: Counter = Counter()
        self.updates = 0

    def set_command(self, cmd) -> None:
        if self.config.use_commands:
            self.u = np.array(wheels_from_body(cmd.v, cmd.omega, self.geometry.track_width))

    def observation_row(self, quantity: str) -> np.ndarray:
        h = np.zeros(self.n)
        W = self.turn_track_width
        if quantity == 'v_right':
            h[VR] = 1.0
        elif quantity == 'v_left':
            h[VL] = 1.0
        elif quantity == 'v':
            h[VR] = h[VL] = 0.5
        elif quantity in ('omega', 'yaw_rate'):
            h[VR], h[VL] = 1.0 / W, -1.0 / W
            if quantity == 'yaw_rate' and self.n == 6:
                h[BG] = 1.0
        elif quantity == 'yaw':
            h[TH] = 1.0
        return h

    def transition(self, x: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c = self.config
        M = wheel_to_arc_matrix(self.turn_track_width)
        x_new = x.copy()
        v_r, v_l = x[VR], x[VL]
        d_r, d_l = v_r * dt, v_l * dt
        ds, dth = M @ (d_r, d_l)
        F = np.eye(self.n)
        F_pose, G = arc_step_jacobians(x[TH], ds, dth)
        GM = G @ M
        F[:3, :3] = F_pose
        F[:3, VR:VL + 1] = GM * dt
        x_new[X], x_new[Y], x_new[TH] = arc_step(x[X], x[Y], x[TH], ds, dth)
        if self.u is not None:
            a = math.exp(-dt / c.command_time_constant)
            x_new[VR] = self.u[0] + (v_r - self.u[0]) * a
            x_new[VL] = self.u[1] + (v_l - self.u[1]) * a
            F[VR, VR] = F[VL, VL] = a
        Q = np.zeros((self.n, self.n))
        slip = c.wheel_slip_variance_per_metre * np.array([abs(d_r), abs(d_l)])
        Q[:3, :3] = GM @ np.diag(slip) @ GM.T
        Q[VR, VR] = Q[VL, VL] = c.wheel_speed_noise * dt
        if self.n == 6:
            Q[BG, BG] = c.bias_random_walk * dt
        return x_new, F, Q

    def predict(self, t: float) -> None:
        if self.t is None:
            self.t = t
            return
        remaining = t - self.t
        while remaining > 1e-12:
            dt = min(self.config.max_prediction_step, remaining)
            self.x, F, Q = self.transition(self.x, dt)
            self.P = F @ self.P @ F.T + Q
            remaining -= dt
        self.t = max(self.t, t)

    def update(self, m: Measurement) -> bool:
        self.predict(m.stamp)
        H = np.array([self.observation_row(q) for q in m.quantities])
        y = m.z - H @ self.x
        angular = m.angular
        if angular.any():
            y[angular] = wrap_angle(y[angular])
        S = H @ self.P @ H.T + m.R
        try:
            S_inv = np.linalg.inv(S)
        except np.linalg.LinAlgError:
            self.rejected[f'{m.source}/singular'] += 1
            return False
        d2 = float(y @ S_inv @ y)
        gate = self.config.gate_sigma
        if gate > 0 and d2 > gate * gate:
            self.rejected[f'{m.source}/gate'] += 1
            return False
        K = self.P @ H.T @ S_inv
        I_KH = np.eye(self.n) - K @ H
        x_new = self.x + K @ y
        P_new = I_KH @ self.P @ I_KH.T + K @ m.R @ K.T   # Joseph form
        P_new = 0.5 * (P_new + P_new.T)
        if not (np.all(np.isfinite(x_new)) and np.all(np.isfinite(P_new))):
            self.rejected[f'{m.source}/numeric'] += 1
            return False
        self.x, self.P = x_new, P_new
        self.updates += 1
        return True
