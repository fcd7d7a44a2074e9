"""The named records the compiled estimation code reads and writes: readings, estimates, rejections.

Every sensor reading, command and IMU mount is one ``READING`` (a numpy structured dtype), whatever
its kind: the fields a kind does not use stay NaN. An estimator's output is one ``ESTIMATE`` per
estimate it makes. Rejections are counted in a table of sources by reasons whose names are
``SOURCES`` and ``REASONS`` (``rejection_counts`` gives them as ``'source/reason'`` keys, the names
the nodes' diagnostics and the replay's metrics.json use).

Frames and units (REP-103): stamps s; wheel angles rad, forward positive; IMU rates rad/s in the
IMU's own frame (REP-145), orientation a quaternion (x, y, z, w) of the IMU frame in its world
frame; twists in base_link, m/s and rad/s; poses in the sensor's odometry frame, m and rad.
"""
from __future__ import annotations

from typing import Optional

import numpy as np

from diffbot.types import BodyTwist, Estimate, ImuSample, WheelAngles

#: Reading kinds, by their code (a READING's ``kind``). The sensor streams come first, in the
#: stamp ordering's tie-breaking order; then commands (stamped on arrival) and IMU mounts.
KINDS = ('wheels', 'imu', 'odometry', 'vo', 'cmd_vel', 'mount')
WHEELS, IMU, ODOMETRY, VO, COMMAND, MOUNT = range(len(KINDS))
#: The kinds that are sensor streams (ordered by their stamps).
SENSOR_KINDS = KINDS[:COMMAND]

READING = np.dtype([
    ('kind', np.int64),                  # KINDS
    ('stamp', np.float64),               # s: the header's stamp; a command's or a mount's arrival
    ('left', np.float64),                # wheels: rad
    ('right', np.float64),
    ('rate', np.float64, 3),             # imu: angular velocity, rad/s, in the IMU's frame
    ('rate_cov', np.float64, 9),         # imu: its covariance row by row, (rad/s)^2; NaN: none
    ('orientation', np.float64, 4),      # imu: quaternion (x, y, z, w), NaN: none; mount: base_link -> IMU
    ('orientation_cov', np.float64, 9),  # imu: rad^2 about the world axes; NaN: none
    ('v', np.float64),                   # odometry, cmd_vel: forward speed, m/s
    ('omega', np.float64),               # odometry, cmd_vel: yaw rate, rad/s
    ('twist_var', np.float64, 2),        # odometry: variances of v and omega; NaN: unknown
    ('pose', np.float64, 3),             # odometry, vo: x, y (m), yaw (rad) in the sensor's own frame
    ('pose_cov', np.float64, (3, 3)),    # odometry, vo: covariance of the pose; NaN: unknown
    ('arrival', np.float64),             # s, ROS time of receipt (a node's clock, a bag's record time); NaN: unknown
])

ESTIMATE = np.dtype([
    ('stamp', np.float64),               # s
    ('x', np.float64), ('y', np.float64),   # m, in odom
    ('theta', np.float64),               # rad, continuous
    ('v', np.float64), ('omega', np.float64),   # m/s, rad/s, in base_link
    ('pose_cov', np.float64, (3, 3)),    # of (x, y, theta)
    ('twist_cov', np.float64, (2, 2)),   # of (v, omega)
])

#: Where a rejected reading or measurement came from: the input checks of each reading kind, the clock,
#: the stamp ordering, and the sensors as the filter sees them.
SOURCES = ('wheels', 'imu', 'odometry', 'vo', 'command', 'clock', 'order', 'encoders', 'gyro', 'imu_orientation')
(SOURCE_WHEELS, SOURCE_IMU, SOURCE_ODOMETRY, SOURCE_VO, SOURCE_COMMAND, SOURCE_CLOCK, SOURCE_ORDER, SOURCE_ENCODERS,
 SOURCE_GYRO, SOURCE_IMU_ORIENTATION) = range(len(SOURCES))
