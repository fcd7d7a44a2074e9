"""The Kalman filter's update, with gating: the textbook equations, compiled.

``update`` fuses a measurement z = H x + v, v ~ N(0, R), into the state x and its covariance P:
innovation y = z - H x (angles wrapped), S = H P H^T + R, a gate per quantity on y_i^2 / S_ii
(the quantities beyond it left out, the others fused) and a Mahalanobis gate on y^T S^-1 y of
what is left, K = P H^T S^-1, x <- x + K y and Joseph's form for P. ``propagate`` is the prediction's
P <- F P F^T + Q. The small matrix products are written as loops (``mat``, ``vec``): for
matrices of a few rows they cost less than numba's call into BLAS.
"""
from __future__ import annotations

import math

import numpy as np

from diffbot.jit import njit
from diffbot.kinematics import wrap_angle_float

#: What ``update`` returns: fused whole, not fused (and why), fused without the quantities gated.
FUSED, SINGULAR, GATED, NUMERIC, PARTLY = range(5)

wrap = njit(wrap_angle_float)


@njit
def mat(A, B):
    """A @ B for 2-D arrays."""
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
    """A @ b for a 2-D array and a vector."""
    out = np.zeros(A.shape[0])
    for i in range(A.shape[0]):
        for k in range(A.shape[1]):
            out[i] += A[i, k] * b[k]
    return out


@njit
def copy_vector(dst, src):
    """dst[:] = src, for vectors of the same size (a loop: numba compiles it much faster than a
    slice assignment)."""
    for i in range(dst.shape[0]):
        dst[i] = src[i]


@njit
def copy_matrix(dst, src):
    """dst[:, :] = src, for 2-D arrays of the same shape (a loop, as copy_vector)."""
    for i in range(dst.shape[0]):
        for j in range(dst.shape[1]):
            dst[i, j] = src[i, j]


@njit
def fill_matrix(dst, value):
    """dst[:, :] = value."""
    for i in range(dst.shape[0]):
        for j in range(dst.shape[1]):
            dst[i, j] = value


@njit
def propagate(P, F, Q):
    """P <- F P F^T + Q, in place."""
    copy_matrix(P, mat(mat(F, P), F.T) + Q)


@njit
def _inverse(S):
    """(True, S^-1) for an m x m innovation covariance, closed form for 1x1 and 2x2; (False, S)
    when S is singular."""
    m = S.shape[0]
    if m == 1:
        if S[0, 0] == 0.0:
            return False, S
        return True, 1.0 / S
    if m == 2:
        det = S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]
        if det == 0.0:
            return False, S
        out = np.empty((2, 2))
        out[0, 0], out[0, 1] = S[1, 1] / det, -S[0, 1] / det
        out[1, 0], out[1, 1] = -S[1, 0] / det, S[0, 0] / det
        return True, out
    try:
        return True, np.linalg.inv(S)
    except Exception:       # numba raises LinAlgError for a singular matrix
        return False, S


@njit
def update(x, P, H, z, R, angular, gate_sigma):
    """Fuse z (m,) = H x + noise of covariance R into x (n,) and P (n, n) in place; returns
    FUSED, PARTLY (fused without the quantities the gate left out), or why not (SINGULAR,
    GATED, NUMERIC), leaving x and P as they were.

    angular (m,) marks the elements whose innovation is an angle (wrapped to (-pi, pi]).
    gate_sigma (0: no gate): each quantity whose innovation exceeds gate_sigma standard
    deviations of its own (y_i^2 > gate_sigma^2 S_ii) is left out, so one bad quantity of a
    sensor does not throw away its good ones; what is left is GATED when its Mahalanobis
    distance y^T S^-1 y exceeds gate_sigma (quantities that each look plausible and together do
    not). Joseph's form (I - K H) P (I - K H)^T + K R K^T is computed as P - U C U^T with
    U = P H^T, X the computed inverse of S and C = X + X^T - X S X^T: exactly the Joseph form, in
    which an error dX in X enters only as -dX S dX^T (second order).
    """
    U = mat(P, H.T)                                     # n x m
    y = z - vec(H, x)
    for i in range(y.size):
        if angular[i]:
            y[i] = wrap(y[i])
    S = mat(H, U) + R
    if gate_sigma > 0.0:
        keep = np.empty(y.size, np.bool_)
        kept = 0
        for i in range(y.size):
            keep[i] = y[i] * y[i] <= gate_sigma * gate_sigma * S[i, i]
            kept += keep[i]
        if kept == 0:
            return GATED
        if kept < y.size:
            Hk, Rk = H[keep], R[keep][:, keep]
            Uk = mat(P, Hk.T)
            outcome = _fuse(x, P, Uk, y[keep], mat(Hk, Uk) + Rk, gate_sigma)
            return PARTLY if outcome == FUSED else outcome
    return _fuse(x, P, U, y, S, gate_sigma)


@njit
def _fuse(x, P, U, y, S, gate_sigma):
    """``update``'s fusion of the innovation y (m,) of covariance S (m, m), U = P H^T (n, m),
    with the Mahalanobis gate."""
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
    for i in range(x_new.size):
        if not math.isfinite(x_new[i]):
            return NUMERIC
    for v in P_new.ravel():
        if not math.isfinite(v):
            return NUMERIC
    copy_vector(x, x_new)
    copy_matrix(P, P_new)
    return FUSED
