"""One reading through an estimator: the only copy of the per-reading logic, compiled.

For each reading (records.READING) ``step``:
1. admits it (the input checks): a stamp that is set and not far ahead of the reading's arrival
   (``from_future``), finite values within what a small ground robot can do; a stamp far behind
   the newest one means the clock went back, and the estimate starts over, once that is shown:
   the arrivals (ROS time) went back as well, or enough readings in a row say so (``admit``);
2. turns wheel angles into a wheel motion (the tracker: a stamp that does not advance or a step
   no wheel can make is rejected; several in a row are a counter reset, and the tracker starts
   from the new reading);
3. turns the reading into measurements (diffbot.estimation.sensors; the IMU's through its mount,
   diffbot.estimation.mount);
4. hands them to the estimator: diffbot's EKF predicts to the measurement's stamp and updates
   with a Mahalanobis gate (diffbot.estimation.model, kalman), dead reckoning integrates,
   gyro odometry integrates the encoders' distance along the gyro's heading, the paper's filter
   keeps them for its fixed-period step;
5. writes the estimate the reading produced, if any, into ``out`` (records.ESTIMATE).
A command sets the input. Every rejection is counted in the state's table by source and reason
(records.SOURCES, REASONS).

``feed`` runs readings in the order given, ``feed_ordered`` through the stamp order first
(diffbot.estimation.ordering); both stop at an IMU mount, which the caller applies
(diffbot.estimation.pipeline). ``s`` is a records.SETTINGS record, ``st`` a records.STATE.
"""
from __future__ import annotations

import math

import numpy as np

from diffbot.estimation import dead_reckoning, gyro_odometry, kalman, model, ordering, paper, sensors
from diffbot.estimation.mount import base_reading
from diffbot.estimation.records import (COMMAND, DEAD_RECKONING, FUTURE, GYRO_ODOMETRY, INPUT_SOURCE, EKF, GATE,
                                        IMU, JUMP_OR_STAMP,
                                        JUMPED_BACK, LATE, MOUNT, NON_FINITE, NUMERIC, ODOMETRY, OUT_OF_RANGE,
                                        PAPER, SINGULAR, SOURCE_CLOCK, SOURCE_COMMAND, SOURCE_ENCODERS,
                                        SOURCE_GYRO, SOURCE_IMU_ORIENTATION, SOURCE_ODOMETRY, SOURCE_VO, STAMP, VO,
                                        WHEELS)
from diffbot.jit import njit
from diffbot.kinematics import wheels_from_body


@njit
def feed(settings, state, readings, index, start, out):
    """Step readings[index[start:]] in that order, writing their estimates into out (at least as
    many rows as readings); returns (estimates written, where it stopped: the place in index of
    a mount, or index.size)."""
    s, st = settings[0], state[0]
    n_out = 0
    for i in range(start, index.size):
        r = readings[index[i]]
        if r.kind == MOUNT:
            return n_out, i
        if not from_future(s, st, r):
            n_out = step(s, st, r, out, n_out)
    return n_out, index.size


@njit
def feed_ordered(settings, state, order, waiting, readings, index, start, out, scratch):
    """As ``feed``, the readings put in stamp order first (ordering.push, release); the readings
    the order still holds stay in ``waiting``. A reading stamped from the future is rejected
    first, an unstamped one (zero, NaN) goes straight to the input checks, which reject it as
    such: neither can hold up or be mistaken for the others. scratch: a READING array of one."""
    s, st, o = settings[0], state[0], order[0]
    n_out = 0
    for i in range(start, index.size):
        r = readings[index[i]]
        if r.kind == MOUNT:
            return n_out, i
        if from_future(s, st, r):                      # before the order: its stamp would hold up the rest
            continue
        if r.kind != COMMAND and not (math.isfinite(r.stamp) and r.stamp > 0.0):
            n_out = step(s, st, r, out, n_out)         # unstamped: the input checks reject it (counted)
            continue
        if ordering.full(o):                           # the oldest goes early, to make room
            ordering.release_any(o, waiting, scratch)
            n_out = step(s, st, scratch[0], out, n_out)
        ordering.push(o, waiting, r)
        while ordering.release(o, waiting, scratch):
            n_out = step(s, st, scratch[0], out, n_out)
    return n_out, index.size


@njit
def flush(settings, state, order, waiting, out, scratch):
    """Step every reading the order holds, oldest first (the end of a bag, a shutdown)."""
    s, st, o = settings[0], state[0], order[0]
    n_out = 0
    while ordering.release_any(o, waiting, scratch):
        n_out = step(s, st, scratch[0], out, n_out)
    return n_out