#: The source of each reading kind's input checks, by kind (a mount has none).
INPUT_SOURCE = (SOURCE_WHEELS, SOURCE_IMU, SOURCE_ODOMETRY, SOURCE_VO, SOURCE_COMMAND)

#: Why it was rejected.
REASONS = ('stamp', 'non_finite', 'out_of_range', 'jump_or_stamp', 'jumped_back', 'late', 'singular',
           'gate', 'numeric', 'gap', 'unsupported', 'out_of_order', 'future')
(STAMP, NON_FINITE, OUT_OF_RANGE, JUMP_OR_STAMP, JUMPED_BACK, LATE, SINGULAR, GATE, NUMERIC, GAP,
 UNSUPPORTED, OUT_OF_ORDER, FUTURE) = range(len(REASONS))

#: The input checks' own reasons, as opposed to the estimator's.
INPUT_CHECK_KEYS = frozenset(['wheels/stamp', 'wheels/non_finite', 'imu/stamp', 'imu/non_finite', 'imu/out_of_range',
                       'odometry/stamp', 'odometry/non_finite', 'odometry/out_of_range', 'vo/stamp',
                       'vo/non_finite', 'clock/jumped_back', 'wheels/jump_or_stamp', 'command/non_finite',
                       'command/out_of_range', 'wheels/future', 'imu/future', 'odometry/future',
                       'vo/future'])


#: Estimators, by their code (SETTINGS ``estimator``).
ESTIMATORS = ('ekf', 'dead_reckoning', 'ekf_paper', 'gyro_odometry')
EKF, DEAD_RECKONING, PAPER, GYRO_ODOMETRY = range(len(ESTIMATORS))

#: The most quantities one sensor offers (SETTINGS ``fused`` and ``fallback`` have this many columns).
MAX_QUANTITIES = 4

