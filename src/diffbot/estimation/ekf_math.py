"""The EKF's arithmetic (``ekf.Ekf``), compiled to machine code with numba.

Written as the equations read: the motion model returns x', F and Q; the prediction is
P' = F P F^T + Q; the update is the textbook one with Joseph's form multiplied out (``fuse``).
numba compiles each function on first use and caches the result beside this file, so only the
first run on a machine pays the compilation (a few seconds). ``Ekf`` keeps everything that is not
arithmetic: time, the measurement door, counting rejections.

State indices: X, Y, TH (pose in odom: m, m, rad), VR, VL (wheel ground speeds, m/s), BG (gyro
bias, rad/s; only when the filter has six states).
"""
from __future__ import annotations

import functools
import math

import numpy as np
from diffbot.jit import njit

from diffbot.kinematics import dsinc, matrix, sinc, wrap_angle_float

X, Y, TH, VR, VL, BG = range(6)

#: Model parameters, in the order of the ``model`` array the kernels take.
MODEL_PARAMETERS = ('turn_track_width', 'command_time_constant', 'wheel_slip_variance_per_metre',
                    'wheel_speed_noise', 'bias_random_walk')

#: What ``fuse`` returns.
FUSED, SINGULAR, GATED, NUMERIC = range(4)

_sinc = njit(sinc)
_dsinc = njit(dsinc)
wrap = njit(wrap_angle_float)


@njit
def mat(A, B):
    """A @ B for 2-D arrays, by loops: for the few-by-few matrices of this filter (and of dead
    reckoning's) the work is smaller than the cost of numba's call into BLAS (which ``@`` makes)."""
    out = np.zeros((A.shape[0], B.shape[1]))
    for i in range(A.shape[0]):
        for k in range(A.shape[1]):
            a = A[i, k]
            if a != 0.0:
                for j in range(B.shape[1]):
                    out[i, j] += a * B[k, j]
    return out


@njit
def vec(A, b):
    """A @ b for a 2-D array and a vector, by loops (see ``mat``)."""
    out = np.zeros(A.shape[0])
    for i in range(A.shape[0]):
        for k in range(A.shape[1]):
            out[i] += A[i, k] * b[k]
    return out


@njit
def transition(x, dt, command, model):
    """The motion model over dt seconds: x' = f(x, u), its Jacobian F = df/dx, and Q.

    x: (n,) state. command: (v_r, v_l) commanded wheel speeds, m/s, or NaNs when none is known.
    model: the values of MODEL_PARAMETERS.

    Pose: the exact arc driven by the wheel speeds, chord ds sinc(dtheta / 2) along the mean
    heading (kinematics.arc_step). Wheel speeds: a first-order lag towards the command, or
    constant without one. Q: each wheel's slip variance per metre rolled, mapped onto the pose
    through d(pose)/d(d_r, d_l); random walks of the wheel speeds and of the gyro bias.
    """
    W, tau, slip_per_metre, speed_noise, bias_walk = model[0], model[1], model[2], model[3], model[4]
    n = x.size
    d_r, d_l = x[VR] * dt, x[VL] * dt                   # wheel ground distances, m
    ds, dth = 0.5 * (d_r + d_l), (d_r - d_l) / W
    half = 0.5 * dth
    chord = ds * _sinc(half)
    heading = x[TH] + half
    c, s = math.cos(heading), math.sin(heading)
    # G = d(x', y', theta')/d(ds, dtheta), then times M = d(ds, dtheta)/d(d_r, d_l)
    dchord_ddth = 0.5 * ds * _dsinc(half)
    G = matrix(3, 2, (_sinc(half) * c, dchord_ddth * c - 0.5 * chord * s,
                      _sinc(half) * s, dchord_ddth * s + 0.5 * chord * c,
                      0.0, 1.0))
    M = matrix(2, 2, (0.5, 0.5,
                      1.0 / W, -1.0 / W))
    GM = mat(G, M)                                         # d(pose)/d(d_r, d_l), 3 x 2

    x_new = x.copy()
    x_new[X] += chord * c
    x_new[Y] += chord * s
    x_new[TH] += dth
    F = np.eye(n)
    F[X, TH] = -chord * s                               # the theta column eq 8 omits
    F[Y, TH] = chord * c
    F[:3, VR:VL + 1] = GM * dt
    if not math.isnan(command[0]):
        a = math.exp(-dt / tau)
        x_new[VR] = command[0] + (x[VR] - command[0]) * a
        x_new[VL] = command[1] + (x[VL] - command[1]) * a
        F[VR, VR] = F[VL, VL] = a

    Q = np.zeros((n, n))
    slip = matrix(2, 2, (slip_per_metre * abs(d_r), 0.0,
                         0.0, slip_per_metre * abs(d_l)))
    Q[:3, :3] = mat(mat(GM, slip), GM.T)
    Q[VR, VR] = Q[VL, VL] = speed_noise * dt
    if n == 6:
        Q[BG, BG] = bias_walk * dt
    return x_new, F, Q


