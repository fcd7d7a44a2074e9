"""The sensor models: each sensor's reading turned into a measurement of named quantities.

What a sensor offers (``OFFERED``) and which of it is fused, with what variance, is configured
per sensor (config/estimation.yaml, section ``sensors``, like robot_localization's per-sensor
selection); a sensor's own covariance is used where it is valid, the configured variance
otherwise. A measurement is (z, R, H, angular): the fused quantities' values and covariance,
their rows of the EKF's H (diffbot.estimation.model) and which of them are angles. ``measure``
builds one for any sensor from its offered values; ``encoders`` adds the encoders' own noise
model and the zero-velocity update at standstill.
"""
from __future__ import annotations

import math

import numpy as np

from diffbot.estimation import model
from diffbot.estimation.records import MAX_QUANTITIES, SOURCE_ENCODERS, SOURCE_VO, SOURCES
from diffbot.jit import njit
from diffbot.kinematics import body_from_wheels, wrap_angle_float

_wrap = njit(wrap_angle_float)

#: The quantities (model.QUANTITIES) each sensor offers, in order; every other source none.
OFFERED = {
    'encoders': ('v_right', 'v_left', 'v', 'omega'),
    'gyro': ('yaw_rate',),
    'imu_orientation': ('yaw',),
    'odometry': ('v', 'omega'),
    'vo': ('x', 'y', 'yaw'),
}


def _offered_codes() -> np.ndarray:
    codes = np.full((len(SOURCES), MAX_QUANTITIES), -1, np.int64)
    for source, quantities in OFFERED.items():
        codes[SOURCES.index(source), :len(quantities)] = [model.QUANTITIES.index(q) for q in quantities]
    return codes


#: OFFERED as codes, (SOURCES, MAX_QUANTITIES), -1 where a sensor offers no more.
OFFERED_CODES = _offered_codes()
#: The zero-velocity update's quantities (the encoders' first two).
_STANDSTILL = np.array([model.V_RIGHT, model.V_LEFT])


@njit
def measure(s, source, values, variances, n):
    """The measurement (z, R, H, angular) of the fused quantities of ``source``'s offered
    ``values``: each variance is the message's (``variances``, where the settings take it and it
    is finite and positive) or the configured fallback; H has n columns. m = 0 when nothing
    is fused. valid: z and R finite, R positive definite."""
    m = 0
    for i in range(MAX_QUANTITIES):
        m += s.fused[source, i]
    z, R, H, angular = np.empty(m), np.zeros((m, m)), np.empty((m, n)), np.zeros(m, np.bool_)
    k = 0
    for i in range(MAX_QUANTITIES):
        if not s.fused[source, i]:
            continue
        var = variances[i] if s.message_covariance[source] else math.nan
        z[k] = values[i]
        R[k, k] = var if math.isfinite(var) and var > 0 else s.fallback[source, i]
        H[k] = model.observation_row(s, OFFERED_CODES[source, i], n)
        angular[k] = OFFERED_CODES[source, i] == model.YAW
        k += 1
    return z, R, H, angular


@njit
def valid(z, R):
    """The measurement's own check: z and R finite, the (diagonal) R positive definite."""
    ok = True
    for k in range(z.size):
        ok = ok and math.isfinite(z[k]) and math.isfinite(R[k, k]) and R[k, k] > 0.0
    if z.size == 2:
        ok = ok and R[0, 0] * R[1, 1] > 0.0
    return ok


@njit
def encoder_variances(s, v_right, v_left, dt):
    """Variances of (v_right, v_left, v, omega) measured by encoders over dt s: the quantisation
    of a speed made from two readings plus a turn's scrub, per wheel, over the configured floor.
    Speeds m/s; variances (m/s)^2 and (rad/s)^2."""
    floor = s.encoder_floor
    wheel = (s.metres_per_count / dt) ** 2 / 6.0                        # per wheel, m^2/s^2
    scrub = (s.turn_slip_fraction * 0.5 * (v_right - v_left)) ** 2      # per wheel
    return (wheel + scrub + floor[0], wheel + scrub + floor[1], wheel / 2 + floor[2],
            2 * (wheel + scrub) / s.turn_track_width ** 2 + floor[3])


@njit
def count_still(s, st, d_left, d_right):
    """st.still <- the wheel motions in a row (this one, d_left, d_right m, included) without a
    count on either wheel."""
    half_count = 0.5 * s.metres_per_count
    st.still = 0 if abs(d_left) > half_count or abs(d_right) > half_count else st.still + 1


@njit
def encoders(s, st, dt, d_left, d_right, n):
    """The encoders' measurement of one wheel motion (paper eq 11 observes the wheel speeds):
    d_left, d_right m over dt s. After s.standstill_readings motions without a count on either
    wheel, the zero-velocity update: both wheel speeds with s.standstill_variance. Counts the
    motions without a count in st.still."""
    count_still(s, st, d_left, d_right)
    v_r, v_l = d_right / dt, d_left / dt
    v, omega = body_from_wheels(v_r, v_l, s.turn_track_width)
    if st.still >= s.standstill_readings:
        z, R, H = np.empty(2), np.zeros((2, 2)), np.empty((2, n))
        z[0], z[1] = v_r, v_l
        R[0, 0] = R[1, 1] = s.standstill_variance
        H[0] = model.observation_row(s, _STANDSTILL[0], n)
        H[1] = model.observation_row(s, _STANDSTILL[1], n)
        return z, R, H, np.zeros(2, np.bool_)
    variances = encoder_variances(s, v_r, v_l, dt)
    return measure(s, SOURCE_ENCODERS, (v_r, v_l, v, omega), variances, n)


@njit
def visual_odometry(s, st, pose, pose_cov, n):
    """Visual odometry as robot_pose_ekf fuses it: the change of the sensor's pose since its
    previous message (in that pose's frame), put on the estimate's pose then, is a measurement
    of (x, y, yaw) in odom; the sensor's own frame and its drift before the previous message do
    not matter. pose: (x, y, yaw) in the sensor's frame; pose_cov: its covariance, whose diagonal
    is the change's variance where valid. The first message only sets the reference (m = 0);
    ``visual_odometry_done`` takes the estimate's pose after the update as the next one's base."""
    if not st.has_vo:
        st.has_vo = True
        for i in range(3):
            st.vo_pose[i], st.vo_base[i] = pose[i], st.x[i]
        return np.zeros(0), np.zeros((0, 0)), np.zeros((0, n)), np.zeros(0, np.bool_)
    c, sn = math.cos(st.vo_pose[2]), math.sin(st.vo_pose[2])
    dx_w, dy_w = pose[0] - st.vo_pose[0], pose[1] - st.vo_pose[1]
    dx, dy = c * dx_w + sn * dy_w, -sn * dx_w + c * dy_w          # in the previous pose's frame
    dyaw = _wrap(pose[2] - st.vo_pose[2])
    for i in range(3):
        st.vo_pose[i] = pose[i]
    cb, sb = math.cos(st.vo_base[2]), math.sin(st.vo_base[2])
    z = (st.vo_base[0] + cb * dx - sb * dy, st.vo_base[1] + sb * dx + cb * dy, st.vo_base[2] + dyaw)
    return measure(s, SOURCE_VO, z, (pose_cov[0, 0], pose_cov[1, 1], pose_cov[2, 2]), n)


@njit
def visual_odometry_done(st):
    """After a visual-odometry measurement: the estimate's pose is the next change's base."""
    for i in range(3):
        st.vo_base[i] = st.x[i]
