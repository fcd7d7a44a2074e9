"""The pipelines of the EKF, dead reckoning and the paper's filter over a whole recording at once,
compiled with numba (the offline replay); the estimator nodes run the same kernel batch by batch
(compiled_pipeline: the EKF and dead reckoning).

Per reading, ``Pipeline`` (the door's checks, the wheel tracker), ``FilterFusion`` and
``SensorModels`` (readings to measurements) and ``Ekf`` (time, late and reset handling) cost
tens of microseconds of Python, several times the filter's arithmetic. ``run`` does the same
steps over the tables of a bag in the order the replay feeds it (replay_order.feed_order),
calling the same compiled arithmetic (ekf_math.predict and ekf_math.fuse; dead_reckoning's
wheel_arc and move; ekf_paper.paper_step) and the same formulas (encoder_variances, rotated_variance, the mount's z
row), with every number taken from a ``Pipeline`` built as usual. The classes are the
reference: test/test_replay_batch.py holds the two to the same estimates and the same rejection
counts.

It takes the configurations the replay meets (``supports``): the EKF fusing encoders and the
gyro, without the IMU's absolute yaw, dead reckoning on wheel readings, and the paper's filter
where the encoders give it both wheel speeds (or both body speeds). A reading the
classes would refuse with an exception (a measurement that is not finite) stops it: ``run`` then
returns None and the replay takes the classes' path.
"""
from __future__ import annotations

import math
from typing import NamedTuple, Optional

import numpy as np
from diffbot.jit import njit

from diffbot.estimation import ekf_math
from diffbot.estimation.dead_reckoning import DeadReckoning, move, wheel_arc
from diffbot.estimation.imu_mount import ImuMount, base_yaw_rate, rotated_variance
from diffbot.estimation.pipeline import MAX_RATE, MAX_SPEED, FilterFusion, Pipeline
from diffbot.estimation.ekf import Ekf
from diffbot.estimation.ekf_paper import CLOCK_JUMP_BACK as PAPER_CLOCK_JUMP_BACK, COURSE_FRAME_OFFSET, PaperEkf, \
    gyro_gain, paper_step
from diffbot.estimation.sensors import encoder_variances
from diffbot.kinematics import body_from_wheels, wheels_from_body
from diffbot.replay_order import COMMAND, IMU, MOUNT, WHEELS

#: The rejections counted, by the classes' keys (their order is the counts array's).
REASONS = ('wheels/stamp', 'wheels/non_finite', 'imu/stamp', 'imu/non_finite', 'imu/out_of_range',
           'clock/jumped_back', 'wheels/jump_or_stamp', 'command/non_finite', 'command/out_of_range',
           'encoders/late', 'encoders/singular', 'encoders/gate', 'encoders/numeric',
           'gyro/late', 'gyro/singular', 'gyro/gate', 'gyro/numeric')
(WHEELS_STAMP, WHEELS_NON_FINITE, IMU_STAMP, IMU_NON_FINITE, IMU_OUT_OF_RANGE, CLOCK_JUMPED_BACK,
 WHEELS_JUMP, COMMAND_NON_FINITE, COMMAND_OUT_OF_RANGE, ENCODERS_LATE, GYRO_LATE) = (
    0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 13)
N_REASONS = len(REASONS)
#: After the rejections, the counts array holds the readings the door let in (Pipeline.stats.accepted).
ACCEPTED = ('wheels', 'imu')
ACCEPTED_WHEELS, ACCEPTED_IMU = N_REASONS, N_REASONS + 1
N_COUNTS = N_REASONS + len(ACCEPTED)
# a source's late count, then its ekf_math outcomes SINGULAR, GATED, NUMERIC (1, 2, 3) after it
assert (ekf_math.SINGULAR, ekf_math.GATED, ekf_math.NUMERIC) == (1, 2, 3)

