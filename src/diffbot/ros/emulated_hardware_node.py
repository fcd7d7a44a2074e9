"""The robot's hardware emulated: the simulator as the physical world, seen only through devices.

``plant.launch sim:=false hardware:=emulated`` runs this node (named plant, like the others). It
holds, in one process (gpiozero's mock pins and the emulated I2C bus live in-process):

- ``EmulatedRobot``: diffbot.sim's Simulator as the world, and the devices of
  diffbot.drivers.emulated wired to it: the DRV8835's mock PWM pins, read back as motor commands
  (MotorPins), drive the simulated motors directly (``set_motor_commands``: the simulator's own
  wheel loops are bypassed, the plant's run); the true wheel rotations become raw encoder counts
  (the simulated quadrature counts, with the robot's encoder signs) on the configured backend's
  device (a file standing in for the kernel driver's, a microcontroller on a pseudo-terminal, or
  quadrature edges on mock pins); the newest simulated IMU sample (the simulator's noise, bias,
  latency and upside-down mount) is what the emulated BNO055 or MPU6050 reports.
- the real hardware plant (``PlantHwNode``) and the real IMU node (``ImuNode``), unchanged, built
  on that pin factory, device file or port, and bus: the real driver classes do the work. The
  IMU starts first (its gyro-bias calibration needs the robot still, and nothing drives the
  motors before the plant exists); on shutdown the plant stops first.

The world runs on the wall clock (ROS time), stepped every WORLD_PERIOD. It also publishes
/ground_truth/odom, its TF and /ground_truth/path, like the simulated plant. The scenario's
disturbances act on the world: wheel_stall blocks a wheel; sensor_dropout of the encoders makes
their hardware fall silent (the kernel device keeps its last record, frozen as a hung driver's;
the microcontroller sends nothing; the quadrature pins stop); sensor_dropout of the IMU takes the
chip off the bus (every transaction unacknowledged). With imu:=bno055 the simulated IMU's fused
orientation is switched on, since the chip has one.

Private parameters: ``~scenario``, ``~seed``, ``~initial_pose`` (as for the simulated plant),
``~calibration_dir`` (where the emulated BNO055 keeps its calibration file; default
$ROS_HOME/diffbot/emulated, never the real robot's file), ``~motor_trace`` (a file: one line
``wall_time left right`` per change of the motor pins' commands, +-480 forward positive, and a
last line when the node ends; '' none).
"""
from __future__ import annotations

import dataclasses
import tempfile
import threading
import time
from pathlib import Path
from typing import Callable, Optional

import rospy

from diffbot.drivers.config import HardwareConfig
from diffbot.drivers.emulated import (KernelEncoderDevice, MotorPins, QuadratureSignal,
                                      SerialEncoderEmulator, emulated_imu, mock_pin_factory)
from diffbot.kinematics import RobotGeometry
from diffbot.ros import params
from diffbot.ros.emulated_imu_node import emulated_calibration
from diffbot.ros.imu_node import ImuNode
from diffbot.ros.ground_truth import GroundTruthPublisher
from diffbot.ros.plant_common import load_hardware, run_hardware_node
from diffbot.ros.plant_hw_node import PlantHwNode
from diffbot.ros.trajectory_node import load_trajectory
from diffbot.sim.scenario import Scenario, load_scenario
from diffbot.sim.simulator import Simulator
from diffbot.types import ImuSample, Pose2D

WORLD_PERIOD = 0.002        # s of wall time between world steps (motor pins read, devices updated)
SERIAL_RATE = 200.0         # frames per second from the emulated encoder microcontroller
START_TIME = 0.05           # s simulated before the devices open, so the IMU has a sample


def _in_window(windows, t: float) -> bool:
    return any(a <= t < b for a, b in windows)


