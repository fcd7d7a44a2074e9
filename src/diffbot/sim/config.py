"""The simulator's parameters: frozen dataclasses loaded from config/sim.yaml (and the wheel loop's
config/wheel_loop.yaml), with defaults for the paper's robot.

Units SI; frames REP-103 (base_link x forward, y left, z up) and REP-145 (imu_link, the IMU's own
frame). The robot's geometry and encoders are not here: they are RobotGeometry (config/robot.yaml).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Optional

from diffbot.config import CONFIG_DIR, from_mapping, load_yaml, require_non_negative, require_positive
from diffbot.estimation.config import MountConfig
from diffbot.wheel_loop import WHEEL_LOOP_FILE, WheelLoopConfig

SIM_FILE = CONFIG_DIR / 'sim.yaml'




def _check_probability(obj, name):
    value = getattr(obj, name)
    if not 0.0 <= value < 1.0:
        raise ValueError(f'{name} must be in [0, 1), got {value!r}')


@dataclass(frozen=True)
class MotorConfig:
    """One wheel's DC gearmotor and driver, paper eq 1: V = R I + k_t omega + L dI/dt.

    The driver turns a command c (driver units) into V = c / command_full_scale * battery_voltage.
    battery_voltage: V. command_full_scale: driver units (DRV8835: 480). resistance: ohm, winding
    plus driver. inductance: H. torque_constant: k_t in N m/A, equal to the back-EMF constant in
    V s/rad. rotor_inertia: kg m^2 at the motor shaft. gearbox_efficiency: share of the motor's
    torque that reaches the wheel. coulomb_friction: N m, viscous_friction: N m s/rad, both at the
    motor shaft. The gear ratio is RobotGeometry.gear_ratio. Defaults: a Pololu 120:1 micro metal
    gearmotor (HP class, 1.6 A stall at 6 V) giving about 0.6 m/s on 60 mm wheels at the wheel
    loop's 320 of 480.
    """
    battery_voltage: float = 6.0
    command_full_scale: float = 480.0
    resistance: float = 3.75
    inductance: float = 1.0e-3
    torque_constant: float = 1.5e-3
    rotor_inertia: float = 1.2e-8
    gearbox_efficiency: float = 0.8
    coulomb_friction: float = 1.0e-4
    viscous_friction: float = 2.0e-8

    def __post_init__(self):
        require_positive(self, 'battery_voltage', 'command_full_scale', 'resistance', 'inductance',
                        'torque_constant', 'rotor_inertia')
        require_non_negative(self, 'coulomb_friction', 'viscous_friction')
        if not 0.0 < self.gearbox_efficiency <= 1.0:
            raise ValueError(f'gearbox_efficiency must be in (0, 1], got {self.gearbox_efficiency!r}')


@dataclass(frozen=True)
class BodyConfig:
    """The robot's mass properties and its losses outside the motors.

    mass: kg. yaw_inertia: kg m^2 about the vertical through the axle midpoint. wheel_inertia:
    kg m^2 per wheel (wheel and tyre) about its axle. drive_load_fraction: share of the weight on
    the two drive wheels (the rest is on the caster). rolling_resistance: coefficient, force =
    coefficient * mass * g against forward motion. yaw_resistance: N m of caster swivel and tyre
    drag against turning. smoothing_speed: m/s; below it the dry-friction terms (motor Coulomb
    friction, rolling and yaw resistance) ramp linearly to zero, which keeps the 1 kHz
    integration stable at standstill.
    """
    mass: float = 1.0
    yaw_inertia: float = 0.0065
    wheel_inertia: float = 1.0e-5
    drive_load_fraction: float = 0.8
    rolling_resistance: float = 0.02
    yaw_resistance: float = 0.005
    smoothing_speed: float = 0.01

    def __post_init__(self):
        require_positive(self, 'mass', 'yaw_inertia', 'smoothing_speed')
        require_non_negative(self, 'wheel_inertia', 'rolling_resistance', 'yaw_resistance')
        if not 0.0 < self.drive_load_fraction <= 1.0:
            raise ValueError(f'drive_load_fraction must be in (0, 1], got {self.drive_load_fraction!r}')


@dataclass(frozen=True)
class TractionConfig:
    """Tyre-floor contact.

    friction_static, friction_kinetic: Coulomb coefficients; a wheel slips when the force it needs
    exceeds friction_static times its normal load and then transmits friction_kinetic times it.
    effective_track_factor: effective over geometric track width. Tyre scrub in turns makes the
    robot turn as if its wheels were this much further apart: an in-place turn measured by a gyro
    comes out 1 / factor of what the encoders claim (1.087: about 8 % smaller).
    """
    friction_static: float = 0.8
    friction_kinetic: float = 0.65
    effective_track_factor: float = 1.087

    def __post_init__(self):
        require_positive(self, 'friction_static', 'friction_kinetic', 'effective_track_factor')
        if self.friction_kinetic > self.friction_static:
            raise ValueError('friction_kinetic must not exceed friction_static')


@dataclass(frozen=True)
class EncoderConfig:
    """The wheel encoders as published (/joint_states). Counts per revolution: RobotGeometry.

    rate: Hz. latency: s from measurement to delivery. jitter: s, mean of an exponentially
    distributed extra delay (deliveries of one sensor stay in order, as on one ROS topic).
    dropout_probability: chance that a reading is lost.
    """
    rate: float = 100.0
    latency: float = 0.002
    jitter: float = 0.001
    dropout_probability: float = 0.0

    def __post_init__(self):
        require_positive(self, 'rate')
        require_non_negative(self, 'latency', 'jitter')
        _check_probability(self, 'dropout_probability')


@dataclass(frozen=True)
class GyroConfig:
    """The rate gyro, per axis of imu_link.

    noise_std: rad/s, white noise per sample at rest. noise_per_wheel_speed: (rad/s) per (m/s);
    vibration while driving adds noise of this times the mean wheel speed (in quadrature).
    bias: rad/s, (x, y, z) in imu_link at start. bias_random_walk: rad/s per sqrt(s).
    scale_error: fraction; the sensor reads (1 + scale_error) times the true rate.
    reported_std: rad/s written into angular_velocity_covariance: like an IMU driver, one fixed
    figure, the noise while driving at a typical speed.
    """
    noise_std: float = 0.002
    noise_per_wheel_speed: float = 0.1
    bias: tuple[float, ...] = (0.0, 0.0, 0.016)
    bias_random_walk: float = 5.0e-5
    scale_error: float = 0.0
    reported_std: float = 0.02

    def __post_init__(self):
        require_non_negative(self, 'noise_std', 'noise_per_wheel_speed', 'bias_random_walk')
        require_positive(self, 'reported_std')
        if len(self.bias) != 3:
            raise ValueError(f'bias must have 3 entries (x, y, z), got {len(self.bias)}')
        if not self.scale_error > -1.0:
            raise ValueError('scale_error must be greater than -1')


@dataclass(frozen=True)
class AccelerometerConfig:
    """Linear acceleration (specific force: body acceleration plus gravity's reaction), imu_link.

    enabled: report linear_acceleration. noise_std: m/s^2 per sample at rest.
    noise_per_wheel_speed: (m/s^2) per (m/s) of mean wheel speed, added in quadrature.
    """
    enabled: bool = True
    noise_std: float = 0.02
    noise_per_wheel_speed: float = 0.5

    def __post_init__(self):
        require_non_negative(self, 'noise_std', 'noise_per_wheel_speed')


@dataclass(frozen=True)
class OrientationConfig:
    """A BNO055-style fused orientation (quaternion of imu_link in the IMU's world frame).

    enabled: report orientation. heading_offset: rad, the IMU world frame's heading relative to
    odom. heading_drift_rate: rad/s of steady heading drift. heading_random_walk: rad per
    sqrt(s). reported_std: rad, the standard deviation put in orientation_cov.
    """
    enabled: bool = False
    heading_offset: float = 0.0
    heading_drift_rate: float = 2.0e-4
    heading_random_walk: float = 1.0e-4
    reported_std: float = 0.01

    def __post_init__(self):
        require_non_negative(self, 'heading_random_walk')
        require_positive(self, 'reported_std')


@dataclass(frozen=True)
class ImuConfig:
    """The IMU as published (/imu/data), in its own frame imu_link.

    rate: Hz. latency, jitter: s, as for the encoders. dropout_probability: chance a sample is
    lost. mount: rotation of imu_link in base_link (yaw, pitch, roll, rad, static-transform order
    R = Rz Ry Rx); the paper's robot has its IMU upside down, roll = pi.
    """
    rate: float = 250.0
    latency: float = 0.004
    jitter: float = 0.002
    dropout_probability: float = 0.0
    mount: MountConfig = MountConfig(roll=math.pi)
    gyro: GyroConfig = GyroConfig()
    accelerometer: AccelerometerConfig = AccelerometerConfig()
    orientation: OrientationConfig = OrientationConfig()

    def __post_init__(self):
        require_positive(self, 'rate')
        require_non_negative(self, 'latency', 'jitter')
        _check_probability(self, 'dropout_probability')


@dataclass(frozen=True)
class SimConfig:
    """Everything the simulator needs besides the robot's geometry.

    physics_rate: Hz of the internal integration (>= the sensor and loop rates). truth_rate: Hz
    at which run_open_loop logs ground truth.
    """
    physics_rate: float = 1000.0
    truth_rate: float = 100.0
    motor: MotorConfig = MotorConfig()
    body: BodyConfig = BodyConfig()
    traction: TractionConfig = TractionConfig()
    wheel_loop: WheelLoopConfig = WheelLoopConfig()
    encoders: EncoderConfig = EncoderConfig()
    imu: ImuConfig = ImuConfig()

    def __post_init__(self):
        require_positive(self, 'physics_rate', 'truth_rate')
        for name, rate in (('encoders.rate', self.encoders.rate), ('imu.rate', self.imu.rate),
                           ('wheel_loop.rate', self.wheel_loop.rate), ('truth_rate', self.truth_rate)):
            if rate > self.physics_rate:
                raise ValueError(f'{name} ({rate} Hz) exceeds physics_rate ({self.physics_rate} Hz)')


def merged(base: Mapping[str, Any], overrides: Optional[Mapping[str, Any]]) -> dict:
    """``base`` with ``overrides`` laid over it; nested mappings are merged key by key."""
    result = dict(base)
    for key, value in (overrides or {}).items():
        if isinstance(value, Mapping) and isinstance(result.get(key), Mapping):
            result[key] = merged(result[key], value)
        else:
            result[key] = value
    return result


def load_sim_config(overrides: Optional[Mapping[str, Any]] = None, path=SIM_FILE,
                    wheel_loop_path=WHEEL_LOOP_FILE) -> SimConfig:
    """SimConfig from config/sim.yaml with the wheel loop from config/wheel_loop.yaml.

    overrides: a mapping shaped like sim.yaml (a ``wheel_loop`` key overrides the loop's file),
    laid over the files' values; unknown keys raise ConfigError naming them.
    """
    data = merged(load_yaml(path), {'wheel_loop': load_yaml(wheel_loop_path)})
    return from_mapping(SimConfig, merged(data, overrides), 'sim')