@njit
def step(s, st, r, out, n_out):
    """One reading (or command) through the estimator; returns n_out, plus one when it wrote an
    estimate into out[n_out]."""
    if r.kind == COMMAND:
        command(s, st, r.v, r.omega)
        return n_out
    if not admit(s, st, r):
        return n_out
    if r.kind == WHEELS:
        made = wheels(s, st, r)
    elif r.kind == IMU:
        made = imu(s, st, r)
    elif r.kind == ODOMETRY:
        made = odometry(s, st, r)
    elif r.kind == VO:
        made = visual_odometry(s, st, r)
    else:
        made = False
    if made:
        write_estimate(s, st, out[n_out])
        return n_out + 1
    return n_out


# ----------------------------------------------------------------------------- the input checks
@njit
def from_future(s, st, r):
    """Whether sensor reading r is stamped more than s.future_tolerance (s) ahead of its arrival
    (a publisher with a wrong clock or a forged stamp); such a reading is counted (reason
    'future', under its kind) and must not be used: it would look newer than everything after
    it. A reading of unknown arrival (NaN), a command and a mount are never from the future."""
    if r.kind >= COMMAND or not stamped_ahead(s, r.stamp, r.arrival):
        return False
    st.rejected[INPUT_SOURCE[r.kind], FUTURE] += 1
    return True


@njit
def stamped_ahead(s, stamp, arrival):
    """Whether a stamp (s) is more than s.future_tolerance ahead of its arrival (s; NaN: never)."""
    return stamp - arrival > s.future_tolerance


@njit
def clock_went_back(s, st, r):
    """Whether reading r, stamped s.clock_jump_back (s) or more behind the newest stamp let in,
    shows that the clock went back: its arrival is that far behind the last arrival (ROS time
    itself went back: a restarted simulation, a bag played in a loop), or it is the
    s.clock_jump_readings-th such reading in a row (a sensor clock set back). A reading that
    shows neither is late, not a new clock."""
    st.behind += 1
    if math.isfinite(r.arrival) and math.isfinite(st.last_arrival) \
            and r.arrival < st.last_arrival - s.clock_jump_back:
        return True
    return st.behind >= s.clock_jump_readings


@njit
def admit(s, st, r):
    """Reject an unstamped reading, non-finite values and what no small ground robot does
    (counted under the reading's kind); start the estimate over when the clock went back
    (``clock_went_back``; a reading far behind without that evidence is rejected as late)."""
    source = INPUT_SOURCE[r.kind]
    stamp = r.stamp
    if not (math.isfinite(stamp) and stamp > 0.0):
        st.rejected[source, STAMP] += 1
        return False
    if r.kind == WHEELS:
        a, b, c, bound = r.left, r.right, 0.0, math.inf
    elif r.kind == IMU:
        a, b, c, bound = r.rate[0], r.rate[1], r.rate[2], s.max_rate
    elif r.kind == VO:
        a, b, c, bound = r.pose[0], r.pose[1], r.pose[2], math.inf
    else:                                   # a twist, as fractions of the limits
        a, b, c, bound = r.v / s.max_speed, r.omega / s.max_rate, 0.0, 1.0
    if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)):
        st.rejected[source, NON_FINITE] += 1
        return False
    if max(abs(a), abs(b), abs(c)) > bound:
        st.rejected[source, OUT_OF_RANGE] += 1
        return False
    if st.has_last and stamp < st.last_stamp - s.clock_jump_back:
        if not clock_went_back(s, st, r):
            st.rejected[source, LATE] += 1
            return False
        st.rejected[SOURCE_CLOCK, JUMPED_BACK] += 1
        reset(s, st)
        st.has_t = False
        st.has_reference, st.consecutive = False, 0
        st.has_last = False
    st.behind = 0
    if math.isfinite(r.arrival):
        st.last_arrival = r.arrival
    st.last_stamp = stamp if not st.has_last else max(st.last_stamp, stamp)
    st.has_last = True
    st.accepted[r.kind] += 1
    return True


@njit
def command(s, st, v, omega):
    """A velocity command (m/s, rad/s) becomes the input u = (v_r, v_l) of paper eq 7."""
    if not (math.isfinite(v) and math.isfinite(omega)):
        st.rejected[SOURCE_COMMAND, NON_FINITE] += 1
    elif abs(v) > s.max_speed or abs(omega) > s.max_rate:
        st.rejected[SOURCE_COMMAND, OUT_OF_RANGE] += 1
    elif (s.estimator == EKF and s.use_commands) or s.estimator == PAPER:
        st.command[0], st.command[1] = wheels_from_body(v, omega, s.track_width)


