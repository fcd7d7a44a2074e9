"""The command-script node: an open-loop scenario's timed ``commands`` played as /cmd_vel.

The command source of an open-loop run (config/scenarios/*.yaml with a ``commands`` script), in
place of a controller: each script entry takes effect at its time t and holds until the next, as
diffbot.sim.run.run_open_loop applies them. A TwistStep {t, v, omega} is published as it is; a
WheelStep {t, v_left, v_right} is turned into the body twist that gives those wheel speeds
(diffbot.kinematics.body_from_wheels, the scenario's geometric track width, the one the plant's
command guard turns it back with).

  publishes  cmd_vel  geometry_msgs/Twist (linear.x m/s, angular.z rad/s in base_link), at
                      COMMAND_RATE Hz of ROS time and at every script step's time

Private parameters: ``~scenario`` (required: config/scenarios NAME or a YAML path of an
open-loop scenario), ``~wait_for_subscribers`` (int, default 1: cmd_vel subscribers to wait for
before the script starts, e.g. 2 for the plant and a recorder).

Time: the script runs on ROS time. Under use_sim_time it follows /clock at whatever pace the
simulated plant sets, and script time 0 is the simulated plant's t = 0 (ROS time
/diffbot/ros/plant/clock_start), so the script's steps fall where the scenario's disturbances
expect them, as in run_open_loop (the plant starts its clock when this publisher connects; if
the subscribers are connected only later, the step in force then is published at once). Without use_sim_time (a real robot, or the plant in real time) script time 0 is
when the subscribers are connected. At the scenario's duration a zero command is published and
the node ends by itself (exit code 0), which is how a recording knows the run is over.
"""
from __future__ import annotations

import math
import threading
import time
from typing import Sequence

import rospy
from geometry_msgs.msg import Twist

from diffbot.config import ConfigError
from diffbot.kinematics import body_from_wheels
from diffbot.ros import params, plant_convert
from diffbot.ros.runner import run_node
from diffbot.ros.watchdog import publisher
from diffbot.sim.scenario import CommandStep, TwistStep, load_scenario
from diffbot.types import BodyTwist

COMMAND_RATE = 20.0        # Hz of ROS time: well inside the plant's 0.5 s command timeout
POLL_PERIOD = 0.02         # s of wall time between checks while waiting for subscribers / clock
FLUSH = 0.2                # s of wall time for the last command to go out


class CommandScript:
    """A scenario's command script as body twists: ``at(t)`` is the command in force at script
    time t (s); zero before the first step. Wheel steps become twists over ``track_width`` (m)."""

    def __init__(self, steps: Sequence[CommandStep], track_width: float):
        if not steps:
            raise ValueError('the command script is empty')
        self.times = [s.t for s in steps]
        self.twists = [self._twist(s, track_width) for s in steps]

    @staticmethod
    def _twist(step: CommandStep, track_width: float) -> tuple[float, float]:
        if isinstance(step, TwistStep):
            return step.v, step.omega
        return body_from_wheels(step.v_right, step.v_left, track_width)

    def at(self, t: float) -> BodyTwist:
        v, omega = 0.0, 0.0
        for t_step, twist in zip(self.times, self.twists):
            if t_step > t:
                break
            v, omega = twist
        return BodyTwist(t, v, omega)

    def first_motion(self) -> float:
        """Script time (s) of the first step that moves the robot (inf if none does)."""
        return next((t for t, twist in zip(self.times, self.twists) if twist != (0.0, 0.0)), math.inf)

    def publish_times(self, duration: float, rate: float) -> list[float]:
        """Script times (s) to publish at: every 1 / rate s, and each step's own time, to duration."""
        ticks = {k / rate for k in range(int(duration * rate) + 1)}
        return sorted(ticks | {t for t in self.times if t <= duration})


class CommandScriptNode:
    def __init__(self):
        ros = params.load_ros_config()
        if not rospy.has_param('~scenario'):
            raise ConfigError(f'{rospy.resolve_name("~scenario")} is not set: name the open-loop '
                              f'scenario whose command script to play')
        scenario = load_scenario(params.private('scenario', '', str))
        if scenario.closed_loop:
            raise ConfigError(f'scenario {scenario.name!r} is closed loop (a trajectory): it is '
                              f'driven by a controller (controller.launch), not by a command script')
        self.subscribers = params.private('wait_for_subscribers', 1, int)
        if self.subscribers < 0:
            raise ConfigError(f'{rospy.resolve_name("~wait_for_subscribers")}: must not be negative')
        self.scenario = scenario
        self.use_sim_time = bool(rospy.get_param('/use_sim_time', False))
        self.clock_start = ros.plant.clock_start
        self.script = CommandScript(scenario.commands, scenario.geometry.track_width)
        self.pub = publisher(ros.topics.cmd_vel, Twist, queue_size=10)
        self._thread = threading.Thread(target=self._play, name='command-script', daemon=True)
        self._thread.start()

    def _wait_until_ready(self) -> bool:
        """Until the subscribers are connected and ROS time runs; False on shutdown."""
        while not rospy.is_shutdown():
            if (self.pub.get_num_connections() >= self.subscribers
                    and not rospy.get_rostime().is_zero()):
                return True
            time.sleep(POLL_PERIOD)
        return False

    def _play(self) -> None:
        if not self._wait_until_ready():
            return
        t0 = self.clock_start if self.use_sim_time else rospy.get_time()
        duration = self.scenario.duration
        rospy.loginfo(f'command script {self.scenario.name!r}: {len(self.script.times)} steps over '
                      f'{duration:g} s from ROS time {t0:.3f}')
        late = rospy.get_time() - t0 - self.script.first_motion()
        if late > 0.0:
            rospy.logwarn(f'command script {self.scenario.name!r}: ready {late:.2f} s after its '
                          f'first moving step; the run starts that much short')
        try:
            start = rospy.get_time() - t0
            self._publish(self.script.at(start))         # what is in force when the node is ready
            for t in self.script.publish_times(duration, COMMAND_RATE):
                if t <= start:
                    continue
                wait = t0 + t - rospy.get_time()
                if wait > 0.0:
                    rospy.sleep(wait)
                # the step in force now (a late wake-up publishes what holds at its real time)
                self._publish(self.script.at(max(t, rospy.get_time() - t0)))
            self._publish(BodyTwist(duration, 0.0, 0.0))
        except rospy.ROSInterruptException:
            return
        time.sleep(FLUSH)     # the publisher's thread sends the last command before the node ends
        rospy.signal_shutdown(f'command script {self.scenario.name!r} done after {duration:g} s')


    def _publish(self, cmd: BodyTwist) -> None:
        self.pub.publish(plant_convert.twist_from_body_twist(cmd))


def main() -> None:
    run_node('command_script', CommandScriptNode)