#: Columns of the estimates ``run`` returns (replay.EstimateTrack's).
ESTIMATE_COLUMNS = ('t', 'x', 'y', 'theta', 'var_x', 'var_y', 'var_theta')

#: Dead reckoning's full rows (``_run``'s ``full``) add the twist of the motion after t, x, P:
#: v, omega and its covariance (DeadReckoning.on_wheel_motion's).
TWIST_COLUMNS = 6

#: The kernel's running state besides x and P, the entries of its ``state`` array (booleans as
#: 0 or 1): where a call leaves off, the next goes on (the compiled pipeline of the nodes).
STATE = ('has_t', 't', 'command_right', 'command_left', 'z_row_x', 'z_row_y', 'z_row_z', 'has_last',
         'last_stamp', 'has_ref', 'ref_stamp', 'ref_left', 'ref_right', 'consecutive', 'still',
         'paper_has_encoders', 'paper_right', 'paper_left', 'paper_has_gyro', 'paper_gyro')
COMMAND_AT, Z_ROW_AT, PAPER_AT = STATE.index('command_right'), STATE.index('z_row_x'), STATE.index('paper_has_encoders')


#: Setup.estimator
EKF, DEAD_RECKONING, PAPER = 0, 1, 2


class Setup(NamedTuple):
    """Everything the kernel reads, taken from a Pipeline (units as there). Dead reckoning's
    state is its pose, the paper filter's its eq 6 state; each reads its own fields of these
    and the door's (the paper's filter also the sensor models')."""
    estimator: int                 # EKF, DEAD_RECKONING or PAPER
    x0: np.ndarray                 # (n,) the initial state
    P0: np.ndarray                 # (n, n) its initial covariance
    model: np.ndarray              # ekf_math.MODEL_PARAMETERS
    max_prediction_step: float
    gate_sigma: float
    reorder_tolerance: float
    filter_clock_jump_back: float
    use_commands: bool
    door_clock_jump_back: float    # the Pipeline's
    track_width: float             # m, geometric: commands to wheel speeds
    wheel_radius: float
    max_wheel_speed: float
    max_consecutive_rejections: int
    metres_per_count: float
    turn_track_width: float        # m, the sensor models'
    turn_slip_fraction: float
    encoder_floor: np.ndarray      # (4,)
    standstill_readings: int
    standstill_variance: float
    encoders_fused: bool
    encoder_positions: np.ndarray  # int, among (v_right, v_left, v, omega)
    encoder_fallback: np.ndarray
    H_encoders: np.ndarray
    H_standstill: np.ndarray
    gyro_fused: bool
    gyro_use_message_covariance: bool
    gyro_fallback: float
    H_gyro: np.ndarray
    z_row: np.ndarray              # (3,) the configured mount's
    arc_matrix: np.ndarray         # dead reckoning's (ds, dtheta) from (d_r, d_l)
    right_variance_per_metre: float
    left_variance_per_metre: float
    paper_period: float            # s, PaperEkfConfig's
    paper_l: float                 # m
    paper_process_noise: float
    paper_encoder_variance: float
    paper_gyro_variance: float
    paper_gyro_gain: float         # ekf_paper.gyro_gain
    paper_encoders_as_body: bool   # the encoders fuse v and omega, not the wheel speeds


def supports(pipeline: Pipeline) -> bool:
    """Whether ``run`` computes what this pipeline would: the EKF without absolute yaw, or dead
    reckoning (on wheel readings: the replay's compiled path reads no odometry)."""
    estimator = pipeline.estimator
    if isinstance(estimator, DeadReckoning):
        return True
    if not isinstance(estimator, FilterFusion):
        return False
    selections = estimator.sensors.selections()
    if selections['imu_orientation'] is not None:
        return False
    if isinstance(estimator.filter, PaperEkf):
        encoders = selections['encoders']
        return encoders is None or _paper_encoders(encoders.quantities) is not None
    return isinstance(estimator.filter, Ekf)


