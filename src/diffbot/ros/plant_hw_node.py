"""The plant node on the robot's hardware: wheel encoders and the DRV8835 behind the wheel-speed loops.

  subscribes  cmd_vel       geometry_msgs/Twist, from allowed publishers only, through the command
                            guard (diffbot.plant.supervisor, diffbot.safety)
  publishes   joint_states  sensor_msgs/JointState, left_wheel_joint / right_wheel_joint: wheel
                            angles (rad) and rates (rad/s), stamped when the encoders were read
              /diagnostics  command guard, cmd_vel publishers, wheels (stalls), encoders

One loop at wheel_loop.rate (100 Hz, as on the original robot), on ROS time (the wall clock; the
hardware plant refuses use_sim_time): read the encoders and measure each wheel's ground speed
(``diffbot.plant.drive.WheelDrive``), take the supervisor's setpoint, and drive each motor
through its wheel-speed loop into ``DRV8835Motors``.

The motors are stopped (enable low: the DRV8835 brakes) and the loops reset whenever the setpoint
is a stop, a wheel stalled, or the encoders are lost; and however the process ends: on shutdown
(rospy's SIGINT and SIGTERM handlers run the on_shutdown hook), on an exception in the loop (the
motors are stopped first, then the node shuts down), on a NaN (the guard drops a NaN command; a
non-finite setpoint or measurement makes the wheel loop raise, which stops the motors), and at
interpreter exit (the driver's atexit). Only SIGKILL leaves the pins as they were.

Configuration: config/hardware.yaml (encoders, motors; ``~hardware_config`` names another file,
``~encoders`` overrides encoders.backend), /diffbot/robot (geometry, signs),
/diffbot/wheel_loop (or config/wheel_loop.yaml), /diffbot/ros (topics, command guard),
/diffbot/plant_supervision (allow-list, stall, encoder watch, diagnostics).
"""
from __future__ import annotations

import threading
import time
import traceback
from typing import Callable, Optional

import rospy
from sensor_msgs.msg import JointState

from diffbot.config import ConfigError
from diffbot.drivers.config import HardwareConfig
from diffbot.drivers.encoders import open_encoders
from diffbot.drivers.motors import DRV8835Motors
from diffbot.kinematics import RobotGeometry
from diffbot.plant.drive import WheelDrive
from diffbot.plant.supervisor import PlantSupervisor
from diffbot.ros import params
from diffbot.ros.plant_common import PlantRos, load_hardware, load_supervision, run_hardware_node
from diffbot.ros.plant_convert import joint_state_from_wheels
from diffbot.ros.watchdog import publisher
from diffbot.wheel_loop import WheelLoopConfig, load_wheel_loop_config

JOIN_TIMEOUT = 0.5          # s of wall time the shutdown waits for the loop's last tick
SHUTDOWN_FLUSH = 0.2        # s of wall time for the last diagnostics to go out


