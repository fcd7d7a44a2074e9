"""diffbot's EKF model of a differential-drive robot: the state, the motion model, the observations.

State (the paper's eq 6, plus a gyro bias): x = [x, y, theta, v_r, v_l, b_g]
  x, y: m in odom; theta: rad, CCW from odom's x axis (REP-103), continuous;
  v_r, v_l: wheel ground speeds, m/s; b_g: the gyro's yaw-rate bias, rad/s (when n = 6).
Input (paper eq 7): the commanded wheel speeds, m/s, from the last cmd_vel.

Motion (``transition``): the pose moves along the exact arc the wheel speeds drive (not eq 8's
Euler step), the wheel speeds follow the command through a first-order lag (not eq 9's v + u),
and Q holds each wheel's slip per metre rolled and random walks of the speeds and the bias.
Every measured quantity (``QUANTITIES``) is linear in the state: ``observation_row`` is its row
of H. docs/math.md sets each equation beside the paper's. The settings ``s`` are a
records.SETTINGS record.
"""
from __future__ import annotations

import math

import numpy as np

from diffbot.estimation import kalman
from diffbot.estimation.records import ESTIMATE
from diffbot.jit import njit
from diffbot.kinematics import body_from_wheels, dsinc, matrix, sinc

X, Y, TH, VR, VL, BG = range(6)

#: Quantities a measurement may observe, with their units (their codes: place in this tuple).
QUANTITIES = ('v_right', 'v_left', 'v', 'omega', 'yaw_rate', 'yaw')
V_RIGHT, V_LEFT, V, OMEGA, YAW_RATE, YAW = range(len(QUANTITIES))
UNITS = {'v_right': 'm/s, right wheel ground speed', 'v_left': 'm/s, left wheel ground speed',
         'v': 'm/s, forward body speed', 'omega': 'rad/s, body yaw rate',
         'yaw_rate': 'rad/s, yaw rate as a gyro reports it (body rate plus the gyro bias)',
         'yaw': 'rad, heading in odom'}
#: Quantities that are angles: their innovations are wrapped to (-pi, pi].
ANGULAR = frozenset({'yaw'})


@njit
def transition(s, x, dt, command):
    """The motion model over dt seconds: x' = f(x, u), its Jacobian F = df/dx, and Q.

    x: (n,) state. command: (v_r, v_l) commanded wheel speeds, m/s, or NaNs when none is known.
    Pose: the chord ds sinc(dtheta / 2) of the arc, along the mean heading
    (kinematics.arc_step). Wheel speeds: a first-order lag towards the command, or constant
    without one. Q: each wheel's slip variance per metre rolled, mapped onto the pose through
    d(pose)/d(d_r, d_l); random walks of the wheel speeds and of the gyro bias.
    """
    W, tau = s.turn_track_width, s.command_time_constant
    n = x.size
    d_r, d_l = x[VR] * dt, x[VL] * dt                   # wheel ground distances, m
    ds, dth = 0.5 * (d_r + d_l), (d_r - d_l) / W
    half = 0.5 * dth
    chord = ds * sinc(half)
    heading = x[TH] + half
    c, sn = math.cos(heading), math.sin(heading)
    # G = d(x', y', theta')/d(ds, dtheta), then times M = d(ds, dtheta)/d(d_r, d_l)
    dchord_ddth = 0.5 * ds * dsinc(half)
    G = matrix(3, 2, (sinc(half) * c, dchord_ddth * c - 0.5 * chord * sn,
                      sinc(half) * sn, dchord_ddth * sn + 0.5 * chord * c,
                      0.0, 1.0))
    M = matrix(2, 2, (0.5, 0.5,
                      1.0 / W, -1.0 / W))
    GM = kalman.mat(G, M)                               # d(pose)/d(d_r, d_l), 3 x 2

    x_new = x.copy()
    x_new[X] += chord * c
    x_new[Y] += chord * sn
    x_new[TH] += dth
    F = np.eye(n)
    F[X, TH] = -chord * sn                              # the theta column eq 8 omits
    F[Y, TH] = chord * c
    for i in range(3):
        F[i, VR], F[i, VL] = GM[i, 0] * dt, GM[i, 1] * dt
    if not math.isnan(command[0]):
        a = math.exp(-dt / tau)
        x_new[VR] = command[0] + (x[VR] - command[0]) * a
        x_new[VL] = command[1] + (x[VL] - command[1]) * a
        F[VR, VR] = F[VL, VL] = a

    Q = np.zeros((n, n))
    slip = matrix(2, 2, (s.wheel_slip_variance_per_metre * abs(d_r), 0.0,
                         0.0, s.wheel_slip_variance_per_metre * abs(d_l)))
    kalman.copy_matrix(Q[:3, :3], kalman.mat(kalman.mat(GM, slip), GM.T))
    Q[VR, VR] = Q[VL, VL] = s.wheel_speed_noise * dt
    if n == 6:
        Q[BG, BG] = s.bias_random_walk * dt
    return x_new, F, Q


@njit
def predict(s, x, P, span, command):
    """x <- f(x, u), P <- F P F^T + Q over span seconds, in place, in steps of at most
    s.max_prediction_step."""
    remaining = span
    while remaining > 1e-12:
        dt = min(s.max_prediction_step, remaining)
        x_new, F, Q = transition(s, x, dt, command)
        kalman.copy_vector(x, x_new)
        kalman.propagate(P, F, Q)
        remaining -= dt


@njit
def observation_row(s, quantity, n):
    """The row of H (n,) of one quantity (QUANTITIES code): every one is linear in the state."""
    h = np.zeros(n)
    W = s.turn_track_width
    if quantity == V_RIGHT:
        h[VR] = 1.0
    elif quantity == V_LEFT:
        h[VL] = 1.0
    elif quantity == V:
        h[VR] = h[VL] = 0.5
    elif quantity == OMEGA:
        h[VR], h[VL] = 1.0 / W, -1.0 / W
    elif quantity == YAW_RATE:
        h[VR], h[VL] = 1.0 / W, -1.0 / W
        if n == 6:
            h[BG] = 1.0
    elif quantity == YAW:
        h[TH] = 1.0
    return h


@njit
def write_estimate(out, t, x, P, W):
    """out (an ESTIMATE record) <- the EKF's estimate at time t (s): the pose and its covariance,
    and the body twist of the wheel speeds with its covariance; W: the turn track width, m."""
    out.stamp = t
    out.x, out.y, out.theta = x[X], x[Y], x[TH]
    out.v, out.omega = body_from_wheels(x[VR], x[VL], W)
    for i in range(3):
        for j in range(3):
            out.pose_cov[i, j] = P[i, j]
    rr, rl, lr, ll = P[VR, VR], P[VR, VL], P[VL, VR], P[VL, VL]
    # J P_wheels J^T with J = d(v, omega)/d(v_r, v_l) = [[1/2, 1/2], [1/W, -1/W]]
    var_v = 0.25 * (rr + rl + lr + ll)
    cov_v_omega = 0.5 * (rr - rl + lr - ll) / W
    out.twist_cov[0, 0], out.twist_cov[0, 1] = var_v, cov_v_omega
    out.twist_cov[1, 0], out.twist_cov[1, 1] = cov_v_omega, (rr - rl - lr + ll) / (W * W)


def blank_estimate() -> np.ndarray:
    """One zeroed ESTIMATE record (an array of one)."""
    return np.zeros(1, ESTIMATE)