def _paper_encoders(quantities: tuple) -> Optional[str]:
    """What PaperEkf.update takes of the encoders' fused quantities: 'wheels' (v_right and
    v_left), else 'body' (v and omega); None for neither pair (it counts them unsupported)."""
    if {'v_right', 'v_left'} <= set(quantities):
        return 'wheels'
    return 'body' if {'v', 'omega'} <= set(quantities) else None


def setup(pipeline: Pipeline) -> Setup:
    """The kernel's numbers, from a freshly made Pipeline for which ``supports`` holds."""
    geometry = pipeline.geometry
    door = dict(door_clock_jump_back=float(pipeline.clock_jump_back), track_width=float(geometry.track_width),
                wheel_radius=float(geometry.wheel_radius), max_wheel_speed=float(geometry.max_wheel_speed),
                max_consecutive_rejections=int(pipeline.tracker.max_consecutive_rejections),
                metres_per_count=float(geometry.metres_per_count), z_row=np.array(pipeline.mount.z_row, dtype=float))
    if isinstance(pipeline.estimator, DeadReckoning):
        dr = pipeline.estimator
        p, c = dr.initial_pose, dr.config
        return _UNUSED._replace(
            estimator=DEAD_RECKONING, x0=np.array([p.x, p.y, p.theta], dtype=float), P0=np.zeros((3, 3)),
            arc_matrix=np.array(dr.arc_matrix, dtype=float), right_variance_per_metre=float(c.right_variance_per_metre),
            left_variance_per_metre=float(c.left_variance_per_metre), **door)
    filt, sensors = pipeline.estimator.filter, pipeline.estimator.sensors
    sc = sensors.config
    selections = sensors.selections()
    enc, gyro = selections['encoders'], selections['gyro']
    models = dict(turn_track_width=float(sensors.turn_track_width), turn_slip_fraction=float(sc.turn_slip_fraction),
                  encoder_floor=np.array(sensors.encoder_floor, dtype=float),
                  standstill_readings=int(sc.standstill_readings), standstill_variance=float(sc.standstill_variance),
                  encoders_fused=enc is not None, encoder_positions=np.array(enc.positions if enc else (), dtype=np.int64),
                  encoder_fallback=np.array(enc.fallback if enc else (), dtype=float), gyro_fused=gyro is not None,
                  gyro_use_message_covariance=bool(gyro and gyro.use_message_covariance),
                  gyro_fallback=float(gyro.fallback[0]) if gyro else 1.0)
    if isinstance(filt, PaperEkf):
        c = filt.config
        return _UNUSED._replace(
            estimator=PAPER, x0=filt.x.copy(), P0=filt.P.copy(), paper_period=float(c.period), paper_l=float(filt.l),
            paper_process_noise=float(c.process_noise), paper_encoder_variance=float(c.encoder_variance),
            paper_gyro_variance=float(c.gyro_variance), paper_gyro_gain=float(gyro_gain(c, filt.l)),
            paper_encoders_as_body=bool(enc) and _paper_encoders(enc.quantities) == 'body', **models, **door)
    c = filt.config
    none = np.zeros((0, filt.n))
    return _UNUSED._replace(
        estimator=EKF, x0=filt.x.copy(), P0=filt.P.copy(), model=np.array(filt.model, dtype=float),
        max_prediction_step=float(c.max_prediction_step), gate_sigma=float(c.gate_sigma),
        reorder_tolerance=float(c.reorder_tolerance), filter_clock_jump_back=float(c.clock_jump_back),
        use_commands=bool(c.use_commands), H_encoders=filt.observation(enc.quantities)[0] if enc else none,
        H_standstill=filt.observation(selections['standstill'].quantities)[0],
        H_gyro=filt.observation(gyro.quantities)[0] if gyro else none, **models, **door)


