"""What the plant nodes share on the ROS side (the simulated one, the hardware plant, the IMU):
the ROS adapters around the core's plant logic (diffbot.plant).

- ``load_supervision``: diffbot.plant.config.PlantSupervisionConfig from
  /diffbot/plant_supervision (set by plant.launch); ``load_hardware``: the hardware nodes'
  devices, config/hardware.yaml with private overrides; ``run_hardware_node``: run_node that also
  ends cleanly on an absent device.
- ``PlantRos``: /cmd_vel (through the resubscribing watchdog) into a
  diffbot.plant.supervisor.PlantSupervisor, with the publisher's node name (the connection
  header's ``callerid``) and address (``publisher_address``); the supervisor's Health on
  /diagnostics.
"""
from __future__ import annotations

import dataclasses
from typing import Callable, Sequence

import rospy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist

from diffbot import config as cfg
from diffbot.diagnostics import Health
from diffbot.drivers.config import HardwareConfig, load_hardware_config
from diffbot.drivers.errors import HardwareUnavailable
from diffbot.drivers.imu import BiasCalibrationError
from diffbot.kinematics import RobotGeometry
from diffbot.plant.config import PlantSupervisionConfig
from diffbot.plant.gate import NOT_ALLOWED
from diffbot.plant.supervisor import COMPETING, TAKEOVER, PlantSupervisor
from diffbot.ros import params
from diffbot.ros.diagnostics import status_msg
from diffbot.ros.plant_convert import body_twist_from_twist, sec_to_stamp
from diffbot.ros.runner import run_node
from diffbot.ros.watchdog import SubscriberWatchdog, publisher
from diffbot.safety import PASSED, WheelSetpoint

SUPERVISION_PARAM = 'plant_supervision'     # /diffbot/plant_supervision


# ----------------------------------------------------------------------------- configuration
def load_supervision() -> PlantSupervisionConfig:
    """PlantSupervisionConfig from /diffbot/plant_supervision (defaults where absent)."""
    return params.load(PlantSupervisionConfig, SUPERVISION_PARAM)


def load_hardware(geometry: RobotGeometry) -> HardwareConfig:
    """The devices' configuration of a hardware node: the file ``~hardware_config`` (default
    config/hardware.yaml; the motors' signs from ``geometry`` unless it sets them), with the
    private overrides ``~imu`` (imu.type) and ``~encoders`` (encoders.backend) when not empty.
    (Not the parameter server: the file's nulls, "the chip's default", cannot travel over it.)"""
    path = params.private('hardware_config', '', str) or None
    hardware = load_hardware_config(path, geometry)
    imu_type = params.private('imu', '', str)
    backend = params.private('encoders', '', str)
    try:
        if imu_type:
            hardware = dataclasses.replace(hardware, imu=dataclasses.replace(hardware.imu, type=imu_type))
        if backend:
            hardware = dataclasses.replace(hardware, encoders=dataclasses.replace(hardware.encoders,
                                                                                  backend=backend))
    except ValueError as exc:
        raise cfg.ConfigError(f'{rospy.get_name()}: {exc}') from None
    return hardware


def run_hardware_node(name: str, build: Callable[[], object]) -> None:
    """run_node for nodes that open devices: an absent device (HardwareUnavailable) or a robot
    that never stood still for the gyro-bias calibration (BiasCalibrationError) also ends the
    process with one fatal line and exit code 2."""
    run_node(name, build, fatal=(HardwareUnavailable, BiasCalibrationError))


# ----------------------------------------------------------------------------- who published
def publisher_name(msg) -> str:
    """The node that published a received message (rospy keeps the connection header)."""
    header = getattr(msg, '_connection_header', None) or {}
    return header.get('callerid', '')


def publisher_address(subscriber: rospy.Subscriber, msg) -> str:
    """``host:port`` of the publisher's TCPROS server that delivered ``msg`` to ``subscriber``,
    or '' when the connection is not found (it closed meanwhile).

    rospy sets every received message's ``_connection_header`` to the header dict of the
    connection it came over; the subscriber's connection with that very dict has the address it
    connected to (``dest_address``, kept for reconnecting: the same publisher keeps it across a
    lost link). The address a publisher's node advertises is unique to that process while it
    runs, so another process publishing under the same name has another address.
    """
    header = getattr(msg, '_connection_header', None)
    impl = getattr(subscriber, 'impl', None)
    if header is None or impl is None:
        return ''
    for connection in list(impl.connections or ()):
        if getattr(connection, 'header', None) is header:
            address = getattr(connection, 'dest_address', None)
            return f'{address[0]}:{address[1]}' if address else ''
    return ''


# ----------------------------------------------------------------------------- the node's side
class PlantRos:
    """/cmd_vel (through the resubscribing watchdog) into a PlantSupervisor, and /diagnostics.

    clock: the plant time now (s). ros_time: plant time -> ROS time (s), for stamps.
    hardware_id: the DiagnosticStatus hardware_id ('simulated', 'emulated', the robot's).
    """

    def __init__(self, ros, supervisor: PlantSupervisor, clock: Callable[[], float],
                 hardware_id: str, ros_time: Callable[[float], float] = lambda t: t,
                 queue_size: int = 10):
        self.supervisor = supervisor
        self.clock = clock
        self.hardware_id = hardware_id
        self.ros_time = ros_time
        self.diag_pub = publisher('/diagnostics', DiagnosticArray, queue_size=10)
        self.watchdog = SubscriberWatchdog(ros.watchdog.period, ros.watchdog.checks)
        self.cmd_sub = self.watchdog.subscribe(ros.topics.cmd_vel, Twist, self.on_cmd_vel, queue_size)
        self.watchdog.start()

    def on_cmd_vel(self, msg: Twist) -> None:
        now = self.clock()
        who = publisher_name(msg)
        address = publisher_address(self.cmd_sub.subscriber, msg)
        supervisor = self.supervisor
        outcome = supervisor.command(who, body_twist_from_twist(msg, now), now, address)
        if outcome == NOT_ALLOWED:
            rospy.logwarn_throttle(5.0, f'cmd_vel from {who} ignored: not in the allow-list '
                                        f'({", ".join(sorted(supervisor.gate.allowed))})')
        elif outcome == TAKEOVER:
            t = supervisor.gate.takeover
            rospy.logerr_throttle(5.0, f'cmd_vel refused: {t.publisher} drove this run from {t.old}, '
                                       f'and its cmd_vel now comes from {t.new}; the robot is held '
                                       f'still until cmd_vel pauses for '
                                       f'{supervisor.config.allow_list.takeover_window:g} s')
        elif outcome == COMPETING:
            rospy.logerr_throttle(5.0, f'cmd_vel refused: {" and ".join(supervisor.gate.competing(now))} '
                                       f'both publish; the robot is held still')
        elif outcome != PASSED:
            rospy.logwarn_throttle(5.0, f'cmd_vel ({msg.linear.x}, {msg.angular.z}) from {who} '
                                        f'dropped: {outcome}')

    def diagnostics(self, now: float, setpoint: WheelSetpoint, extra: Sequence[Health] = (),
                    force: bool = False) -> None:
        """Publish the plant's health at plant time now (and ``extra``) when due, or at once
        with ``force``; stamped with the setpoint's time."""
        healths = self.supervisor.health(now, setpoint) + list(extra)
        if self.supervisor.due(now, healths, setpoint) or force:
            msg = DiagnosticArray()
            msg.header.stamp = sec_to_stamp(self.ros_time(setpoint.stamp))
            msg.status = [status_msg(h, hardware_id=self.hardware_id) for h in healths]
            self.diag_pub.publish(msg)
