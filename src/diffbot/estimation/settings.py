"""The configuration as the compiled estimators read it: config files -> a records.SETTINGS record.

``settings`` takes the robot's geometry (config/robot.yaml) and the estimation configuration
(config/estimation.yaml) for one estimator and checks what the compiled code cannot (a sensor
fusing a quantity it does not offer is an error naming the setting). ``initial_state`` is the
estimator's records.STATE before its first reading.
"""
from __future__ import annotations

import math

import numpy as np

from diffbot.estimation import paper
from diffbot.estimation.config import EstimationConfig, SensorSettings
from diffbot.estimation.mount import ImuMount
from diffbot.estimation.records import (DEAD_RECKONING, EKF, ESTIMATORS, GYRO_ODOMETRY, MAX_QUANTITIES, PAPER,
                                        SETTINGS, SOURCES, STATE)
from diffbot.estimation.sensors import OFFERED
from diffbot.kinematics import RobotGeometry, wheel_to_arc_matrix
from diffbot.types import Pose2D

#: Beyond these a reading is not physical for a small ground robot: rejected, not integrated.
MAX_SPEED = 20.0          # m/s, body or wheel
MAX_RATE = 50.0           # rad/s, body yaw rate (a 2000 deg/s gyro saturates at 35)
#: Encoder steps no wheel can make, in a row, that mean its counter was reset.
MAX_CONSECUTIVE_REJECTIONS = 3
#: The variance of a quantity whose sensor settings give none, in its unit squared.
DEFAULT_VARIANCE = 1e-3


def settings(name: str, geometry: RobotGeometry, config: EstimationConfig,
             initial_pose: Pose2D = Pose2D(0.0, 0.0, 0.0)) -> np.ndarray:
    """The SETTINGS record (an array of one) of estimator ``name`` (records.ESTIMATORS)."""
    if name not in ESTIMATORS:
        raise ValueError(f'unknown estimator {name!r} (known: {", ".join(ESTIMATORS)})')
    out = np.zeros(1, SETTINGS)
    s = out[0]
    p, ekf, sc = initial_pose, config.ekf, config.sensors
    s['max_speed'], s['max_rate'] = MAX_SPEED, MAX_RATE
    s['clock_jump_back'] = ekf.clock_jump_back
    s['clock_jump_readings'], s['future_tolerance'] = ekf.clock_jump_readings, ekf.future_tolerance
    s['track_width'], s['wheel_radius'] = geometry.track_width, geometry.wheel_radius
    s['max_wheel_speed'], s['metres_per_count'] = geometry.max_wheel_speed, geometry.metres_per_count
    s['max_consecutive_rejections'] = MAX_CONSECUTIVE_REJECTIONS
    # the EKF's model; its turn track width is also the sensor models'
    s['turn_track_width'] = geometry.track_width * ekf.track_width_multiplier
    s['command_time_constant'] = ekf.command_time_constant
    s['wheel_slip_variance_per_metre'] = ekf.wheel_slip_variance_per_metre
    s['wheel_speed_noise'], s['bias_random_walk'] = ekf.wheel_speed_noise, ekf.bias_random_walk
    s['max_prediction_step'], s['gate_sigma'] = ekf.max_prediction_step, ekf.gate_sigma
    s['reorder_tolerance'], s['use_commands'] = ekf.reorder_tolerance, ekf.use_commands
    for source in OFFERED:
        _sensor(s, source, getattr(sc, source), forced_message_covariance=source == 'encoders')
    s['encoder_floor'] = _padded(sc.encoders.variance)
    s['turn_slip_fraction'] = sc.turn_slip_fraction
    s['standstill_readings'], s['standstill_variance'] = sc.standstill_readings, sc.standstill_variance
    dr = config.dead_reckoning
    s['arc_matrix'] = wheel_to_arc_matrix(geometry.track_width * dr.track_width_multiplier)
    s['right_variance_per_metre'] = dr.right_variance_per_metre
    s['left_variance_per_metre'] = dr.left_variance_per_metre
    s['twist_variance'], s['max_twist_gap'] = dr.twist_variance, dr.max_twist_gap
    go = config.gyro_odometry
    s['bias_samples'], s['max_gyro_gap'] = go.bias_samples, go.max_gyro_gap
    s['heading_variance_rate'], s['switch_threshold'] = go.heading_variance_rate, go.switch_threshold
    pc = config.ekf_paper
    s['paper_period'], s['paper_l'] = pc.period, pc.l or geometry.track_width
    s['paper_process_noise'], s['paper_encoder_variance'] = pc.process_noise, pc.encoder_variance
    s['paper_gyro_variance'] = pc.gyro_variance
    s['paper_gyro_gain'] = paper.gyro_gain(pc.period, float(s['paper_l']), pc.literal_eq12)
    s['paper_clock_jump_back'] = paper.CLOCK_JUMP_BACK
    if name == 'ekf':
        n = 6 if ekf.use_gyro_bias else 5
        s['estimator'], s['n'] = EKF, n
        s['x0'][:3] = p.x, p.y, p.theta
        sigma = [ekf.initial_position_sigma, ekf.initial_position_sigma, ekf.initial_heading_sigma,
                 ekf.initial_speed_sigma, ekf.initial_speed_sigma, ekf.initial_bias_sigma][:n]
        s['P0'][:n, :n] = np.diag(np.square(sigma))
    elif name in ('dead_reckoning', 'gyro_odometry'):
        s['estimator'], s['n'] = DEAD_RECKONING if name == 'dead_reckoning' else GYRO_ODOMETRY, 3
        s['x0'][:3] = p.x, p.y, p.theta
    else:
        s['estimator'], s['n'] = PAPER, 5
        s['x0'][:3] = p.x, p.y, p.theta - paper.COURSE_FRAME_OFFSET      # eq 6, the course frame
    return out


def _sensor(s, source: str, settings: SensorSettings, forced_message_covariance: bool) -> None:
    """The sensor's fused quantities and fallback variances into s; ValueError naming the setting
    for a quantity it does not offer."""
    offered = OFFERED[source]
    unknown = [q for q in settings.fuse if q not in offered]
    if unknown:
        raise ValueError(f'sensors.{source}.fuse: {unknown[0]!r} is not offered (offered: {offered})')
    row = SOURCES.index(source)
    for i, quantity in enumerate(offered):
        s['fused'][row, i] = quantity in settings.fuse
        s['fallback'][row, i] = settings.variance[i] if len(settings.variance) > i else DEFAULT_VARIANCE
    s['message_covariance'][row] = forced_message_covariance or settings.use_message_covariance


def _padded(variances) -> tuple:
    return tuple(variances)[:MAX_QUANTITIES] + (DEFAULT_VARIANCE,) * (MAX_QUANTITIES - len(variances))


def initial_state(settings_record: np.ndarray, mount: ImuMount) -> np.ndarray:
    """The STATE (an array of one) before the first reading: the initial state, no time, no
    command (the paper's filter: a command of zero), the given IMU mount."""
    s = settings_record[0]
    out = np.zeros(1, STATE)
    st = out[0]
    st['x'], st['P'] = s['x0'], s['P0']
    st['command'] = 0.0 if s['estimator'] == PAPER else math.nan
    st['mount'] = mount.R
    st['last_arrival'] = math.nan
    return out