class EmulatedRobot:
    """The simulated world behind emulated devices (see the module docstring); no ROS.

    scenario: its simulator settings and disturbances. seed: of every random draw. start: the
    initial pose (world). hardware: the devices' configuration; ``self.hardware`` is the same
    with the device file or serial port replaced by the emulated ones. geometry: encoder signs
    and resolution. scratch: a directory for the kernel device's stand-in file.
    on_motor_commands: called (t, left, right) from the world thread when the pins change.
    """

    def __init__(self, scenario: Scenario, seed: int, start: Pose2D, hardware: HardwareConfig,
                 geometry: RobotGeometry, scratch: Path,
                 on_motor_commands: Optional[Callable[[float, float, float], None]] = None):
        sim_config = scenario.sim
        if hardware.imu.type == 'bno055':        # the chip fuses an orientation: simulate one
            imu = sim_config.imu
            sim_config = dataclasses.replace(sim_config, imu=dataclasses.replace(
                imu, orientation=dataclasses.replace(imu.orientation, enabled=True)))
        self.sim = Simulator(sim_config, geometry, seed, start, scenario.disturbances)
        self.geometry = geometry
        self.on_motor_commands = on_motor_commands
        self.pin_factory = mock_pin_factory()
        self.pins = MotorPins(self.pin_factory, hardware.motors)
        self.commands = (0.0, 0.0)
        self._closers: list = []
        self._lock = threading.Lock()
        self._imu_sample: Optional[ImuSample] = None
        self._next_frame = 0.0
        encoders = hardware.encoders
        self._kernel = self._serial = None
        self._quadrature = None
        if encoders.backend == 'kernel':
            path = scratch / 'encoders'
            self._kernel = KernelEncoderDevice(path, encoders.kernel.layout)
            self._closers.append(self._kernel.close)
            encoders = dataclasses.replace(encoders, kernel=dataclasses.replace(encoders.kernel,
                                                                                device=str(path)))
        elif encoders.backend == 'serial':
            self._serial = SerialEncoderEmulator(rate=SERIAL_RATE)
            self._closers.append(self._serial.close)
            encoders = dataclasses.replace(encoders, serial=dataclasses.replace(encoders.serial,
                                                                                port=self._serial.port))
        else:
            g = encoders.gpio
            self._quadrature = (QuadratureSignal(self.pin_factory, g.left_a, g.left_b),
                                QuadratureSignal(self.pin_factory, g.right_a, g.right_b))
        self.hardware = dataclasses.replace(hardware, encoders=encoders)
        self.bus, self.imu_address, self.chip = emulated_imu(hardware.imu, self.imu_sample)
        self._thread: Optional[threading.Thread] = None
        self._stop = threading.Event()
        self.offset = 0.0                 # wall time of simulated t = 0, set by start()
        t = 0.0
        while self._imu_sample is None and t < 1.0:    # the IMU needs a sample before it starts
            t += START_TIME
            self.step(t)

    # -------------------------------------------------------------------- the world
    def imu_sample(self) -> ImuSample:
        """What the IMU chip measures now: the newest sample the simulator delivered."""
        with self._lock:
            return self._imu_sample

    def raw_counts(self) -> tuple[int, int]:
        """The encoders' raw counters now: the simulated counts with the robot's encoder signs."""
        left, right = self.sim.encoders.counts(*self.sim.wheel_rotation)
        return self.geometry.left_encoder_sign * left, self.geometry.right_encoder_sign * right

    def step(self, t: float) -> None:
        """Advance the world to simulated time t (s): motor pins in, device contents out."""
        commands = self.pins.commands()
        if commands != self.commands:
            self.commands = commands
            if self.on_motor_commands is not None:
                self.on_motor_commands(t, *commands)
        self.sim.set_motor_commands(*commands)
        newest = None
        for delivery in self.sim.advance(max(t, self.sim.time)):
            if isinstance(delivery.reading, ImuSample):
                newest = delivery.reading
        if newest is not None:
            with self._lock:
                self._imu_sample = newest
        now = self.sim.time
        if not _in_window(self.sim.encoders.transport.dropout_windows, now):
            self._update_encoders(now)
        if _in_window(self.sim.imu.transport.dropout_windows, now):
            self.bus.detach(self.imu_address)
        elif self.imu_address not in self.bus.devices:
            self.bus.attach(self.imu_address, self.chip)

    def _update_encoders(self, now: float) -> None:
        left, right = self.raw_counts()
        if self._kernel is not None:
            self._kernel.write(left, right)
        elif self._serial is not None:
            if now >= self._next_frame:
                self._next_frame = max(self._next_frame + 1.0 / SERIAL_RATE, now)
                self._serial.emit(left, right)
        else:
            self._quadrature[0].move_to(left)
            self._quadrature[1].move_to(right)

    def start(self, clock: Callable[[], float] = time.time,
              after_step: Optional[Callable[[], None]] = None) -> None:
        """Run the world on ``clock`` (s) from a thread, from the simulated time reached so far;
        ``after_step`` is called after every step (the ground truth's publisher)."""
        self.offset = clock() - self.sim.time

        def run():
            next_step = time.monotonic()
            while not self._stop.is_set():
                self.step(clock() - self.offset)
                if after_step is not None:
                    after_step()
                next_step += WORLD_PERIOD
                delay = next_step - time.monotonic()
                if delay > 0.0:
                    self._stop.wait(delay)
                elif delay < -WORLD_PERIOD:
                    next_step = time.monotonic()

        self._thread = threading.Thread(target=run, name='emulated-world', daemon=True)
        self._thread.start()

    def close(self, clock: Callable[[], float] = time.time) -> None:
        """Stop the world after one last step (so the pins' final state is seen), close devices."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(1.0)
            self._thread = None
            self.step(clock() - self.offset)
        for close in self._closers:
            close()
        self._closers = []


class MotorTrace:
    """``~motor_trace``: one line ``wall_time left right`` per change of the pins' commands."""

    def __init__(self, path: str, offset: Callable[[], float]):
        self._file = open(path, 'a', buffering=1)
        self._offset = offset
        self._lock = threading.Lock()

    def __call__(self, t: float, left: float, right: float) -> None:
        with self._lock:
            if not self._file.closed:
                self._file.write(f'{t + self._offset():.4f} {left:.2f} {right:.2f}\n')

    def close(self, left: float, right: float) -> None:
        with self._lock:
            self._file.write(f'{time.time():.4f} {left:.2f} {right:.2f} end\n')
            self._file.close()