#: The fields an estimator does not read (the door's are set per pipeline).
_UNUSED = Setup(
    estimator=EKF, x0=np.zeros(0), P0=np.zeros((0, 0)), model=np.zeros(5), max_prediction_step=1.0, gate_sigma=0.0,
    reorder_tolerance=0.0, filter_clock_jump_back=0.0, use_commands=False, door_clock_jump_back=0.0,
    track_width=0.0, wheel_radius=0.0, max_wheel_speed=0.0, max_consecutive_rejections=0, metres_per_count=0.0,
    turn_track_width=1.0, turn_slip_fraction=0.0, encoder_floor=np.zeros(4), standstill_readings=1,
    standstill_variance=1.0, encoders_fused=False, encoder_positions=np.zeros(0, np.int64),
    encoder_fallback=np.zeros(0), H_encoders=np.zeros((0, 3)), H_standstill=np.zeros((0, 3)), gyro_fused=False,
    gyro_use_message_covariance=False, gyro_fallback=1.0, H_gyro=np.zeros((0, 3)), z_row=np.zeros(3),
    arc_matrix=np.zeros((2, 2)), right_variance_per_metre=0.0, left_variance_per_metre=0.0, paper_period=1.0,
    paper_l=1.0, paper_process_noise=0.0, paper_encoder_variance=1.0, paper_gyro_variance=1.0, paper_gyro_gain=0.0,
    paper_encoders_as_body=False)


def run(pipeline: Pipeline, order: np.ndarray, code: np.ndarray, row: np.ndarray, tables: dict,
        mounts: Optional[np.ndarray] = None) -> Optional[tuple[np.ndarray, dict]]:
    """The estimates (rows of ESTIMATE_COLUMNS) and the rejections (by REASONS key, the nonzero
    ones) of feeding the items ``order`` (indices into code and row, bag_columns.BagColumns's)
    to ``pipeline``; None where a reading would make the classes raise. mounts: (k, 3) z rows
    of the mount table's rows (ImuMount.z_row)."""
    mounts = np.zeros((0, 3)) if mounts is None else mounts
    s = setup(pipeline)
    counts = np.zeros(N_COUNTS, np.int64)
    estimates = np.empty((order.size, estimate_width(s, False)))
    n_estimates, stopped_at = _run(
        order, code, row, tables['wheels'], tables['imu'], tables['cmd_vel'], mounts, *pack(s),
        s.x0.copy(), s.P0.copy(), initial_state(s), counts, False, True, estimates)
    if stopped_at >= 0:
        return None
    return estimates[:n_estimates], rejections(counts)


def estimate_width(s: Setup, full: bool) -> int:
    """Columns of the kernel's estimates: ESTIMATE_COLUMNS, or with ``full`` t, x and P
    flattened, and for dead reckoning its twist (TWIST_COLUMNS)."""
    if not full:
        return len(ESTIMATE_COLUMNS)
    n = s.x0.size
    return 1 + n + n * n + (TWIST_COLUMNS if s.estimator == DEAD_RECKONING else 0)


def pack(s: Setup) -> tuple[np.ndarray, np.ndarray]:
    """The Setup as two flat arrays, (floats, ints), which ``_unpack`` turns back into it inside
    the kernel: a call that unboxes two arrays costs less to enter than one that unboxes a tuple
    of 40 fields, 14 of them arrays (docs/performance.md). ints starts with three entries a
    field, in Setup's order: where its values start (in floats for floats, in ints for integers
    and booleans) and its shape (1, 1 for a number; rows, 1 for a vector)."""
    start = 3 * len(s)              # the integers follow the header
    header, floats, integers = [], [], []
    for value in s:
        array = np.asarray(value)
        is_float = array.dtype.kind == 'f'
        rows, cols = (array.shape + (1, 1))[:2] if array.ndim else (1, 1)
        header += [len(floats) if is_float else start + len(integers), rows, cols]
        (floats if is_float else integers).extend(array.ravel().tolist())
    return np.array(floats, dtype=float), np.array(header + integers, dtype=np.int64)


