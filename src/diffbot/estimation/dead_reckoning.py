"""Dead reckoning: wheel motions (or another base's twist) integrated along exact arcs.

Its covariance grows with distance travelled: each wheel's ground distance has a variance
proportional to the distance it rolled (the usual odometry error model, e.g. Siegwart et al.,
section 5.2.4), propagated through the arc's Jacobians. No other sensor is used. The state is
the pose (x, y, theta) in odom and its covariance; ``s`` is a records.SETTINGS record and
``st`` a records.STATE record.
"""
from __future__ import annotations


import numpy as np

from diffbot.estimation import kalman
from diffbot.estimation.records import GAP, SOURCE_ODOMETRY, STAMP
from diffbot.jit import njit
from diffbot.kinematics import arc_step, arc_step_jacobians, matrix


@njit
def wheel_arc(d_right, d_left, M, right_variance_per_metre, left_variance_per_metre):
    """(ds, dtheta) = M (d_r, d_l) of one wheel motion (m, m) and its covariance M W M^T, where W
    holds each wheel's ground-distance variance: its variance per metre times the distance rolled."""
    ds = M[0, 0] * d_right + M[0, 1] * d_left
    dtheta = M[1, 0] * d_right + M[1, 1] * d_left
    wheel_var = matrix(2, 2, (right_variance_per_metre * abs(d_right), 0.0,
                              0.0, left_variance_per_metre * abs(d_left)))
    return ds, dtheta, kalman.mat(kalman.mat(M, wheel_var), M.T)


@njit
def move(pose, P, ds, dtheta, Q_arc):
    """pose (x, y, theta) <- arc_step, P <- F P F^T + G Q_arc G^T, in place; Q_arc is the
    covariance of (ds, dtheta)."""
    F, G = arc_step_jacobians(pose[2], ds, dtheta)
    pose[0], pose[1], pose[2] = arc_step(pose[0], pose[1], pose[2], ds, dtheta)
    P_new = kalman.mat(kalman.mat(F, P), F.T) + kalman.mat(kalman.mat(G, Q_arc), G.T)
    kalman.copy_matrix(P, 0.5 * (P_new + P_new.T))


@njit
def wheel_motion(s, st, stamp, dt, d_left, d_right):
    """Advance by one wheel motion: d_left, d_right m rolled over the dt s before ``stamp``."""
    if not st.has_t:
        st.has_t, st.t = True, stamp - dt
    ds, dth, Q_arc = wheel_arc(d_right, d_left, s.arc_matrix, s.right_variance_per_metre,
                               s.left_variance_per_metre)
    move(st.x[:3], st.P[:3, :3], ds, dth, Q_arc)
    st.t = stamp
    st.v, st.omega = ds / dt, dth / dt
    kalman.copy_matrix(st.twist_cov, Q_arc / (dt * dt))


@njit
def twist_interval(s, st, stamp, v, omega):
    """(dt s since the previous odometry message, its v m/s, its omega rad/s) when the motion
    between the two is to be integrated; dt = 0 when it is not (the first message, or a gap
    beyond s.max_twist_gap or a stamp that does not advance: counted). Keeps this message."""
    had, previous = st.has_twist, st.twist_stamp
    pv, pw = st.twist_v, st.twist_omega
    st.has_twist, st.twist_stamp, st.twist_v, st.twist_omega = True, stamp, v, omega
    if not had:
        if not st.has_t:
            st.has_t, st.t = True, stamp
        return 0.0, pv, pw
    dt = stamp - previous
    if not (0.0 < dt <= s.max_twist_gap):
        st.rejected[SOURCE_ODOMETRY, GAP if dt > 0 else STAMP] += 1
        return 0.0, pv, pw
    return dt, pv, pw


@njit
def twist(s, st, stamp, v, omega):
    """Integrate another base's twist (v m/s, omega rad/s) from its previous message to this one
    (stamped ``stamp``, s); False when there is nothing to integrate (the first message, or a gap
    beyond s.max_twist_gap or a stamp that does not advance: counted)."""
    dt, pv, pw = twist_interval(s, st, stamp, v, omega)
    if dt == 0.0:
        return False
    Q = np.zeros((2, 2))
    Q[0, 0], Q[1, 1] = s.twist_variance[0] * dt, s.twist_variance[1] * dt
    move(st.x[:3], st.P[:3, :3], pv * dt, pw * dt, Q)
    st.t = stamp
    st.v, st.omega = v, omega
    return True


@njit
def write_estimate(out, st):
    """out (an ESTIMATE record) <- the pose, its covariance and the last motion's twist."""
    out.stamp = st.t if st.has_t else 0.0
    out.x, out.y, out.theta = st.x[0], st.x[1], st.x[2]
    out.v, out.omega = st.v, st.omega
    kalman.copy_matrix(out.pose_cov, st.P[:3, :3])
    kalman.copy_matrix(out.twist_cov, st.twist_cov)