class EmulatedHardwareNode:
    """The emulated world, the hardware plant and the IMU node in one process; see above."""

    def __init__(self):
        ros = params.load_ros_config()
        geometry = params.load(RobotGeometry, 'robot')
        hardware = load_hardware(geometry)
        scenario = load_scenario(params.private('scenario', 'paper', str))
        seed = params.private('seed', -1, int)
        placement = params.choice('initial_pose', 'trajectory', ('trajectory', 'scenario'))
        start = load_trajectory().start_pose() if placement == 'trajectory' else scenario.initial_pose
        hardware = emulated_calibration(hardware)
        trace_path = params.private('motor_trace', '', str)
        self._scratch = tempfile.TemporaryDirectory(prefix='diffbot-emulated-')
        self.trace = MotorTrace(trace_path, lambda: self.robot.offset) if trace_path else None
        self.robot = EmulatedRobot(scenario, scenario.seed if seed < 0 else seed, start, hardware,
                                   geometry, Path(self._scratch.name), on_motor_commands=self.trace)
        self.truth = GroundTruthPublisher(ros, start)
        self.robot.start(time.time, after_step=self._publish_truth)
        self.plant = self.imu = None
        self._closed = False
        rospy.on_shutdown(self.shutdown)      # before the nodes' own hooks: the motors first
        try:
            # The IMU first: its gyro-bias calibration needs the robot still, and no plant
            # drives the motors yet (on the robot, start the controller after the IMU).
            self.imu = ImuNode(self.robot.hardware.imu, bus=self.robot.bus, hardware_id='emulated')
            self.plant = PlantHwNode(self.robot.hardware, pin_factory=self.robot.pin_factory,
                                     hardware_id='emulated')
        except BaseException:
            self.shutdown()
            raise
        rospy.loginfo(f'emulated hardware: scenario {scenario.name!r}, seed {self.robot.sim.seed}, '
                      f'start {start}, encoders {hardware.encoders.backend}, IMU '
                      f'{hardware.imu.type.upper()} at {self.robot.imu_address:#04x}; world time 0 '
                      f'is ROS time {self.robot.offset:.3f}')

    def _publish_truth(self) -> None:
        try:
            self.truth.maybe_publish(self.robot.sim.truth, self.robot.offset)
        except rospy.ROSException:     # shutting down
            pass

    def shutdown(self) -> None:
        """The plant first (motors stopped), then the IMU, then the world and its devices."""
        if self._closed:
            return
        self._closed = True
        try:
            for node in (self.plant, self.imu):
                if node is not None:
                    node.shutdown()
        finally:
            self.robot.close()
            if self.trace is not None:
                self.trace.close(*self.robot.commands)
            self._scratch.cleanup()


def main() -> None:
    run_hardware_node('plant', EmulatedHardwareNode)