#: The configuration as the compiled code reads it (diffbot.estimation.settings builds it from
#: config/estimation.yaml and config/robot.yaml). Units as there.
SETTINGS = np.dtype([
    ('estimator', np.int64),             # ESTIMATORS
    ('n', np.int64),                     # size of the state x: 6 or 5 (EKF), 3 (dead reckoning, gyro
                                         # odometry), 5 (paper)
    ('x0', np.float64, 6),               # initial state (first n used)
    ('P0', np.float64, (6, 6)),          # its covariance (first n x n used)
    # the input checks: what a reading must be to be let in
    ('max_speed', np.float64),           # m/s, body or wheel
    ('max_rate', np.float64),            # rad/s, body yaw rate
    ('clock_jump_back', np.float64),     # s: a stamp this far behind the newest means the clock went back,
    ('clock_jump_readings', np.int64),   # if ROS time (the arrivals) went back too, or this many readings in a row say so
    ('future_tolerance', np.float64),    # s a stamp may be ahead of its arrival; a reading further ahead is rejected
    # the robot
    ('track_width', np.float64),         # m, geometric: commands to wheel speeds
    ('wheel_radius', np.float64),        # m
    ('max_wheel_speed', np.float64),     # m/s: a faster encoder step is a glitch
    ('max_consecutive_rejections', np.int64),   # encoder glitches in a row that mean a counter reset
    ('metres_per_count', np.float64),    # m of ground per encoder count
    # the EKF (diffbot.estimation.model)
    ('turn_track_width', np.float64),    # m, W_eff: the body's turn rate is (v_r - v_l) / W_eff
    ('command_time_constant', np.float64),   # s
    ('wheel_slip_variance_per_metre', np.float64),   # m^2 per m rolled
    ('wheel_speed_noise', np.float64),   # (m/s)^2 per s
    ('bias_random_walk', np.float64),    # (rad/s)^2 per s
    ('max_prediction_step', np.float64),   # s
    ('gate_sigma', np.float64),          # Mahalanobis gate; 0: none
    ('reorder_tolerance', np.float64),   # s a measurement may be older than the filter
    ('use_commands', np.bool_),
    # the sensor models (diffbot.estimation.sensors), per source (SOURCES rows)
    ('fused', np.uint8, (len(SOURCES), MAX_QUANTITIES)),      # 1: that offered quantity is fused
    ('fallback', np.float64, (len(SOURCES), MAX_QUANTITIES)),  # their variances without a valid one
    ('message_covariance', np.uint8, len(SOURCES)),   # 1: use the message's own variances where valid
    ('encoder_floor', np.float64, MAX_QUANTITIES),   # added to the encoders' computed variances
    ('turn_slip_fraction', np.float64),
    ('standstill_readings', np.int64),   # encoder readings without a count that mean standing still
    ('standstill_variance', np.float64),   # (m/s)^2 of the zero-velocity update
    # dead reckoning (diffbot.estimation.dead_reckoning)
    ('arc_matrix', np.float64, (2, 2)),  # (ds, dtheta) from (d_r, d_l)
    ('right_variance_per_metre', np.float64),
    ('left_variance_per_metre', np.float64),
    ('twist_variance', np.float64, 2),   # (m/s)^2 s, (rad/s)^2 s
    ('max_twist_gap', np.float64),       # s
    # gyro odometry (diffbot.estimation.gyro_odometry)
    ('bias_samples', np.int64),          # gyro readings at rest the bias is averaged over
    ('max_gyro_gap', np.float64),        # s: the gyro silent this long, the encoders' heading fills in
    ('heading_variance_rate', np.float64),   # rad^2 per s of the gyro's heading change
    ('switch_threshold', np.float64),    # rad/s; > 0: gyrodometry's switching rule
    # the paper's filter (diffbot.estimation.paper)
    ('paper_period', np.float64),        # s
    ('paper_l', np.float64),             # m
    ('paper_process_noise', np.float64),
    ('paper_encoder_variance', np.float64),
    ('paper_gyro_variance', np.float64),
    ('paper_gyro_gain', np.float64),     # H_gyr's gain on the wheel speeds
    ('paper_clock_jump_back', np.float64),   # s
])

#: An estimator's running state: where one run over readings leaves off, the next goes on.
STATE = np.dtype([
    ('has_t', np.bool_), ('t', np.float64),     # s, the time x and P refer to
    ('x', np.float64, 6),                # the state (first n used): EKF x, y, theta, v_r, v_l, b_g;
    ('P', np.float64, (6, 6)),           # dead reckoning x, y, theta; the paper's eq 6 state
    ('command', np.float64, 2),          # commanded (v_r, v_l), m/s; NaN: none yet
    ('mount', np.float64, (3, 3)),       # the IMU's mounting rotation, base_link <- IMU frame
    # the input checks
    ('has_last', np.bool_), ('last_stamp', np.float64),   # s, the newest stamp let in
    ('last_arrival', np.float64),        # s, the arrival of the reading let in last; NaN: unknown
    ('behind', np.int64),                # readings in a row stamped clock_jump_back behind the newest
    ('accepted', np.int64, len(KINDS)),  # readings let in, by kind
    ('rejected', np.int64, (len(SOURCES), len(REASONS))),
    # the wheel-motion tracker
    ('has_reference', np.bool_), ('reference_stamp', np.float64),
    ('reference_left', np.float64), ('reference_right', np.float64),   # rad
    ('consecutive', np.int64),           # encoder glitches in a row
    ('still', np.int64),                 # encoder readings in a row without a count
    # the EKF
    ('yaw_initialised', np.bool_),
    ('updates', np.int64),               # measurements fused
    ('resets', np.int64),                # estimator resets (clock jumps back)
    # dead reckoning: the last motion's twist, and the previous odometry twist
    ('v', np.float64), ('omega', np.float64), ('twist_cov', np.float64, (2, 2)),
    ('has_twist', np.bool_), ('twist_stamp', np.float64), ('twist_v', np.float64), ('twist_omega', np.float64),
    # the paper's filter: the latest encoder speeds and gyro rate
    ('has_encoders', np.bool_), ('encoders', np.float64, 2),
    ('has_gyro', np.bool_), ('gyro', np.float64),   # (also gyro odometry's: its latest gyro rate)
    # gyro odometry: the bias at rest, the integrated heading (rad) and where the wheels took it up
    ('rest_samples', np.int64), ('rest_bias', np.float64), ('gyro_stamp', np.float64),
    ('gyro_heading', np.float64), ('wheel_heading', np.float64), ('gyro_synced', np.bool_),
    # visual odometry: its previous pose (its frame), and the estimate's pose then (odom)
    ('has_vo', np.bool_), ('vo_pose', np.float64, 3), ('vo_base', np.float64, 3),
])