@njit
def _unpack(f, i):
    """The Setup ``pack`` made f and i of (k: a field's position in Setup)."""
    return Setup(
        estimator=_int(i, 0), x0=_vector(f, i, 1), P0=_matrix(f, i, 2), model=_vector(f, i, 3),
        max_prediction_step=_float(f, i, 4), gate_sigma=_float(f, i, 5), reorder_tolerance=_float(f, i, 6),
        filter_clock_jump_back=_float(f, i, 7), use_commands=_bool(i, 8), door_clock_jump_back=_float(f, i, 9),
        track_width=_float(f, i, 10), wheel_radius=_float(f, i, 11), max_wheel_speed=_float(f, i, 12),
        max_consecutive_rejections=_int(i, 13), metres_per_count=_float(f, i, 14),
        turn_track_width=_float(f, i, 15), turn_slip_fraction=_float(f, i, 16), encoder_floor=_vector(f, i, 17),
        standstill_readings=_int(i, 18), standstill_variance=_float(f, i, 19), encoders_fused=_bool(i, 20),
        encoder_positions=_vector(i, i, 21), encoder_fallback=_vector(f, i, 22), H_encoders=_matrix(f, i, 23),
        H_standstill=_matrix(f, i, 24), gyro_fused=_bool(i, 25), gyro_use_message_covariance=_bool(i, 26),
        gyro_fallback=_float(f, i, 27), H_gyro=_matrix(f, i, 28), z_row=_vector(f, i, 29),
        arc_matrix=_matrix(f, i, 30), right_variance_per_metre=_float(f, i, 31),
        left_variance_per_metre=_float(f, i, 32), paper_period=_float(f, i, 33), paper_l=_float(f, i, 34),
        paper_process_noise=_float(f, i, 35), paper_encoder_variance=_float(f, i, 36),
        paper_gyro_variance=_float(f, i, 37), paper_gyro_gain=_float(f, i, 38),
        paper_encoders_as_body=_bool(i, 39))


@njit
def _float(f, i, k):
    return f[i[3 * k]]


@njit
def _int(i, k):
    return i[i[3 * k]]


@njit
def _bool(i, k):
    return i[i[3 * k]] != 0


@njit
def _vector(values, i, k):
    return values[i[3 * k]:i[3 * k] + i[3 * k + 1]]


@njit
def _matrix(f, i, k):
    at, rows, cols = i[3 * k], i[3 * k + 1], i[3 * k + 2]
    return f[at:at + rows * cols].reshape(rows, cols)


def initial_state(s: Setup) -> np.ndarray:
    """The kernel's ``state`` (STATE) before the first reading: no time, no command (the
    paper's filter: a command of zero), the configured mount."""
    state = np.zeros(len(STATE))
    state[COMMAND_AT:COMMAND_AT + 2] = 0.0 if s.estimator == PAPER else math.nan
    state[Z_ROW_AT:Z_ROW_AT + 3] = s.z_row
    return state


def rejections(counts: np.ndarray) -> dict:
    """The nonzero rejection counts of a counts array, by REASONS key."""
    return {k: int(n) for k, n in zip(REASONS, counts[:N_REASONS].tolist()) if n}


def mount_rows(quaternions: np.ndarray) -> np.ndarray:
    """(k, 3): the z row of each mount (x, y, z, w), as the replay applies them."""
    return np.array([ImuMount.from_quaternion(q).z_row for q in quaternions.tolist()], dtype=float).reshape(-1, 3)


@njit
def _measure(values, variances, positions, fallback):
    """_Selection.measurement: the fused quantities of ``values`` (a tuple of the offered ones)
    and their variances (the computed one of ``variances`` where finite and positive, else the
    fallback); (z, R, valid) where valid is the Measurement's own check (finite, R positive
    definite)."""
    m = positions.size
    z = np.empty(m)
    R = np.zeros((m, m))
    valid = True
    for k in range(m):
        var = variances[positions[k]]
        z[k] = values[positions[k]]
        R[k, k] = var if math.isfinite(var) and var > 0 else fallback[k]
        valid = valid and math.isfinite(z[k]) and math.isfinite(R[k, k]) and R[k, k] > 0.0
    if m == 2:
        valid = valid and R[0, 0] * R[1, 1] > 0.0
    return z, R, valid


