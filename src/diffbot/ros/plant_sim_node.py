"""The simulated plant node: diffbot.sim in place of the robot, publishing what the robot publishes.

It takes what the real plant takes and publishes what the real plant publishes (the bag contract
of diffbot.bag.contract), plus the ground truth:
  subscribes  cmd_vel            geometry_msgs/Twist, from allowed publishers only, through the
                                 command guard (diffbot.plant.supervisor, diffbot.safety)
  publishes   joint_states       sensor_msgs/JointState, left_wheel_joint / right_wheel_joint
              imu/data           sensor_msgs/Imu in imu_link (REP-145); with plant.imu_average
                                 N > 1 the mean of every N samples (diffbot.drivers.imu.ImuAverage)
              ground_truth/odom  nav_msgs/Odometry, the true pose in odom, child base_link_truth
              ground_truth/path  nav_msgs/Path in odom, the true path so far (twice a second)
              TF odom -> base_link_truth (no estimator publishes that frame)
              /diagnostics       command guard, cmd_vel publishers, wheels (stalls), encoder
                                 and IMU streams (diffbot.plant), at 1 Hz and on every change
              /clock             under use_sim_time: the simulated time
Each reading is published when the simulated time reaches its delivery time (latency and jitter
included) and stamped with its measurement time. A stalled wheel (the simulator's wheel_stall
disturbance) is found from the published encoder readings and the simulated motor commands, as
the robot's plant finds it, and both motors are cut (open loop, zero voltage) until the cool-down
is over and a new command comes.

Private parameters: ``~scenario`` (config/scenarios NAME or a YAML path: the simulator's settings,
seed and disturbances; a closed-loop scenario's driving is left to the controller), ``~seed``
(int, overrides the scenario's; negative keeps it), ``~initial_pose`` ('trajectory': where
/diffbot/trajectory starts, as one places the real robot; 'scenario': the scenario's pose).

Time: with ``wait_for_controller`` nothing happens until a cmd_vel publisher is connected. Then
the simulator runs in steps of 1 / loop_rate simulated seconds, paced to real_time_factor
simulated seconds per wall second. Under use_sim_time the ROS time is clock_start + the
simulated time and is published on /clock (faster than real time is allowed); otherwise the ROS
time is the wall clock at start-up + the simulated time (real_time_factor must be 1). If the
machine cannot keep the pace, simulated time slows down rather than jumping: each time the loop
is more than MAX_LAG behind, the pace starts again from the present, it says so in the log, and
``~pace`` counts it ({resets: how many times, behind: s of wall time dropped in all}; the bench
reads it). On the wall clock the stamps then skip ahead to the present, as a robot's whose
drivers stalled for that long: stamps left trailing the present would make every estimate look
that old, and a controller holds on a pose older than its pose_timeout.
"""
from __future__ import annotations

import dataclasses
import threading
import time
import xmlrpc.client
from typing import Optional

import rospy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState

from diffbot.config import ConfigError
from diffbot.diagnostics import Health
from diffbot.drivers.imu import ImuAverage
from diffbot.plant.health import imu_monitor
from diffbot.plant.supervisor import PlantSupervisor
from diffbot.ros import params
from diffbot.ros.ground_truth import GroundTruthPublisher
from diffbot.ros.plant_common import PlantRos, load_supervision
from diffbot.ros.plant_convert import imu_msg_from_sample, joint_state_from_wheels, sec_to_stamp
from diffbot.ros.runner import run_node
from diffbot.ros.trajectory_node import load_trajectory
from diffbot.ros.watchdog import publisher
from diffbot.safety import SHUTDOWN
from diffbot.sim.scenario import load_scenario
from diffbot.sim.simulator import Simulator
from diffbot.types import ImuSample, Pose2D, WheelAngles

MAX_LAG = 0.25              # s of wall time behind the pace before the pace is re-anchored
SHUTDOWN_FLUSH = 0.2        # s of wall time for the last diagnostics to go out


