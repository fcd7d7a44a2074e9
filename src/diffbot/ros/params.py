"""The parameter server -> the core's typed configuration.

The launch files load every config file into the ``/diffbot`` namespace, one key per file:
  /diffbot/ros         config/ros.yaml (this module's RosConfig: topics, frames, node settings)
  /diffbot/robot       config/robot.yaml (RobotGeometry)
  /diffbot/estimation  config/estimation.yaml (EstimationConfig)
  /diffbot/control     config/control.yaml (ControlConfig)
  /diffbot/trajectory  config/trajectories/NAME.yaml (TrajectoryConfig)
Launch arguments override single keys (``<param name="/diffbot/ros/plant/real_time_factor">``),
and per-node choices (which estimator, which controller) are private parameters (``~name``).
Everything is turned into frozen dataclasses by ``diffbot.config.from_mapping``, so a typo in a
YAML file or a launch argument raises a ConfigError naming the key.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Type, TypeVar

import rospy

from diffbot.config import ConfigError, from_mapping
from diffbot.safety import CommandGuardConfig

T = TypeVar('T')

NAMESPACE = '/diffbot'


@dataclass(frozen=True)
class Topics:
    """Topic names of the graph (ROS names; launch-file remaps apply on top)."""
    joint_states: str = '/joint_states'
    imu: str = '/imu/data'
    cmd_vel: str = '/cmd_vel'
    ground_truth: str = '/ground_truth/odom'
    ground_truth_path: str = '/ground_truth/path'
    dead_reckoning: str = '/robot_pose_estimated'
    ekf: str = '/robot_pose_ekf'
    gyro_odometry: str = '/robot_pose_gyro_odometry'
    reference_path: str = '/reference_path'
    reference_pose: str = '/robot_controller/reference_pose'
    tracking_error: str = '/robot_controller/tracking_error'
    driven_path: str = '/robot_controller/driven_path'
    controller_status: str = '/robot_controller/status'


@dataclass(frozen=True)
class Frames:
    """TF frame names (REP-105).

    world: the frame of the trajectory (and of the simulator's world). odom: the estimators'
    frame, its origin the robot's start pose. base_link: the robot. imu: the IMU board (REP-145).
    ground_truth: the simulated robot's true pose, a child of odom that no estimator touches.
    """
    world: str = 'world'
    odom: str = 'odom'
    base_link: str = 'base_link'
    imu: str = 'imu_link'
    ground_truth: str = 'base_link_truth'


@dataclass(frozen=True)
class WatchdogConfig:
    """period: s of wall time between checks of the subscriptions. checks: how many checks in a
    row must find a subscription without connection (while the master lists a publisher)
    before it is made again."""
    period: float = 1.0
    checks: int = 2

    def __post_init__(self):
        if not self.period > 0.0 or self.checks < 1:
            raise ValueError('watchdog period must be positive and checks at least 1')


@dataclass(frozen=True)
class PlantConfig:
    """The simulated plant node.

    loop_rate: Hz of simulated time, the plant loop (command guard, command into the simulator,
    /clock). ground_truth_rate: Hz of /ground_truth/odom and its TF. real_time_factor: simulated
    seconds per wall second; 1 runs in real time, more runs faster (then use_sim_time must be
    set, nodes follow /clock). clock_start: s, the ROS time of the simulator's t = 0 under
    use_sim_time (ROS time 0 means "no clock yet"). path_spacing: m between poses of the
    ground-truth path; path_poses: most poses it keeps. queue_size: of every publisher and
    subscriber. wait_for_controller: simulated time starts only once a cmd_vel publisher is
    connected, so a run does not begin while the controller side is still starting (its
    sensors would otherwise be published to no one). imu_average: IMU samples sent as one
    /imu/data message (their mean rate, diffbot.drivers.imu.ImuAverage), by the simulated plant
    and the IMU node alike (their private ``~imu_average`` overrides it; plant.launch
    imu_average:=N): 1 sends every sample; 4 sends a quarter of the messages (62.5 Hz at the
    paper's 250 Hz), for a robot on a WiFi (docs/ros.md, "A WiFi link").
    """
    loop_rate: float = 100.0
    ground_truth_rate: float = 50.0
    real_time_factor: float = 1.0
    clock_start: float = 1.0
    path_spacing: float = 0.01
    path_poses: int = 5000
    queue_size: int = 50
    wait_for_controller: bool = True
    imu_average: int = 1
    command_guard: CommandGuardConfig = field(default_factory=CommandGuardConfig)

    def __post_init__(self):
        for name in ('loop_rate', 'ground_truth_rate', 'real_time_factor', 'clock_start',
                     'path_spacing'):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0.0):
                raise ValueError(f'{name} must be a positive number')
        if self.queue_size < 1 or self.path_poses < 2 or self.imu_average < 1:
            raise ValueError('queue_size and imu_average must be at least 1 and path_poses at least 2')


@dataclass(frozen=True)
class EstimatorConfig:
    """An estimator node.

    publish_rate: Hz of estimate stamps published (the newest estimate once per 1 / rate s of
    message time); 0 publishes every estimate. planar_variance: m^2 / rad^2 of z, roll, pitch in
    the 6x6 covariances. queue_size: of the sensor subscribers and of the publishers: rospy keeps
    at most this many of the messages one read of a socket returns, so it must hold the backlog
    a pause of the node leaves (1000: 4 s of the 250 Hz IMU, 10 s of the encoders). (How long a reading waits for the other sensor topics, to
    be fed in stamp order, is ``reorder_wait`` of config/estimation.yaml: the replay uses it too.)
    """
    publish_rate: float = 50.0
    planar_variance: float = 1e-9
    queue_size: int = 1000

    def __post_init__(self):
        if self.publish_rate < 0.0 or not self.planar_variance > 0.0 or self.queue_size < 1:
            raise ValueError('publish_rate must not be negative, planar_variance must be positive '
                             'and queue_size at least 1')


@dataclass(frozen=True)
class ControllerNodeConfig:
    """The controller node (its rate and limits are config/control.yaml's ``common``).

    pose_timeout: s; an estimate older than this (message time) is not acted on: the controller
    commands zero and waits. path_spacing: m between poses of the driven path; path_poses: most
    poses it keeps. queue_size: of publishers and subscribers.
    """
    pose_timeout: float = 0.5
    path_spacing: float = 0.01
    path_poses: int = 5000
    queue_size: int = 10

    def __post_init__(self):
        if not (self.pose_timeout > 0.0 and self.path_spacing > 0.0):
            raise ValueError('pose_timeout and path_spacing must be positive')
        if self.queue_size < 1 or self.path_poses < 2:
            raise ValueError('queue_size must be at least 1 and path_poses at least 2')


@dataclass(frozen=True)
class PathNodeConfig:
    """The odometry path node (diffbot.ros.odometry_path_node): spacing, m between the poses
    of a path; poses, most it keeps; period, s of ROS time between path messages."""
    spacing: float = 0.01
    poses: int = 5000
    period: float = 0.5

    def __post_init__(self):
        if not (self.spacing > 0.0 and self.period > 0.0) or self.poses < 2:
            raise ValueError('spacing and period must be positive and poses at least 2')


@dataclass(frozen=True)
class TrajectoryNodeConfig:
    """path_step: m between the poses of the published reference path."""
    path_step: float = 0.01

    def __post_init__(self):
        if not self.path_step > 0.0:
            raise ValueError('path_step must be positive')


@dataclass(frozen=True)
class RosConfig:
    """config/ros.yaml."""
    topics: Topics = field(default_factory=Topics)
    frames: Frames = field(default_factory=Frames)
    watchdog: WatchdogConfig = field(default_factory=WatchdogConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    controller: ControllerNodeConfig = field(default_factory=ControllerNodeConfig)
    trajectory: TrajectoryNodeConfig = field(default_factory=TrajectoryNodeConfig)
    paths: PathNodeConfig = field(default_factory=PathNodeConfig)


def section(name: str) -> dict:
    """The mapping under /diffbot/NAME ({} when the launch loaded no such file)."""
    value = rospy.get_param(f'{NAMESPACE}/{name}', {})
    if not isinstance(value, dict):
        raise ConfigError(f'{NAMESPACE}/{name}: expected a mapping, got {value!r}')
    return value


def load(cls: Type[T], name: str) -> T:
    """Dataclass ``cls`` from /diffbot/NAME; errors name the parameter."""
    return from_mapping(cls, section(name), f'{NAMESPACE}/{name}')


def load_ros_config() -> RosConfig:
    return load(RosConfig, 'ros')


def private(name: str, default: Any, kind: type) -> Any:
    """Private parameter ~NAME of type ``kind`` (str, bool, int, float), or ``default``."""
    value = rospy.get_param(f'~{name}', default)
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
        raise ConfigError(f'{rospy.resolve_name("~" + name)}: expected {kind.__name__}, '
                          f'got {value!r}')
    return value


def choice(name: str, default: str, allowed) -> str:
    """Private string parameter restricted to ``allowed``."""
    value = private(name, default, str)
    if value not in allowed:
        raise ConfigError(f'{rospy.resolve_name("~" + name)}: {value!r} is not one of '
                          f'{", ".join(allowed)}')
    return value