# --------------------------------------------------------------------------- each reading kind
@njit
def wheels(s, st, r):
    """Wheel angles: the motion since the reference reading, checked, to the estimator."""
    stamp, left, right = r.stamp, r.left, r.right
    if not st.has_reference:
        st.has_reference = True
        st.reference_stamp, st.reference_left, st.reference_right = stamp, left, right
        return False
    dt = stamp - st.reference_stamp
    if dt <= 0.0:
        st.rejected[WHEELS, JUMP_OR_STAMP] += 1
        return False
    d_left = (left - st.reference_left) * s.wheel_radius
    d_right = (right - st.reference_right) * s.wheel_radius
    if max(abs(d_left), abs(d_right)) > s.max_wheel_speed * dt:
        st.rejected[WHEELS, JUMP_OR_STAMP] += 1
        st.consecutive += 1
        if st.consecutive >= s.max_consecutive_rejections:     # a counter reset: start again here
            st.reference_stamp, st.reference_left, st.reference_right = stamp, left, right
            st.consecutive = 0
        return False
    st.consecutive = 0
    st.reference_stamp, st.reference_left, st.reference_right = stamp, left, right
    if s.estimator == DEAD_RECKONING:
        dead_reckoning.wheel_motion(s, st, stamp, dt, d_left, d_right)
        return True
    if s.estimator == GYRO_ODOMETRY:
        sensors.count_still(s, st, d_left, d_right)
        return gyro_odometry.wheel_motion(s, st, stamp, dt, d_left, d_right)
    z, R, H, angular = sensors.encoders(s, st, dt, d_left, d_right, s.n)
    if z.size == 0:
        return False
    if s.estimator == PAPER:
        supported, v_r, v_l = paper.encoder_speeds(s, d_right / dt, d_left / dt,
                                                   st.still >= s.standstill_readings)
        return fuse_paper(s, st, SOURCE_ENCODERS, stamp, z, R, supported, v_r, v_l)
    return fuse(s, st, SOURCE_ENCODERS, stamp, z, R, H, angular)


@njit
def imu(s, st, r):
    """An IMU reading: its yaw rate (the gyro) and absolute heading, through the mount."""
    if s.estimator == DEAD_RECKONING:
        return False
    rate, rate_var, yaw, yaw_var = base_reading(st.mount, r.rate, r.rate_cov, r.orientation, r.orientation_cov)
    if s.estimator == GYRO_ODOMETRY:
        return gyro_odometry.gyro(s, st, r.stamp, rate)
    made = False
    z, R, H, angular = sensors.measure(s, SOURCE_GYRO, (rate,), (rate_var,), s.n)
    if z.size:
        made = fuse_any(s, st, SOURCE_GYRO, r.stamp, z, R, H, angular)
    if math.isfinite(yaw):
        z, R, H, angular = sensors.measure(s, SOURCE_IMU_ORIENTATION, (yaw,), (yaw_var,), s.n)
        if z.size:
            made = fuse_any(s, st, SOURCE_IMU_ORIENTATION, r.stamp, z, R, H, angular) or made
    return made


@njit
def odometry(s, st, r):
    """Another base's wheel odometry: its twist (v, omega)."""
    if s.estimator == DEAD_RECKONING:
        return dead_reckoning.twist(s, st, r.stamp, r.v, r.omega)
    if s.estimator == GYRO_ODOMETRY:
        return gyro_odometry.twist(s, st, r.stamp, r.v, r.omega)
    z, R, H, angular = sensors.measure(s, SOURCE_ODOMETRY, (r.v, r.omega), (r.twist_var[0], r.twist_var[1]), s.n)
    if z.size == 0:
        return False
    return fuse_any(s, st, SOURCE_ODOMETRY, r.stamp, z, R, H, angular)


@njit
def visual_odometry(s, st, r):
    """Visual odometry: its pose change since its previous message (sensors.visual_odometry)."""
    if s.estimator == DEAD_RECKONING or s.estimator == GYRO_ODOMETRY:
        return False
    z, R, H, angular = sensors.visual_odometry(s, st, r.pose, r.pose_cov, s.n)
    if z.size == 0:
        return False
    made = fuse_any(s, st, SOURCE_VO, r.stamp, z, R, H, angular)
    sensors.visual_odometry_done(st)
    return made


# ------------------------------------------------------------------------------ the estimators
@njit
def fuse_any(s, st, source, stamp, z, R, H, angular):
    """A measurement to diffbot's EKF or the paper's filter."""
    if s.estimator == PAPER:
        return fuse_paper(s, st, source, stamp, z, R, False, 0.0, 0.0)
    return fuse(s, st, source, stamp, z, R, H, angular)


@njit
def fuse_paper(s, st, source, stamp, z, R, supported, v_r, v_l):
    """A measurement to the paper's filter (paper.take); one that is not valid is numeric."""
    if not sensors.valid(z, R):
        st.rejected[source, NUMERIC] += 1
        return False
    return paper.take(s, st, source, stamp, z, supported, v_r, v_l)