class PlantHwNode:
    """The hardware plant; see the module docstring.

    hardware: the devices' configuration (default: plant_common.load_hardware's). pin_factory: gpiozero's
    (default: the Pi's; the emulated robot passes its mock factory). hardware_id: for the
    diagnostics.
    """

    def __init__(self, hardware: Optional[HardwareConfig] = None, pin_factory=None,
                 hardware_id: str = 'robot'):
        if rospy.get_param('/use_sim_time', False):
            raise ConfigError('the hardware plant runs on the wall clock: set /use_sim_time '
                              'false (plant.launch sim:=false does)')
        ros = params.load_ros_config()
        geometry = params.load(RobotGeometry, 'robot')
        hardware = hardware or load_hardware(geometry)
        loop = (params.load(WheelLoopConfig, 'wheel_loop') if params.section('wheel_loop')
                else load_wheel_loop_config())
        supervision = load_supervision()
        self.clock: Callable[[], float] = rospy.get_time
        self.wheel_radius = geometry.wheel_radius
        self.supervisor = PlantSupervisor(supervision, ros.plant.command_guard, geometry.track_width,
                                          loop.rate, stop_when_blind=True)
        encoders = open_encoders(hardware.encoders, clock=self.clock, pin_factory=pin_factory)
        try:
            motors = DRV8835Motors(hardware.motors, pin_factory=pin_factory)
        except BaseException:
            encoders.close()
            raise
        self.drive = WheelDrive(encoders, motors, geometry, loop)
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._shut_down = False
        q = ros.plant.queue_size
        self.joint_pub = publisher(ros.topics.joint_states, JointState, queue_size=q)
        self.ros = PlantRos(ros, self.supervisor, clock=self.clock, hardware_id=hardware_id, queue_size=q)
        rospy.on_shutdown(self.shutdown)
        self._thread = threading.Thread(target=self._run, name='plant-loop', daemon=True)
        self._thread.start()
        allowed = ', '.join(supervision.allow_list.publishers) or 'any node'
        rospy.loginfo(f'hardware plant ({hardware_id}): encoders {hardware.encoders.backend}, '
                      f'DRV8835 on GPIO {hardware.motors.left_enable}/{hardware.motors.left_phase} '
                      f'and {hardware.motors.right_enable}/{hardware.motors.right_phase}, wheel loops '
                      f'at {loop.rate:g} Hz; cmd_vel from {allowed}')

    # -------------------------------------------------------------------- the loop
    def _run(self) -> None:
        period = self.drive.period
        next_tick = time.monotonic()
        try:
            while not self._stop.is_set() and not rospy.is_shutdown():
                self._tick(self.clock())
                next_tick += period
                delay = next_tick - time.monotonic()
                if delay > 0.0:
                    self._stop.wait(delay)
                elif delay < -period:          # fell behind: no burst of ticks to catch up
                    next_tick = time.monotonic()
        except rospy.ROSException:             # publishing while shutting down
            pass
        except BaseException as exc:
            self.drive.cut()
            rospy.logfatal(f'plant loop failed, motors stopped: {exc!r}\n{traceback.format_exc()}')
            rospy.signal_shutdown(f'plant loop failed: {exc!r}')
        finally:
            self.drive.cut()

    def _tick(self, now: float) -> None:
        drive, supervisor = self.drive, self.supervisor
        angles = drive.read()
        if angles is not None:
            r = self.wheel_radius
            rates = (drive.speeds[0] / r, drive.speeds[1] / r)
            self.joint_pub.publish(joint_state_from_wheels(angles, rates))
            stalled = supervisor.encoder_reading(now, angles, drive.commands, drive.speeds, r)
            if stalled:
                rospy.logerr(f'{" and ".join(stalled)} wheel stalled: both motors cut')
        else:
            supervisor.encoder_failure(now)
            rospy.logwarn_throttle(5.0, f'encoder read failed ({drive.read_errors} so far): '
                                        f'{drive.last_error}')
        setpoint = supervisor.update(now)
        if setpoint.stopped or supervisor.motors_cut(now):
            drive.cut()                        # every tick: nothing may leave a motor driven
        else:
            drive.drive(setpoint.v_left, setpoint.v_right, now)
        self.ros.diagnostics(now, setpoint)

    # -------------------------------------------------------------------- shutdown
    def shutdown(self) -> None:
        """Latch the stop, end the loop, stop the motors, say so, release the hardware."""
        with self._lock:
            if self._shut_down:
                return
            self._shut_down = True
        now = self.clock()
        setpoint = self.supervisor.shutdown(now)
        self._stop.set()
        try:
            self.drive.cut()
            if threading.current_thread() is not self._thread:
                self._thread.join(JOIN_TIMEOUT)
        finally:
            self.drive.close()
        try:
            self.ros.diagnostics(now, setpoint, force=True)
            time.sleep(SHUTDOWN_FLUSH)
        except rospy.ROSException:
            pass
        rospy.loginfo('hardware plant: motors stopped')


def main() -> None:
    run_hardware_node('plant', PlantHwNode)