class PlantSimNode:
    def __init__(self):
        ros = params.load_ros_config()
        self.config = ros.plant
        self.frames = ros.frames
        supervision = load_supervision()
        scenario = load_scenario(params.private('scenario', 'paper', str))
        seed = params.private('seed', -1, int)
        placement = params.choice('initial_pose', 'trajectory', ('trajectory', 'scenario'))
        self.start: Pose2D = (load_trajectory().start_pose() if placement == 'trajectory'
                              else scenario.initial_pose)
        self.sim = Simulator(scenario.sim, scenario.geometry, scenario.seed if seed < 0 else seed,
                             self.start, scenario.disturbances)
        self.wheel_radius = scenario.geometry.wheel_radius
        self.use_sim_time = bool(rospy.get_param('/use_sim_time', False))
        if not self.use_sim_time and self.config.real_time_factor != 1.0:
            raise ConfigError(f'real_time_factor {self.config.real_time_factor:g} needs '
                              f'use_sim_time (set /use_sim_time true, or use a factor of 1)')
        self.supervisor = PlantSupervisor(supervision, self.config.command_guard,
                                          scenario.geometry.track_width,
                                          scenario.sim.encoders.rate, stop_when_blind=False)
        self.imu_monitor = imu_monitor(supervision, 'IMU', scenario.sim.imu.rate)
        self._offset = self.config.clock_start       # ROS time of simulated t = 0 (wall: at start)
        self._lock = threading.Lock()
        self._now = 0.0                                  # simulated time, s
        self._last_wheels: Optional[WheelAngles] = None
        self.pace = {'resets': 0, 'behind': 0.0}        # falls behind the pace (``_fell_behind``)
        rospy.set_param('~pace', self.pace)
        self._pace_changed = threading.Event()
        q = self.config.queue_size
        topics = ros.topics
        self.clock_pub = publisher('/clock', Clock, queue_size=q) if self.use_sim_time else None
        self.joint_pub = publisher(topics.joint_states, JointState, queue_size=q)
        self.imu_pub = publisher(topics.imu, Imu, queue_size=q)
        self.imu_average = ImuAverage(params.private('imu_average', self.config.imu_average, int))
        self.truth = GroundTruthPublisher(ros, self.start)
        self.ros = PlantRos(ros, self.supervisor, clock=lambda: self._now, hardware_id='simulated',
                            ros_time=lambda t: self._offset + t, queue_size=q)
        self.cmd_sub = self.ros.cmd_sub
        rospy.on_shutdown(self.shutdown)
        self._thread = threading.Thread(target=self._run, name='plant-loop', daemon=True)
        self._thread.start()
        threading.Thread(target=self._report_pace, name='pace', daemon=True).start()
        allowed = ', '.join(supervision.allow_list.publishers) or 'any node'
        rospy.loginfo(f'simulated plant: scenario {scenario.name!r}, seed {self.sim.seed}, start '
                      f'{self.start}, {self.config.real_time_factor:g}x real time'
                      f'{" on /clock" if self.use_sim_time else ""}; cmd_vel from {allowed}')

    # -------------------------------------------------------------------- the loop
    def _run(self) -> None:
        if self.config.wait_for_controller:
            rospy.loginfo(f'waiting for a {self.cmd_sub.resolved_name} publisher before starting '
                          f'the simulated clock')
            while self.cmd_sub.connections() == 0:
                if rospy.is_shutdown():
                    return
                time.sleep(0.05)
        if not self.use_sim_time:
            self._offset = time.time()
        dt = 1.0 / self.config.loop_rate
        rtf = self.config.real_time_factor
        wall0 = time.monotonic()
        sim0 = 0.0
        k = 0
        while not rospy.is_shutdown():
            k += 1
            t = k * dt
            lag = time.monotonic() - (wall0 + (t - sim0) / rtf)
            if lag < 0.0:
                time.sleep(-lag)
            elif lag > MAX_LAG:                 # fell behind: slow simulated time down instead
                wall0, sim0 = time.monotonic(), t
                if not self.use_sim_time:
                    self._offset += lag         # the stamps stay the present (module docstring)
                self._fell_behind(lag)
            try:
                self._step(t)
            except rospy.ROSException:          # publishing while shutting down
                break

    def _fell_behind(self, lag: float) -> None:
        self.pace = {'resets': self.pace['resets'] + 1, 'behind': self.pace['behind'] + lag}
        self._pace_changed.set()
        skipped = '' if self.use_sim_time else '; the stamps skip ahead to the present'
        rospy.logwarn_throttle(10.0, f'simulated plant: {lag:.3f} s behind its pace (the machine is too '
                                     f'busy); simulated time slowed down{skipped}, {self.pace["behind"]:.3f} s '
                                     f'in all ({self.pace["resets"]} times)')

    def _report_pace(self) -> None:
        """~pace to the parameter server, off the loop: the master may be slow or gone (it is
        busiest when the plant falls behind), and the loop must neither wait for it nor end."""
        while not rospy.is_shutdown():
            if not self._pace_changed.wait(1.0):
                continue
            self._pace_changed.clear()
            try:
                rospy.set_param('~pace', self.pace)
            except (OSError, xmlrpc.client.Error, rospy.ROSException) as exc:
                rospy.logwarn_throttle(30.0, f'simulated plant: ~pace not set ({exc}); trying again')
                self._pace_changed.set()
                time.sleep(1.0)

    def _step(self, t: float) -> None:
        """Apply the setpoint over (now, t], advance the simulator, publish."""
        now = self._now
        with self._lock:
            setpoint = self.supervisor.update(now)
            if self.supervisor.guard.stops[SHUTDOWN]:
                return
            if self.supervisor.motors_cut(now):
                self.sim.set_motor_commands(0.0, 0.0)       # a stalled wheel: no voltage at all
            else:
                self.sim.set_wheel_targets(setpoint.v_left, setpoint.v_right)
        deliveries = self.sim.advance(t)
        self._now = t
        if self.clock_pub is not None:
            self.clock_pub.publish(Clock(clock=sec_to_stamp(self._offset + t)))
        for delivery in deliveries:
            self._publish_reading(delivery.reading, t)
        self.truth.maybe_publish(self.sim.truth, self._offset)
        self.ros.diagnostics(t, setpoint, [self._imu_status(t)])

    def _publish_reading(self, reading, now: float) -> None:
        if isinstance(reading, WheelAngles):
            stamped = dataclasses.replace(reading, stamp=reading.stamp + self._offset)
            rates = self._wheel_rates(reading)
            self.joint_pub.publish(joint_state_from_wheels(stamped, rates))
            self._last_wheels = reading
            speeds = (rates[0] * self.wheel_radius, rates[1] * self.wheel_radius)
            stalled = self.supervisor.encoder_reading(now, reading, self.sim.motor_commands, speeds,
                                                      self.wheel_radius)
            if stalled:
                rospy.logerr(f'{" and ".join(stalled)} wheel stalled: both motors cut')
        elif isinstance(reading, ImuSample):
            self.imu_monitor.reading(now, reading.stamp, tuple(reading.angular_velocity))
            sent = self.imu_average.push(reading)
            if sent is not None:
                stamped = dataclasses.replace(sent, stamp=sent.stamp + self._offset)
                self.imu_pub.publish(imu_msg_from_sample(stamped, self.frames.imu))

    def _wheel_rates(self, reading: WheelAngles) -> tuple[float, float]:
        """Wheel rates (rad/s) from the difference with the previous reading, as an encoder
        driver reports them; zero for the first reading."""
        prev = self._last_wheels
        if prev is None or reading.stamp <= prev.stamp:
            return 0.0, 0.0
        dt = reading.stamp - prev.stamp
        return (reading.left - prev.left) / dt, (reading.right - prev.right) / dt

    def _imu_status(self, now: float) -> Health:
        h = self.imu_monitor.health(now)
        return Health('diffbot imu: simulated', h.level, h.message, h.values)

    # -------------------------------------------------------------------- shutdown
    def shutdown(self) -> None:
        """Stop the wheels for good and say so (the last diagnostics message)."""
        with self._lock:
            if self.supervisor.guard.stops[SHUTDOWN]:
                return
            setpoint = self.supervisor.shutdown(self._now)
            self.sim.set_wheel_targets(setpoint.v_left, setpoint.v_right)
        try:
            self.ros.diagnostics(self._now, setpoint, [self._imu_status(self._now)], force=True)
            time.sleep(SHUTDOWN_FLUSH)     # the publisher's thread sends it before the node ends
        except rospy.ROSException:
            pass


def main() -> None:
    run_node('plant', PlantSimNode)