@njit
def fuse(s, st, source, stamp, z, R, H, angular):
    """diffbot's EKF: predict to the measurement's stamp, then update with the gate.

    A measurement more than s.reorder_tolerance older than the filter is rejected as late; one
    more than s.clock_jump_back older starts the filter over at its stamp. The first absolute
    heading (the IMU's orientation) sets the filter's heading. Returns whether it was fused;
    why not is counted."""
    if not sensors.valid(z, R):
        st.rejected[source, NUMERIC] += 1
        return False
    n = s.n
    x, P = st.x[:n], st.P[:n, :n]
    if not st.has_t:
        st.has_t, st.t = True, stamp
    elif st.t - stamp > s.clock_jump_back:
        reset(s, st)
        st.resets += 1
        st.t = stamp
    elif st.t - stamp > s.reorder_tolerance:
        st.rejected[source, LATE] += 1
        return False
    elif stamp > st.t:
        model.predict(s, x, P, stamp - st.t, st.command)
        st.t = stamp
    if source == SOURCE_IMU_ORIENTATION and not st.yaw_initialised:
        x[model.TH] = z[0]
        for i in range(n):
            P[model.TH, i] = P[i, model.TH] = 0.0
        P[model.TH, model.TH] = R[0, 0]
        st.yaw_initialised = True
    outcome = kalman.update(x, P, H, z, R, angular, s.gate_sigma)
    if outcome == kalman.FUSED:
        st.updates += 1
        return True
    if outcome == kalman.PARTLY:        # fused; the quantities left out are counted as gated
        st.updates += 1
        st.rejected[source, GATE] += 1
        return True
    if outcome == kalman.SINGULAR:
        st.rejected[source, SINGULAR] += 1
    elif outcome == kalman.GATED:
        st.rejected[source, GATE] += 1
    else:
        st.rejected[source, NUMERIC] += 1
    return False


@njit
def reset(s, st):
    """The estimator back to its initial state (a clock that went back)."""
    if s.estimator == PAPER:
        paper.reset(s, st)
        return
    kalman.copy_vector(st.x, s.x0)
    kalman.copy_matrix(st.P, s.P0)
    st.command[0] = st.command[1] = math.nan
    st.yaw_initialised = False
    st.v = st.omega = 0.0
    kalman.fill_matrix(st.twist_cov, 0.0)
    st.has_twist = False
    st.has_vo = False
    if s.estimator == GYRO_ODOMETRY:
        gyro_odometry.reset(st)


@njit
def write_estimate(s, st, out):
    """out (an ESTIMATE record) <- the estimator's present estimate."""
    if s.estimator == DEAD_RECKONING or s.estimator == GYRO_ODOMETRY:
        dead_reckoning.write_estimate(out, st)
    elif s.estimator == PAPER:
        paper.write_estimate(out, st, s.track_width)
    else:
        model.write_estimate(out, st.t, st.x[:s.n], st.P[:s.n, :s.n], s.turn_track_width)



# ---------------------------------------------------------------- for callers outside compiled code
@njit
def update(settings, state, source, stamp, z, R, H, angular):
    """One measurement (z, R, H, angular) of ``source`` to the estimator, as ``fuse`` or, for
    the paper's filter, ``fuse_paper`` (the encoders' z being the wheel speeds)."""
    s, st = settings[0], state[0]
    if s.estimator == PAPER:
        is_wheels = source == SOURCE_ENCODERS and z.size == 2
        return fuse_paper(s, st, source, stamp, z, R, is_wheels, z[0], z[z.size - 1])
    return fuse(s, st, source, stamp, z, R, H, angular)


@njit
def predict_to(settings, state, t):
    """diffbot's EKF predicted to time t (s); the first call only sets the time."""
    s, st = settings[0], state[0]
    if not st.has_t:
        st.has_t, st.t = True, t
    elif t > st.t:
        model.predict(s, st.x[:s.n], st.P[:s.n, :s.n], t - st.t, st.command)
        st.t = t


@njit
def stamped_ahead_of(settings, stamp, arrival):
    """``stamped_ahead`` for callers outside compiled code."""
    return stamped_ahead(settings[0], stamp, arrival)


@njit
def set_command(settings, state, v, omega):
    """``command`` for callers outside compiled code."""
    command(settings[0], state[0], v, omega)


@njit
def transition(settings, state, x, dt):
    """diffbot's motion model (model.transition) with the state's command."""
    return model.transition(settings[0], x, dt, state[0].command)


@njit
def observation_rows(settings, quantities):
    """H (m, n) of quantity codes (model.QUANTITIES)."""
    s = settings[0]
    H = np.empty((quantities.size, s.n))
    for k in range(quantities.size):
        H[k] = model.observation_row(s, quantities[k], s.n)
    return H


@njit
def write_estimate_of(settings, state, out):
    """``write_estimate`` into out[0], for callers outside compiled code."""
    write_estimate(settings[0], state[0], out[0])
