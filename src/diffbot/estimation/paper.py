"""The paper's EKF, literally (section III, eqs 5-12), for comparison with diffbot's.

Written as the paper states it and as its authors' code ran it: a fixed-period loop (10 Hz),
the state in the course robot's frame (heading measured from +y, forward = (-sin th, cos th)),
A of eq 8 used both to move the state and as its Jacobian (no theta derivatives), B of eq 9 adding
the commanded wheel speeds on top of the current ones, H_enc of eq 11, H_gyr of eq 12 (the rate
times dt over l), Q = 0.05 I, P0 = 0, R_enc = 0.0005 I, R_gyr = 0.00236^2, a matrix inverse per
update. Each step fuses the latest encoder speeds and gyro rate. The estimate is reported in
REP-103 (theta = th + pi/2) so it can be compared with the others. docs/math.md lists what is
wrong with each equation. The step is the paper's numpy expressions, compiled.
"""
from __future__ import annotations

import math

import numpy as np

from diffbot.estimation.kalman import copy_matrix, copy_vector, fill_matrix
from diffbot.estimation.records import SOURCE_ENCODERS, SOURCE_GYRO, UNSUPPORTED
from diffbot.jit import njit
from diffbot.kinematics import body_from_wheels, wheels_from_body

COURSE_FRAME_OFFSET = math.pi / 2  # REP-103 heading = course-frame heading + pi/2
CLOCK_JUMP_BACK = 1.0              # s: a reading this much older than the filter's time restarts it


def gyro_gain(period: float, l: float, literal_eq12: bool) -> float:
    """H_gyr's gain on the wheel speeds: dt/l (s/m) as eq 12 prints it, 1/l (1/m) as the original
    code ran."""
    return period / l if literal_eq12 else 1.0 / l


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
    copy_vector(x, A @ x + B @ u)                                                     # eq 5
    copy_matrix(P, A @ P @ A.T + process_noise * np.eye(5))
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
    copy_vector(x, x + K @ (z - H @ x))
    copy_matrix(P, (np.eye(5) - K @ H) @ P)


@njit
def take(s, st, source, stamp, z, supported, v_r, v_l):
    """Keep a measurement's values for the next fixed-period step, and run every step due by
    ``stamp`` (s). The encoders give the wheel speeds (v_r, v_l) where ``supported``
    (encoder_speeds); the gyro its rate z[0]; anything else is not the paper's (counted
    unsupported: False)."""
    if not st.has_t:
        st.has_t, st.t = True, stamp
    if stamp < st.t - s.paper_clock_jump_back:
        reset(s, st)
        st.resets += 1
        st.t = stamp
    if source == SOURCE_ENCODERS and supported:
        st.has_encoders = True
        st.encoders[0], st.encoders[1] = v_r, v_l
    elif source == SOURCE_GYRO:
        st.has_gyro, st.gyro = True, z[0]
    else:
        st.rejected[source, UNSUPPORTED] += 1
        return False
    x, P = st.x[:5], np.ascontiguousarray(st.P[:5, :5])     # the paper's matrix products want it whole
    stepped = False
    while stamp >= st.t + s.paper_period:
        paper_step(x, P, st.command, st.encoders[:2] if st.has_encoders else st.encoders[:0],
                   np.array([st.gyro]) if st.has_gyro else np.zeros(0), s.paper_period, s.paper_l,
                   s.paper_process_noise, s.paper_encoder_variance, s.paper_gyro_variance, s.paper_gyro_gain)
        st.t += s.paper_period
        stepped = True
    if stepped:
        copy_matrix(st.P[:5, :5], P)
    return True


@njit
def encoder_speeds(s, v_right, v_left, standstill):
    """(supported, v_r, v_l): the wheel speeds the paper's filter takes of an encoder
    measurement. The measured ones where both wheel speeds are fused (and at standstill), else
    those of the fused body speeds (v and omega over the turn track width, turned back with the
    geometric track); unsupported when the encoders fuse neither pair."""
    fused = s.fused[SOURCE_ENCODERS]
    if standstill or (fused[0] and fused[1]):
        return True, v_right, v_left
    if not (fused[2] and fused[3]):
        return False, v_right, v_left
    v, omega = body_from_wheels(v_right, v_left, s.turn_track_width)
    v_r, v_l = wheels_from_body(v, omega, s.track_width)
    return True, v_r, v_l


@njit
def reset(s, st):
    """Back to the initial state, with a command of zero and no reading kept."""
    copy_vector(st.x, s.x0)
    copy_matrix(st.P, s.P0)
    st.command[0] = st.command[1] = 0.0
    st.has_encoders = st.has_gyro = False


@njit
def write_estimate(out, st, track_width):
    """out (an ESTIMATE record) <- the present state, its heading in REP-103."""
    x = st.x
    out.stamp = st.t if st.has_t else 0.0
    out.x, out.y, out.theta = x[0], x[1], x[2] + COURSE_FRAME_OFFSET
    out.v, out.omega = body_from_wheels(x[3], x[4], track_width)
    copy_matrix(out.pose_cov, st.P[:3, :3])
    fill_matrix(out.twist_cov, 0.0)