def _blank() -> np.ndarray:
    blank = np.zeros((), READING)
    for name in READING.names:
        if READING[name].base == np.float64:
            blank[name] = np.nan
    return blank


#: An empty READING: every field NaN but the kind (0).
BLANK_READING = _blank()


def readings(n: int) -> np.ndarray:
    """n empty READINGs (BLANK_READING)."""
    out = np.empty(n, READING)
    out[...] = BLANK_READING
    return out


def rejection_counts(table: np.ndarray) -> dict:
    """The nonzero entries of a (SOURCES, REASONS) count table as {'source/reason': n}."""
    rows, cols = np.nonzero(table)
    return {f'{SOURCES[i]}/{REASONS[j]}': int(table[i, j]) for i, j in zip(rows.tolist(), cols.tolist())}


def reading_of(value, kind: Optional[int] = None) -> np.ndarray:
    """The READING (an array of one) of a core value: WheelAngles, ImuSample (None fields stay
    NaN), or a BodyTwist of ``kind`` ODOMETRY (with its variances) or COMMAND."""
    r = readings(1)
    write_reading(r[0], value, kind)
    return r


def readings_of(values, kinds=None) -> np.ndarray:
    """READINGs of a sequence of core values (as ``reading_of``; kinds: one per value, for
    twists)."""
    out = readings(len(values))
    for i, value in enumerate(values):
        write_reading(out[i], value, None if kinds is None else kinds[i])
    return out


def write_reading(r, value, kind: Optional[int] = None) -> None:
    """Fill the READING record r with a core value (``reading_of``)."""
    if isinstance(value, WheelAngles):
        r['kind'], r['stamp'], r['left'], r['right'] = WHEELS, value.stamp, value.left, value.right
    elif isinstance(value, ImuSample):
        r['kind'], r['stamp'] = IMU, value.stamp
        r['rate'] = value.angular_velocity
        if value.angular_velocity_cov is not None:
            r['rate_cov'] = np.ravel(value.angular_velocity_cov)
        if value.orientation is not None:
            r['orientation'] = value.orientation
        if value.orientation_cov is not None:
            r['orientation_cov'] = np.ravel(value.orientation_cov)
    elif isinstance(value, BodyTwist) and kind in (ODOMETRY, COMMAND):
        r['kind'], r['stamp'], r['v'], r['omega'] = kind, value.stamp, value.v, value.omega
        if value.cov is not None:
            r['twist_var'] = value.cov[0, 0], value.cov[1, 1]
    else:
        raise TypeError(f'no reading of {value!r} (kind {kind!r})')


def estimate_of(row, source: str):
    """The types.Estimate of one ESTIMATE record."""
    return Estimate(stamp=float(row['stamp']), x=float(row['x']), y=float(row['y']), theta=float(row['theta']),
                    v=float(row['v']), omega=float(row['omega']), pose_cov=row['pose_cov'].copy(),
                    twist_cov=row['twist_cov'].copy(), source=source)