@njit
def _run(order, code, row, wheels, imu, commands, mounts, setup_floats, setup_ints, x, P, state, counts, full,
         stop, estimates):
    """Feed the items ``order`` from the state (x, P, state, counts: updated in place) on,
    writing the estimates into ``estimates`` (rows of estimate_width(full) columns, at least
    order.size of them); how many, and with ``stop`` the position in ``order`` of a reading
    whose measurement is not finite, where the call ended (the classes would raise; -1: none).
    Without ``stop`` such a reading is counted as its source's numeric rejection and the call
    goes on. setup_floats, setup_ints: pack(Setup)."""
    s = _unpack(setup_floats, setup_ints)
    has_t, t = state[0] != 0.0, state[1]               # Ekf.t (None: has_t False)
    command = state[COMMAND_AT:COMMAND_AT + 2]         # views: written through to state
    z_row = state[Z_ROW_AT:Z_ROW_AT + 3]
    has_last, last_stamp = state[7] != 0.0, state[8]   # Pipeline._last_stamp
    has_ref, ref_stamp, ref_left, ref_right = state[9] != 0.0, state[10], state[11], state[12]   # WheelMotionTracker._ref
    consecutive = int(state[13])
    still = int(state[14])                             # SensorModels._still_readings
    paper_encoders = state[PAPER_AT + 1:PAPER_AT + 3]  # PaperEkf._enc, _gyro (flags before each)
    paper_gyro = state[PAPER_AT + 4:PAPER_AT + 5]
    n_estimates = 0
    stopped_at = -1
    gyro_position = np.zeros(1, np.int64)
    gyro_fallback = np.array([s.gyro_fallback])
    still_positions = np.array([0, 1])
    still_fallback = np.array([s.standstill_variance, s.standstill_variance])
    no_angles = np.zeros(4, np.bool_)
    for i in range(order.size):
        kind, r = code[order[i]], row[order[i]]
        if kind == MOUNT:
            z_row[:] = mounts[r]
            continue
        if kind == COMMAND:                            # Pipeline.command, Ekf.set_command
            v, omega = commands[r, 1], commands[r, 2]
            if not (math.isfinite(v) and math.isfinite(omega)):
                counts[COMMAND_NON_FINITE] += 1
            elif abs(v) > MAX_SPEED or abs(omega) > MAX_RATE:
                counts[COMMAND_OUT_OF_RANGE] += 1
            elif (s.estimator == EKF and s.use_commands) or s.estimator == PAPER:
                command[0], command[1] = wheels_from_body(v, omega, s.track_width)
            continue
        if kind != WHEELS and kind != IMU:
            continue
        # Pipeline._admit
        table = wheels if kind == WHEELS else imu
        stamp = table[r, 0]
        first = WHEELS_STAMP if kind == WHEELS else IMU_STAMP
        if not (math.isfinite(stamp) and stamp > 0.0):
            counts[first] += 1
            continue
        a, b = table[r, 1], table[r, 2]                 # wheels: left, right; IMU: wx, wy (and wz)
        c = table[r, 3] if kind == IMU else 0.0
        if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)):
            counts[first + 1] += 1
            continue
        if kind == IMU and max(abs(a), abs(b), abs(c)) > MAX_RATE:
            counts[IMU_OUT_OF_RANGE] += 1
            continue
        if has_last and stamp < last_stamp - s.door_clock_jump_back:
            counts[CLOCK_JUMPED_BACK] += 1
            _reset(s, x, P, state)                     # the estimator's reset(None)
            has_t = False
            has_ref, consecutive = False, 0            # WheelMotionTracker.reset
            has_last = False
        last_stamp = stamp if not has_last else max(last_stamp, stamp)
        has_last = True
        counts[ACCEPTED_WHEELS if kind == WHEELS else ACCEPTED_IMU] += 1

        if kind == WHEELS:                             # WheelMotionTracker.update
            left, right = a, b
            if not has_ref:
                has_ref, ref_stamp, ref_left, ref_right = True, stamp, left, right
                continue
            dt = stamp - ref_stamp
            if dt <= 0.0:
                counts[WHEELS_JUMP] += 1
                continue
            d_left, d_right = (left - ref_left) * s.wheel_radius, (right - ref_right) * s.wheel_radius
            if max(abs(d_left), abs(d_right)) > s.max_wheel_speed * dt:
                counts[WHEELS_JUMP] += 1
                consecutive += 1
                if consecutive >= s.max_consecutive_rejections:
                    ref_stamp, ref_left, ref_right = stamp, left, right
                    consecutive = 0
                continue
            consecutive = 0
            ref_stamp, ref_left, ref_right = stamp, left, right
            if s.estimator == DEAD_RECKONING:          # DeadReckoning.on_wheel_motion
                ds, dth, Q_arc = wheel_arc(d_right, d_left, s.arc_matrix, s.right_variance_per_metre,
                                           s.left_variance_per_metre)
                move(x, P, ds, dth, Q_arc)
                has_t, t = True, stamp
                n_estimates = _record(estimates, n_estimates, t, x, P, full)
                if full:                               # the motion's twist, as the class keeps it
                    e, k = estimates[n_estimates - 1], 1 + x.size + x.size * x.size
                    e[k], e[k + 1] = ds / dt, dth / dt
                    e[k + 2:k + 6] = (Q_arc / (dt * dt)).ravel()
                continue
            # SensorModels.encoders
            half_count = 0.5 * s.metres_per_count
            still = 0 if abs(d_left) > half_count or abs(d_right) > half_count else still + 1
            v_r, v_l = d_right / dt, d_left / dt
            v, omega = body_from_wheels(v_r, v_l, s.turn_track_width)
            quantities = (v_r, v_l, v, omega)
            if still >= s.standstill_readings:
                z, R, valid = _measure(quantities, (math.nan, math.nan, math.nan, math.nan), still_positions, still_fallback)
                H = s.H_standstill
            elif s.encoders_fused:
                variances = encoder_variances(v_r, v_l, dt, s.turn_track_width, s.metres_per_count,
                                              s.turn_slip_fraction, s.encoder_floor)
                z, R, valid = _measure(quantities, variances, s.encoder_positions, s.encoder_fallback)
                H = s.H_encoders
            else:
                continue
            late = ENCODERS_LATE
        else:                                          # ImuMount.to_base, SensorModels.gyro
            if s.estimator == DEAD_RECKONING or not s.gyro_fused:
                continue
            rate = base_yaw_rate(z_row, a, b, c)
            rate_var = rotated_variance(imu[r, 4:13], z_row) if s.gyro_use_message_covariance else math.nan
            z, R, valid = _measure((rate,), (rate_var,), gyro_position, gyro_fallback)
            H = s.H_gyro
            late = GYRO_LATE
        if not valid:
            if stop:
                stopped_at = i
                break
            counts[late + ekf_math.NUMERIC] += 1
            continue
        if s.estimator == PAPER:                       # PaperEkf.update
            if not has_t:
                has_t, t = True, stamp
            if stamp < t - PAPER_CLOCK_JUMP_BACK:
                _reset(s, x, P, state)                 # PaperEkf.reset(stamp)
                t = stamp
            if kind == IMU:
                state[PAPER_AT + 3], paper_gyro[0] = 1.0, z[0]
            elif s.paper_encoders_as_body and still < s.standstill_readings:    # v and omega fused
                state[PAPER_AT] = 1.0
                paper_encoders[0], paper_encoders[1] = wheels_from_body(v, omega, s.track_width)
            else:                                      # the wheel speeds fused, or the standstill's
                state[PAPER_AT], paper_encoders[0], paper_encoders[1] = 1.0, v_r, v_l
            while stamp >= t + s.paper_period:
                paper_step(x, P, command, paper_encoders if state[PAPER_AT] else paper_encoders[:0],
                           paper_gyro if state[PAPER_AT + 3] else paper_gyro[:0], s.paper_period, s.paper_l,
                           s.paper_process_noise, s.paper_encoder_variance, s.paper_gyro_variance,
                           s.paper_gyro_gain)
                t += s.paper_period
            n_estimates = _record(estimates, n_estimates, t, x, P, False)
            estimates[n_estimates - 1, 3] += COURSE_FRAME_OFFSET    # PaperEkf.estimate: REP-103's heading
            continue
        # Ekf.update: _advance_to, then fuse
        if not has_t:
            has_t, t = True, stamp
        elif t - stamp > s.filter_clock_jump_back:
            _reset(s, x, P, state)                     # Ekf.reset(stamp)
            t = stamp
        elif t - stamp > s.reorder_tolerance:
            counts[late] += 1
            continue
        elif stamp > t:
            ekf_math.predict(x, P, stamp - t, s.max_prediction_step, command, s.model)
            t = stamp
        outcome = ekf_math.fuse(x, P, H, z, R, no_angles[:z.size], s.gate_sigma)
        if outcome != ekf_math.FUSED:
            counts[late + outcome] += 1
            continue
        n_estimates = _record(estimates, n_estimates, t, x, P, full)
    state[0], state[1], state[7], state[8] = has_t, t, has_last, last_stamp
    state[9], state[10], state[11], state[12] = has_ref, ref_stamp, ref_left, ref_right
    state[13], state[14] = consecutive, still
    return n_estimates, stopped_at


