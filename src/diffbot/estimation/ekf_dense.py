"""diffbot's EKF written densely, as the paper's code computes a filter: the reference for the benchmark.

The same model, measurements, gate and Joseph form as ``Ekf``, but every step builds full
matrices (F, Q, H, the identity) with numpy and inverts S with ``np.linalg.inv``, as the
original code and ``Ekf`` before its optimisation did. Its results equal ``Ekf``'s to rounding;
``python -m diffbot bench`` times both on the same measurements.
"""
from __future__ import annotations

import math

import numpy as np

from diffbot.estimation.ekf import BG, TH, VL, VR, X, Y, Ekf
from diffbot.estimation.measurement import Measurement
from diffbot.kinematics import arc_step, arc_step_jacobians, wheel_to_arc_matrix, wrap_angle


class DenseEkf(Ekf):
    """``Ekf`` with dense matrix arithmetic throughout (for comparison only)."""

    name = 'ekf_dense'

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
        if not self._advance_to(m):
            return False
        if 'yaw' in m.quantities and not self.yaw_initialised:
            self._initialise_yaw(m)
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
