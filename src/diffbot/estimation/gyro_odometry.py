"""Gyro odometry: the heading from the gyro less its at-rest bias, the distance from the encoders.

The plainest fusion of the two sensors, and the reference the EKF is judged against. The heading
integrates the gyro's yaw rate in base_link (the trapezoid between consecutive readings) less the
bias, averaged over the gyro readings taken while the wheels stand still (sensors.count_still)
over the last ``bias_samples`` of them. Each wheel motion moves the pose along an arc with the
encoders' distance and the heading change the gyro saw since the previous wheel motion (its
newest rate held from its newest reading to the motion's stamp). Where the
gyro is silent (its newest reading more than ``max_gyro_gap`` old, or a gap between two readings
as long) the encoders' heading change fills in until the gyro's heading is taken up again.

With ``switch_threshold`` > 0 it is Borenstein and Feng's gyrodometry (1996): the encoders'
heading change is used unless it and the gyro's differ by more than switch_threshold x dt, so the
gyro's drift counts only where the wheels are likely wrong (a bump, a skid).

The state is the pose (x, y, theta) in odom and its covariance, as dead reckoning's: the
distance's variance as dead reckoning's (per metre rolled), the heading change's
``heading_variance_rate`` x dt where it is the gyro's. ``s`` is a records.SETTINGS record, ``st``
a records.STATE record.
"""
from __future__ import annotations

import numpy as np

from diffbot.estimation import dead_reckoning, kalman
from diffbot.estimation.records import SOURCE_GYRO, STAMP
from diffbot.jit import njit


@njit
def gyro(s, st, stamp, rate):
    """One gyro reading: the base's yaw rate (rad/s) at ``stamp`` (s). At rest, it refines the
    bias; otherwise it advances the integrated heading. Makes no estimate (False)."""
    if st.still >= s.standstill_readings:
        st.rest_samples = min(st.rest_samples + 1, s.bias_samples)
        st.rest_bias += (rate - st.rest_bias) / st.rest_samples
    if st.has_gyro:
        dt = stamp - st.gyro_stamp
        if dt <= 0.0:
            st.rejected[SOURCE_GYRO, STAMP] += 1
            return False
        if dt <= s.max_gyro_gap:
            st.gyro_heading += (0.5 * (rate + st.gyro) - st.rest_bias) * dt
        else:
            st.gyro_synced = False           # not integrated across: the encoders fill in
    st.has_gyro, st.gyro_stamp, st.gyro = True, stamp, rate
    return False


@njit
def wheel_motion(s, st, stamp, dt, d_left, d_right):
    """Advance by one wheel motion: d_left, d_right m rolled over the dt s before ``stamp``."""
    ds, dtheta, Q_arc = dead_reckoning.wheel_arc(d_right, d_left, s.arc_matrix, s.right_variance_per_metre,
                                                 s.left_variance_per_metre)
    return advance(s, st, stamp, dt, ds, dtheta, Q_arc[0, 0], Q_arc[1, 1])


@njit
def twist(s, st, stamp, v, omega):
    """Another base's odometry twist (v m/s, omega rad/s) at ``stamp``: the distance its speed
    covered since its previous message (dead_reckoning.twist_interval), its omega where the gyro
    is silent."""
    dt, v_prev, omega_prev = dead_reckoning.twist_interval(s, st, stamp, v, omega)
    if dt == 0.0:
        return False
    return advance(s, st, stamp, dt, v_prev * dt, omega_prev * dt, s.twist_variance[0] * dt,
                   s.twist_variance[1] * dt)


@njit
def advance(s, st, stamp, dt, ds, dtheta_base, ds_var, dtheta_base_var):
    """The pose moved ds m along an arc over the dt s before ``stamp``, turning by the gyro's
    heading change since the previous motion, or by the base's own (dtheta_base rad, with its
    variance) where the gyro is silent or, under gyrodometry's rule, agrees with it."""
    if not st.has_t:
        st.has_t, st.t = True, stamp - dt
    dtheta, heading_var = dtheta_base, dtheta_base_var
    ahead = stamp - st.gyro_stamp
    fresh = st.has_gyro and ahead <= s.max_gyro_gap
    heading = st.gyro_heading + (st.gyro - st.rest_bias) * ahead if fresh else st.gyro_heading
    if fresh and st.gyro_synced:
        dtheta_gyro = heading - st.wheel_heading
        if s.switch_threshold <= 0.0 or abs(dtheta_gyro - dtheta_base) > s.switch_threshold * dt:
            dtheta, heading_var = dtheta_gyro, s.heading_variance_rate * dt
    st.wheel_heading, st.gyro_synced = heading, fresh
    Q = np.zeros((2, 2))
    Q[0, 0], Q[1, 1] = ds_var, heading_var
    dead_reckoning.move(st.x[:3], st.P[:3, :3], ds, dtheta, Q)
    st.t = stamp
    st.v, st.omega = ds / dt, dtheta / dt
    kalman.copy_matrix(st.twist_cov, Q / (dt * dt))
    return True


@njit
def reset(st):
    """The heading's integration starts again (the bias learnt at rest is the gyro's: kept)."""
    st.has_gyro = st.gyro_synced = False
    st.gyro_heading = st.wheel_heading = 0.0