@njit
def _reset(s, x, P, state):
    """An estimator's reset (Ekf, PaperEkf, DeadReckoning): the initial state, no command (the
    paper's filter: a command of zero), no encoder or gyro reading kept by the paper's filter."""
    x[:], P[:, :] = s.x0, s.P0
    state[COMMAND_AT:COMMAND_AT + 2] = 0.0 if s.estimator == PAPER else math.nan
    state[PAPER_AT], state[PAPER_AT + 3] = 0.0, 0.0


@njit
def _record(estimates, n_estimates, t, x, P, full):
    """Write the estimate at row n_estimates (ESTIMATE_COLUMNS, or with ``full`` t, x, P
    flattened); returns the next row."""
    e = estimates[n_estimates]
    if full:
        n = x.size
        e[0] = t
        e[1:1 + n] = x
        e[1 + n:1 + n + n * n] = P.ravel()
    else:
        e[0], e[1], e[2], e[3], e[4], e[5], e[6] = t, x[0], x[1], x[2], P[0, 0], P[1, 1], P[2, 2]
    return n_estimates + 1


def compile_all() -> None:
    """Compile (or load from numba's cache) the kernel (scripts/setup.sh runs it once)."""
    from diffbot.estimation.pipeline import make_pipeline
    tables = {'wheels': np.array([[1.0, 0.0, 0.0], [1.01, 0.001, 0.001]]), 'cmd_vel': np.array([[1.0, 0.1, 0.0]]),
              'imu': np.array([[1.005, 0.0, 0.0, 0.1] + [math.nan] * 9])}
    code = np.array([WHEELS, IMU, COMMAND, WHEELS, MOUNT])
    for name in ('ekf', 'dead_reckoning', 'ekf_paper'):
        run(make_pipeline(name), np.arange(5), code, np.array([0, 0, 0, 1, 0]), tables, np.array([[0.0, 0.0, 1.0]]))
    from diffbot.estimation.compiled_pipeline import CompiledPipeline
    CompiledPipeline(make_pipeline('ekf'))             # the nodes' call