@njit
def predict(x, P, span, max_step, command, model):
    """x <- f(x, u), P <- F P F^T + Q over span seconds, in place, in steps of at most max_step."""
    remaining = span
    while remaining > 1e-12:
        dt = min(max_step, remaining)
        x_new, F, Q = transition(x, dt, command, model)
        x[:] = x_new
        P[:, :] = mat(mat(F, P), F.T) + Q
        remaining -= dt


@njit
def _inverse(S):
    """(True, S^-1) for an m x m innovation covariance, closed form for 1x1 and 2x2 (what every
    sensor here sends); (False, S) when S is singular."""
    m = S.shape[0]
    if m == 1:
        if S[0, 0] == 0.0:
            return False, S
        return True, 1.0 / S
    if m == 2:
        det = S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]
        if det == 0.0:
            return False, S
        return True, matrix(2, 2, (S[1, 1] / det, -S[0, 1] / det,
                                   -S[1, 0] / det, S[0, 0] / det))
    try:
        return True, np.linalg.inv(S)
    except Exception:       # numba raises LinAlgError for a singular matrix
        return False, S


@njit
def fuse(x, P, H, z, R, angular, gate_sigma):
    """Fuse z (m,) = H x + noise of covariance R into x and P in place; returns FUSED, or why not.

    Innovation y = z - H x (angular elements wrapped), S = H P H^T + R, gate on y^T S^-1 y
    (gate_sigma 0 disables), K = P H^T S^-1, x <- x + K y, and Joseph's form for P:
    (I - K H) P (I - K H)^T + K R K^T. With U = P H^T and X the computed inverse of S this is
    exactly P - U C U^T, C = X + X^T - X S X^T; an error dX in X enters only as -dX S dX^T (second
    order), which is the Joseph form's point. x and P are left as they were when not FUSED.
    """
    U = mat(P, H.T)                                     # n x m
    y = z - vec(H, x)
    for i in range(y.size):
        if angular[i]:
            y[i] = wrap(y[i])
    S = mat(H, U) + R
    invertible, X_inv = _inverse(S)
    if not invertible:
        return SINGULAR
    Xy = vec(X_inv, y)
    if gate_sigma > 0.0 and np.dot(y, Xy) > gate_sigma * gate_sigma:
        return GATED
    C = X_inv + X_inv.T - mat(mat(X_inv, S), X_inv.T)
    x_new = x + vec(U, Xy)
    P_new = P - mat(mat(U, C), U.T)
    P_new = 0.5 * (P_new + P_new.T)                     # symmetric to rounding
    if not (np.all(np.isfinite(x_new)) and np.all(np.isfinite(P_new))):
        return NUMERIC
    x[:] = x_new
    P[:, :] = P_new
    return FUSED


@functools.lru_cache(maxsize=None)
def prepare(n: int) -> None:
    """Compile (or load from numba's cache) the kernels for an n-state filter with the 1 and 2
    quantity measurements every sensor sends, once per process: ``Ekf`` calls it when it is
    made, so that a node's first reading does not wait for it (about a second)."""
    model = np.array([0.15, 0.1, 1e-4, 0.05, 1e-8])
    x, P = np.zeros(n), np.eye(n)
    transition(x, 0.01, np.full(2, math.nan), model)
    predict(x, P, 0.01, 0.05, np.full(2, math.nan), model)
    for m in (1, 2):
        fuse(x, P, np.eye(m, n), np.zeros(m), np.eye(m), np.zeros(m, dtype=np.bool_), 5.0)


def compile_all() -> None:
    """Compile (or load from numba's cache) every kernel, for both state sizes and S up to 3 x 3
    (scripts/setup.sh runs it once)."""
    for n in (5, 6):
        prepare(n)
        fuse(np.zeros(n), np.eye(n), np.eye(3, n), np.zeros(3), np.eye(3), np.zeros(3, dtype=np.bool_), 5.0)
