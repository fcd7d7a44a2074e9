"""What config/estimation.yaml holds, as typed, frozen, checked dataclasses (units in each).

One section per part: ``ekf`` (diffbot's filter), ``ekf_paper`` (the paper's), ``dead_reckoning``,
``gyro_odometry``, ``sensors`` (which quantities of each sensor are fused, and their variances),
``imu_mount``, ``gyro_check`` (the gyro against the wheels: a warning, not a part of the fusion).
diffbot.estimation.settings turns them, with config/robot.yaml's geometry, into the record the
compiled code reads.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from diffbot import config as cfg
from diffbot.kinematics import RobotGeometry


@dataclass(frozen=True)
class EkfConfig:
    """Tuning of the EKF (section ``ekf``).

    use_gyro_bias: estimate the gyro's yaw-rate bias as a sixth state.
    use_commands: let commanded wheel speeds drive the prediction (paper eq 7); otherwise the
      wheel speeds are a random walk.
    track_width_multiplier: effective over geometric track width for the body's turn rate,
      omega = (v_r - v_l) / (multiplier * W). Wheels scrub sideways in turns, so a robot turns less
      than its wheel speeds claim; calibrate it from in-place turns measured by the gyro
      (docs/math.md). 1 is the ideal geometry.
    command_time_constant: s, how fast the wheel-speed loop makes a wheel follow its command.
    wheel_speed_noise: (m/s)^2 per s, random-walk intensity of each wheel speed (unmodelled
      acceleration, slip).
    wheel_slip_variance_per_metre: m^2 per m rolled, each wheel's ground-distance error.
    bias_random_walk: (rad/s)^2 per s, drift intensity of the gyro bias.
    initial_position_sigma: m. initial_heading_sigma: rad. initial_speed_sigma: m/s.
    initial_bias_sigma: rad/s.
    gate_sigma: a measurement whose Mahalanobis distance exceeds this is rejected (0 disables).
    max_prediction_step: s, longer gaps are predicted in steps no longer than this.
    reorder_tolerance: s, a measurement at most this much older than the filter is fused without
      predicting backwards; an older one is rejected.
    clock_jump_back: s, a stamp this much before the newest means the clock jumped back (bag
      loop, sim reset): the estimate starts over from its initial state at the new time, once
      the readings' arrival (ROS time) went back by as much, or clock_jump_readings readings in
      a row are that far behind; a reading that far behind without that is rejected as late.
    clock_jump_readings: readings in a row (any sensor) that show a clock jump back by
      themselves (a sensor's clock set back while ROS time goes on).
    future_tolerance: s a reading's stamp may be ahead of its arrival (the node's ROS time on
      receipt, a bag's record time); a reading further ahead is rejected and counted ('future'):
      a forged stamp or a publisher whose clock is far off. Smaller offsets of the robot's clock
      are the clock-offset check's (diagnostics.clock_offset: the controller holds the robot
      from 0.25 s), so this is larger than the offsets that check reports.
    """
    use_gyro_bias: bool = True
    use_commands: bool = True
    track_width_multiplier: float = 1.0
    command_time_constant: float = 0.1
    wheel_speed_noise: float = 0.05
    wheel_slip_variance_per_metre: float = 1e-4
    bias_random_walk: float = 1e-6
    initial_position_sigma: float = 1e-3
    initial_heading_sigma: float = 1e-3
    initial_speed_sigma: float = 0.05
    initial_bias_sigma: float = 0.03
    gate_sigma: float = 5.0
    max_prediction_step: float = 0.05
    reorder_tolerance: float = 0.05
    clock_jump_back: float = 1.0
    clock_jump_readings: int = 20
    future_tolerance: float = 3.0

    def __post_init__(self):
        cfg.require_positive(self, 'track_width_multiplier', 'command_time_constant', 'max_prediction_step',
                             'initial_position_sigma', 'initial_heading_sigma', 'initial_speed_sigma',
                             'initial_bias_sigma', 'clock_jump_readings', 'future_tolerance')
        cfg.require_non_negative(self, 'wheel_speed_noise', 'wheel_slip_variance_per_metre', 'bias_random_walk',
                                 'gate_sigma', 'reorder_tolerance', 'clock_jump_back')


@dataclass(frozen=True)
class PaperEkfConfig:
    """The paper's filter (section ``ekf_paper``); defaults are the authors' values.

    period: s, the fixed loop period (its dt). l: m, the l of eqs 8 and 12; 0 means the track
    width, as the original code used (eq 4 calls the half track l). process_noise: Q's diagonal.
    encoder_variance, gyro_variance: R's diagonals. literal_eq12: True fuses eq 12 as printed
    (dt/l); False uses the original code's 1/l.
    """
    period: float = 0.1
    l: float = 0.0
    process_noise: float = 0.05
    encoder_variance: float = 0.0005
    gyro_variance: float = 0.00236 ** 2
    literal_eq12: bool = True


@dataclass(frozen=True)
class DeadReckoningConfig:
    """Dead reckoning (section ``dead_reckoning``).

    left_variance_per_metre, right_variance_per_metre: m^2 of ground-distance variance per metre
    that wheel rolls (1e-4: 1 cm standard deviation after 1 m).
    twist_variance: (v, omega) variances per second, (m/s)^2 s and (rad/s)^2 s, used when a
    base's odometry twist is integrated instead of wheel motions.
    max_twist_gap: s, an odometry gap longer than this is not integrated across.
    track_width_multiplier: effective over geometric track width for turns (as the EKF's); 1, the
      paper's dead reckoning, takes the wheels' claim at its word.
    """
    left_variance_per_metre: float = 1e-4
    right_variance_per_metre: float = 1e-4
    twist_variance: tuple = (1e-4, 1e-4)
    max_twist_gap: float = 1.0
    track_width_multiplier: float = 1.0

    def __post_init__(self):
        if self.left_variance_per_metre < 0 or self.right_variance_per_metre < 0:
            raise ValueError('wheel variances per metre must not be negative')


@dataclass(frozen=True)
class GyroOdometryConfig:
    """Gyro odometry (section ``gyro_odometry``; diffbot.estimation.gyro_odometry). Its distance
    and, where the gyro is silent, its heading change come from the wheels with dead reckoning's
    geometry and variances.

    bias_samples: the gyro's bias is the mean of its last this many readings taken at rest (the
      wheels without a count for sensors.standstill_readings readings).
    max_gyro_gap: s; the gyro silent for longer, the wheels' heading change fills in.
    heading_variance_rate: rad^2 per s, the variance the gyro's heading change gains (its noise
      and what is left of its bias and scale errors).
    switch_threshold: rad/s; 0: the gyro's heading always; above: Borenstein and Feng's
      gyrodometry, the gyro's heading change only where it and the wheels' differ by more than
      this times the motion's duration.
    """
    bias_samples: int = 1000
    max_gyro_gap: float = 0.1
    heading_variance_rate: float = 1e-6
    switch_threshold: float = 0.0

    def __post_init__(self):
        cfg.require_positive(self, 'bias_samples', 'max_gyro_gap', 'heading_variance_rate')
        if self.switch_threshold < 0:
            raise ValueError('gyro_odometry.switch_threshold must not be negative')


@dataclass(frozen=True)
class SensorSettings:
    """One sensor's fusion settings.

    fuse: the quantities taken from it (a subset of what it offers; empty switches it off).
    variance: fallback variance per quantity offered, in the quantity's unit squared, used when
      the message carries no valid covariance (or always, with use_message_covariance false).
    """
    fuse: tuple = ()
    variance: tuple = ()
    use_message_covariance: bool = True


@dataclass(frozen=True)
class SensorsConfig:
    """Section ``sensors``: what each sensor offers and what of it is fused (sensors.OFFERED).

    encoders offers (v_right, v_left, v, omega); their variances add to the quantisation noise of
    a speed made from two readings, (metres_per_count / dt)^2 / 6 per wheel, and to the scrub of
    a turn, (turn_slip_fraction * (v_r - v_l) / 2)^2 per wheel: what a turn's sideways sliding
    leaves after the EKF's track_width_multiplier. omega is (v_r - v_l) over the EKF's effective
    track width. After standstill_readings readings without a single count on either wheel the
    robot is standing still: the speeds are fused as zero with standstill_variance (a
    zero-velocity update, which pins the gyro bias at rest).
    gyro offers (yaw_rate,). imu_orientation offers (yaw,) (absolute heading; off by default).
    odometry offers (v, omega) from a base's nav_msgs/Odometry twist. vo offers (x, y, yaw): a
    visual odometry's pose change between two messages on the estimate's pose (its variances:
    the change's, m^2 and rad^2, where the message gives none).
    """
    encoders: SensorSettings = SensorSettings(('v_right', 'v_left'), (1e-4, 1e-4, 1e-4, 1e-3))
    gyro: SensorSettings = SensorSettings(('yaw_rate',), (4e-4,))
    imu_orientation: SensorSettings = SensorSettings((), (1e-3,))
    odometry: SensorSettings = SensorSettings(('v', 'omega'), (1e-3, 1e-3))
    vo: SensorSettings = SensorSettings(('x', 'y', 'yaw'), (1e-4, 1e-4, 1e-4))
    turn_slip_fraction: float = 0.05
    standstill_readings: int = 5
    standstill_variance: float = 1e-8


@dataclass(frozen=True)
class MountConfig:
    """Orientation of imu_link in base_link, rad (section ``imu_mount``): yaw, pitch, roll in
    static_transform_publisher's order, R = Rz(yaw) Ry(pitch) Rx(roll)."""
    yaw: float = 0.0
    pitch: float = 0.0
    roll: float = 0.0


@dataclass(frozen=True)
class GyroCheckConfig:
    """The gyro against the wheels (section ``gyro_check``; diffbot.estimation.gyro_check).

    window: s over which each turn is compared. min_turn_rate: rad/s the wheels must turn at, on
    average over a window, for it to count. min_turning: s of such windows before a verdict.
    min_correlation: below it, in size, the gyro does not follow the wheels (a negative one
    beyond it: opposite). max_scale: the gyro's turn per wheel turn beyond this factor either way
    is wrong.
    max_gap: s; readings of one sensor further apart count nothing.
    """
    window: float = 0.5
    min_turn_rate: float = 0.1
    min_turning: float = 4.0
    min_correlation: float = 0.8
    max_scale: float = 2.0
    max_gap: float = 0.5


@dataclass(frozen=True)
class EstimationConfig:
    """Everything config/estimation.yaml holds, one section per part.

    reorder_wait: s of message time a reading waits for the other sensors' readings so that all
    are fed in stamp order (diffbot.estimation.ordering), online and in the replay alike; a
    sensor silent for longer is not waited for.
    """
    reorder_wait: float = 0.1
    ekf: EkfConfig = EkfConfig()
    ekf_paper: PaperEkfConfig = PaperEkfConfig()
    dead_reckoning: DeadReckoningConfig = DeadReckoningConfig()
    gyro_odometry: GyroOdometryConfig = GyroOdometryConfig()
    sensors: SensorsConfig = SensorsConfig()
    imu_mount: MountConfig = MountConfig(roll=math.pi)
    gyro_check: GyroCheckConfig = GyroCheckConfig()


def load_estimation_config(path=None) -> EstimationConfig:
    """config/estimation.yaml (or ``path``) as an EstimationConfig."""
    path = cfg.CONFIG_DIR / 'estimation.yaml' if path is None else path
    return cfg.from_mapping(EstimationConfig, cfg.load_yaml(path))


def load_geometry(path=None) -> RobotGeometry:
    """config/robot.yaml (or ``path``) as a RobotGeometry."""
    path = cfg.CONFIG_DIR / 'robot.yaml' if path is None else path
    return cfg.from_mapping(RobotGeometry, cfg.load_yaml(path))
