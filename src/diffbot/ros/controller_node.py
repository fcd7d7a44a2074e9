"""The controller node, the paper's /robot_controller/lqr_DR: pose estimate in, /cmd_vel out.

It reads the dead-reckoning estimate (/robot_pose_estimated); the launch file remaps that topic
to /robot_pose_ekf to drive on the EKF, as the paper describes.

Private parameters: ``~controller`` (lqr | lqr_paper | pid | pure_pursuit); ``~pose_source``
(ekf | dead_reckoning: the launch file's estimator argument, checked and logged; the topic itself
is chosen by the remap); ``~exit_when_done`` (bool): once the run is over, hold zero for
EXIT_HOLD seconds and end the node, which ends a launch where the node is required (the demo and
the tests record a bag of one run that way); ``~cmd_vel_stamped`` (topic name, '' off;
controller.launch sets cmd_vel_stamped, in the node's namespace /robot_controller/cmd_vel_stamped,
unless its argument cmd_vel_stamped:=false): see below.
Configuration: /diffbot/control (ControlConfig: rate, limits, goal), /diffbot/trajectory, /diffbot/robot,
/diffbot/ros (topics, frames, ``controller`` section), /diffbot/diagnostics (the pose input's
thresholds, the clock stall time).
Subscribes: the pose topic (nav_msgs/Odometry in odom; taken as bytes, rospy.AnyMsg, and decoded by
diffbot.ros.wire.estimate: a publisher of another type is rejected and counted).
Publishes, every control period (ROS time, so /clock under use_sim_time):
  cmd_vel          geometry_msgs/Twist, the body velocity command (zero while holding, and
                   after the end)
  cmd_vel_stamped  (when ~cmd_vel_stamped is set) geometry_msgs/TwistStamped in base_link: each
                   command computed from an estimate, the same twist as on cmd_vel, published
                   right after it, stamped with the stamp of the estimate it was computed from
                   (so a latency or a bag can tell which estimate made which command); the
                   zeros of holding and after the end use no estimate and are not on it
  tracking_error   geometry_msgs/Vector3Stamped: x along-track, y cross-track (m, left positive),
                   z heading error (rad), against the forward-only closest path point
  reference_pose   geometry_msgs/PoseStamped in world, the point the controller tracks
  driven_path      nav_msgs/Path in odom, the estimated poses driven so far (twice a second)
  status           std_msgs/String, latched, on change: 'waiting for a pose estimate',
                   'running', 'holding: ...', 'done: <reason>' (goal_reached, end_of_path,
                   estimate_lost, ...),
                   and 'stopped: ...' when the node ends before the run is over
  /diagnostics     the pose input (rate, age, rejections) and the control state, each with a
                   level and a sentence, every diagnostics.period s of wall time and on change
The estimate is in odom; the trajectory in world. world -> odom is the trajectory's start pose
(see diffbot.ros.frames).

Holding still. The controller commands zero and does not step its law while
- the newest estimate is older than ``pose_timeout`` (message time): the estimator, its sensors
  or the link to the robot are gone; it drives again on the first fresh estimate;
- off simulated time, the estimates' stamps (the robot's clock) and this node's clock disagree
  by more than ``diagnostics.clock_offset.error_above`` (diffbot.clock_offset: the smallest
  delay from stamp to arrival): the estimate's age and the estimators' order of readings and
  commands would be wrong; the status and /diagnostics ('clock offset', ERROR) say so and how to
  synchronise the clocks (docs/ros.md, "Clocks"); it drives again once they agree, and it
  waits for ``min_span`` s of estimates before it judges them;
- the ROS master cannot be reached, or was restarted and no longer knows this node (then for
  good: nothing could reconnect after another fault; the status says to restart the launches);
- under use_sim_time, the ROS clock stands still for ``diagnostics.clock_stall`` s of wall time
  (the simulated plant, which publishes /clock, is gone): a wall-time thread publishes the zero
  command and the status then, since the control timer runs on the stopped clock.
The time spent holding does not count as time of the run: the controller's clock (its dt, its
timed reference, its timeout) stands still meanwhile, so a run interrupted for minutes resumes
where it was. A clock that jumps back (a restarted simulation) starts the trajectory over.

An estimate reported lost. The controller reads its estimator's status on /diagnostics (the
status ``<the pose publisher's node>: estimate``): once that says the estimate was lost during
the run (more than a second of readings dropped: ``estimate_lost`` true), the run does not end
as ``done: goal_reached``, whatever the estimate says, but as ``done: estimate_lost``.

Fresh commands only. A command is computed only from an estimate newer than the last one used:
a control step that finds none publishes nothing (the plant holds the last command for up to
its 0.5 s timeout), so a link that fails leaves at most one command in flight, then the zeros
of the hold; these arrive together, in order, when the link returns. After a hold longer than
ANNOUNCE_AFTER the controller announces /cmd_vel to the master again until its subscribers are
back: a link lost for more than about 150 s drops the plant's connection, and the master's
announcement reconnects it within seconds of the link's return.

Restarts (roslaunch ``respawn``): the run's progress (arc length reached, and once over the end
reason) is kept in the private parameter ``~progress``; a controller started again resumes from
there, and one that finds the run over holds zero without ending the node (the launch clears
the parameter when it starts: ``clear_params``).
"""
from __future__ import annotations

import math
import threading
import time
from typing import Optional

import rospy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped, Vector3Stamped
from nav_msgs.msg import Path
from std_msgs.msg import String

from diffbot.clock_offset import ClockOffsetMonitor
from diffbot.control import CONTROLLERS, ControlConfig, make_controller
from diffbot.diagnostics import ClockMonitor, Health, Level, SensorMonitor
from diffbot.kinematics import RobotGeometry
from diffbot.ros import convert, frames, params, plant_convert, wire
from diffbot.ros.diagnostics import DiagnosticsPublisher, MasterMonitor, ReachableWatchdog, load_config
from diffbot.ros.path_trail import PathTrail
from diffbot.ros.runner import run_node
from diffbot.ros.trajectory_node import load_trajectory
from diffbot.ros.watchdog import publisher
from diffbot.types import BodyTwist, Estimate

DRIVEN_PATH_PERIOD = 0.5   # s of ROS time between driven-path messages
POSE_SOURCES = ('ekf', 'dead_reckoning')
EXIT_HOLD = 1.0            # s of ROS time at zero command before exit_when_done ends the node
WATCH_PERIOD = 0.1         # s of wall time between checks of the clock (and health updates)
MASTER_PERIOD = 1.0        # s of wall time between questions to the master
PROGRESS_PERIOD = 0.5      # s of wall time between saves of the run's progress
CLOCK_JUMP = 1.0           # s; ROS time this far behind the last control step: a new run
ANNOUNCE_AFTER = 5.0       # s of ROS time; after a hold this long /cmd_vel is announced again
ANNOUNCE_PERIOD = 2.0      # s of wall time between announcements while subscribers are missing
ANNOUNCE_TIMES = 10        # announcements after one hold at most
SHUTDOWN_FLUSH = 0.2       # s of wall time for the last status to go out
STOPPED = 'stopped: '      # the status once the node ends before the run is over
DIAGNOSTICS = '/diagnostics'
LOST_KEY = 'estimate_lost' # the estimator's key/value (true) when its estimate was lost
GOAL_REACHED = 'goal_reached'
LOST_REASON = 'estimate_lost'   # the end instead of goal_reached after an estimate reported lost
PROGRESS_PARAM = '~progress'
CLOCK_OFFSET = 'holding: the robot\'s clock and this computer\'s disagree'
CLOCK_STOPPED = ('holding: the ROS clock has stopped: under use_sim_time it comes from /clock, '
                 'which the simulated plant publishes; is the plant running and the link to it up?')


class ControllerNode:
    def __init__(self):
        ros = params.load_ros_config()
        self.config = ros.controller
        self.frames = ros.frames
        self.name = params.choice('controller', 'lqr', CONTROLLERS)
        self.pose_source = params.choice('pose_source', 'dead_reckoning', POSE_SOURCES)
        self.exit_when_done = params.private('exit_when_done', False, bool)
        diagnostics = load_config()
        self._done_at: Optional[float] = None
        control = params.load(ControlConfig, 'control')
        self.period = control.common.period
        self.controller = make_controller(self.name, control, params.load(RobotGeometry, 'robot'))
        self.trajectory = load_trajectory()
        self.controller.reset(self.trajectory)
        self.odom_in_world = self.trajectory.start_pose()
        self._lock = threading.Lock()
        self._estimate: Optional[Estimate] = None
        self._status = ''
        self._status_lock = threading.Lock()
        self._driven = PathTrail(self.config.path_spacing, self.config.path_poses)
        self._last_path_publish = -1e9
        self.rejected = 0
        self._paused = 0.0                       # s of ROS time spent holding, not run time
        self._hold_since: Optional[float] = None
        self._last_step: Optional[float] = None  # ROS time of the last control step
        self._fault: Optional[str] = None        # why the watch thread holds the robot
        self._progress_saved = None
        self._last_used: Optional[float] = None  # stamp of the estimate of the last command
        self._subscribers_held = 0               # cmd_vel subscribers when the hold began
        self._announce = 0                       # announcements of /cmd_vel still to make
        self._pose_publisher = ''                # the node the newest estimate came from
        self._lost: Optional[str] = None         # its estimator's word that the estimate was lost this run
        q = self.config.queue_size
        self.cmd_pub = publisher(ros.topics.cmd_vel, Twist, queue_size=q)
        stamped_topic = params.private('cmd_vel_stamped', '', str)
        self.stamped_pub = publisher(stamped_topic, TwistStamped, queue_size=q) if stamped_topic else None
        self.error_pub = publisher(ros.topics.tracking_error, Vector3Stamped, queue_size=q)
        self.reference_pub = publisher(ros.topics.reference_pose, PoseStamped, queue_size=q)
        self.path_pub = publisher(ros.topics.driven_path, Path, queue_size=2)
        self.status_pub = publisher(ros.topics.controller_status, String, queue_size=2, latch=True)
        self.watchdog = ReachableWatchdog(ros.watchdog.period, ros.watchdog.checks)
        # the robot's clock against this one's, from the estimates' stamps (acted on off sim time)
        self.clock_offset = ClockOffsetMonitor(f'the pose estimates on {rospy.resolve_name(ros.topics.dead_reckoning)}',
                                               diagnostics.clock_offset)
        self.pose_sub = self.watchdog.subscribe(ros.topics.dead_reckoning, rospy.AnyMsg, self.on_pose, q)
        self.watchdog.subscribe(DIAGNOSTICS, DiagnosticArray, self.on_diagnostics, q)
        self.pose_monitor = SensorMonitor(self.pose_sub.resolved_name, diagnostics.pose,
                                          'is the estimator running, and are its sensors arriving '
                                          '(see its status)?')
        self.master = MasterMonitor(rospy.get_name())
        self.clock = (ClockMonitor(diagnostics.clock_stall, CLOCK_JUMP)
                      if rospy.get_param('/use_sim_time', False) else None)
        self.check_clock_offset = self.clock is None
        self.diagnostics = DiagnosticsPublisher(diagnostics.period, self.name)
        self.watchdog.start()
        self._resume_progress()
        if self._done_at is None:
            self._set_status('waiting for a pose estimate')
        self.timer = rospy.Timer(rospy.Duration(self.period), self.on_timer, reset=True)
        self._watcher = threading.Thread(target=self._watch, name='controller-watch', daemon=True)
        self._watcher.start()
        rospy.on_shutdown(self._say_stopped)
        rospy.loginfo(f'{self.name} controller on the {self.pose_source} estimate '
                      f'{self.pose_sub.resolved_name} at '
                      f'{control.common.rate_hz:g} Hz, path {self.trajectory.length:.3f} m')

    # -------------------------------------------------------------------- input
    def on_pose(self, msg: rospy.AnyMsg) -> None:
        now = rospy.get_time()
        try:
            est = wire.estimate(msg._buff, msg._connection_header.get('md5sum', ''))
        except convert.RejectedMessage as exc:
            self.rejected += 1
            self.pose_monitor.rejected(exc.reason, now)
            rospy.logwarn_throttle(10.0, f'pose estimate rejected ({self.rejected} so far): {exc.detail}')
            return
        self.pose_monitor.reading(now, est.stamp)
        self.clock_offset.reading(now, est.stamp)
        with self._lock:
            self._estimate = est
            self._pose_publisher = msg._connection_header.get('callerid', '')

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        """Note the pose publisher's word that its estimate was lost (``estimate_lost``)."""
        name = f'{self._pose_publisher}: estimate'
        for status in msg.status:
            if status.name == name and any(kv.key == LOST_KEY and kv.value == 'true' for kv in status.values):
                with self._lock:
                    if self._lost is None:
                        self._lost = status.message
                        rospy.logwarn(f'{self.name} controller: the estimate was reported lost '
                                      f'({status.message}): this run cannot end at the goal')

    # -------------------------------------------------------------------- control
    def on_timer(self, event) -> None:
        try:
            self._step()
        except rospy.ROSException:             # publishing while shutting down
            pass

    def _step(self) -> None:
        now = rospy.get_time()
        with self._lock:
            if self._last_step is not None and now < self._last_step - CLOCK_JUMP:
                self._new_run(now)
            self._last_step = now
            est, fault = self._estimate, self._fault
        if fault is not None:
            return self._hold(now, f'holding: {fault}')
        if self._done_at is not None:          # the run is over: zero, and maybe the exit
            return self._after_end(now)
        if est is None:
            return self._hold(now, 'waiting for a pose estimate')
        if self.check_clock_offset:
            if math.isnan(self.clock_offset.offset(now)):    # too few estimates to judge their stamps
                return self._hold(now, 'waiting for a pose estimate')
            if self.clock_offset.level(now) == Level.ERROR:
                rospy.logwarn_throttle(5.0, self.clock_offset.health(now).message)
                return self._hold(now, f'{CLOCK_OFFSET}: {self.clock_offset.summary(now)} (see '
                                       f'/diagnostics, clock offset); synchronise the clocks '
                                       f'(chrony, docs/ros.md)')
        age = now - est.stamp
        if age < -CLOCK_JUMP:                  # from before the clock jumped back
            with self._lock:
                self._estimate = None
            return self._hold(now, 'waiting for a pose estimate')
        if age > self.config.pose_timeout:
            rospy.logwarn_throttle(5.0, f'the pose estimate is {age:.2f} s old: holding still')
            return self._hold(now, f'holding: the pose estimate is older than '
                                   f'{self.config.pose_timeout:g} s; check the estimator\'s '
                                   f'status and the link to the robot')
        if self._last_used is not None and est.stamp <= self._last_used:
            return                             # no new estimate: no command from an old one
        self._last_used = est.stamp
        if self._hold_since is not None:       # resume: the hold is not run time
            held = now - self._hold_since
            self._paused += held
            self._hold_since = None
            if held >= ANNOUNCE_AFTER:
                self._announce = ANNOUNCE_TIMES
        world_est = frames.estimate_in(self.odom_in_world, est)
        try:
            out = self.controller.step(world_est, now - self._paused)
        except Exception as exc:   # a failing control law must not leave a stale command behind
            rospy.logerr_throttle(5.0, f'{self.name} step failed: {exc!r}')
            return self._hold(now, f'error: {self.name} step failed ({exc})')
        twist = plant_convert.twist_from_body_twist(out.cmd)
        self.cmd_pub.publish(twist)
        if self.stamped_pub is not None:
            self._publish_stamped(twist, est.stamp)
        error = out.closest.error_of(world_est.x, world_est.y, world_est.theta)
        self.error_pub.publish(convert.tracking_error_msg(error, now))
        self.reference_pub.publish(convert.pose_stamped_from_reference(out.reference, now,
                                                                       self.frames.world))
        self._record_driven(est, now)
        if out.done:
            self._done_at = now
            with self._lock:
                lost = self._lost
            reason = LOST_REASON if lost is not None and out.reason == GOAL_REACHED else out.reason
            self._set_status(f'done: {reason}')
        else:
            self._set_status('running')

    def _publish_stamped(self, twist: Twist, estimate_stamp: float) -> None:
        msg = TwistStamped(twist=twist)
        msg.header.stamp = convert.sec_to_stamp(estimate_stamp)
        msg.header.frame_id = self.frames.base_link
        self.stamped_pub.publish(msg)

    def _new_run(self, now: float) -> None:
        """The clock jumped back (a restarted simulation): the trajectory from its start."""
        rospy.logwarn(f'ROS time jumped back from {self._last_step:.3f} s to {now:.3f} s (a new '
                      f'simulation run): starting the trajectory over')
        self.controller.reset(self.trajectory)
        self._estimate = None
        self._last_used = None
        self._done_at = None
        self._paused = 0.0
        self._hold_since = None
        self._lost = None
        self._driven.clear()
        self._last_path_publish = -1e9

    def _after_end(self, now: float) -> None:
        """After the end the controller is not stepped again: it commands zero for good."""
        self.cmd_pub.publish(plant_convert.twist_from_body_twist(BodyTwist(now, 0.0, 0.0)))
        if self.exit_when_done and now - self._done_at >= EXIT_HOLD:
            rospy.signal_shutdown(f'run over ({self._status})')

    def _hold(self, now: float, status: str) -> None:
        self.cmd_pub.publish(plant_convert.twist_from_body_twist(BodyTwist(now, 0.0, 0.0)))
        if self._hold_since is None:
            self._hold_since = now
            self._subscribers_held = self.cmd_pub.get_num_connections()
        self._set_status(status)

    def _record_driven(self, est: Estimate, now: float) -> None:
        self._driven.add(est.pose)
        if now - self._last_path_publish >= DRIVEN_PATH_PERIOD:
            self._last_path_publish = now
            if not self.path_pub.get_num_connections():
                return          # not latched: a message of up to path_poses poses for nobody
            self.path_pub.publish(self._driven.message(now, self.frames.odom))

    def _set_status(self, status: str) -> None:
        with self._status_lock:          # the control timer and the watch thread both set it
            if status == self._status or self._status.startswith(STOPPED):   # the last word
                return
            self._status = status
            self.status_pub.publish(String(data=status))
            if status.startswith('done'):
                rospy.loginfo(f'{self.name} controller {status}')
            elif status.startswith(('holding', 'error')):
                rospy.logwarn(f'{self.name} controller {status}')

    # -------------------------------------------------------------------- wall-time watch
    def _watch(self) -> None:
        """Master, clock, progress and diagnostics, on wall time: they must go on when the ROS
        clock (a simulated plant's /clock) stops."""
        next_master = next_progress = next_zero = next_announce = 0.0
        master = self.master.check()
        while not rospy.is_shutdown():
            time.sleep(WATCH_PERIOD)
            wall, now = time.monotonic(), rospy.get_time()
            if wall >= next_master:
                next_master = wall + MASTER_PERIOD
                master = self.master.check()
            stalled = False
            if self.clock is not None:
                self.clock.tick(wall, now)
                stalled = self.clock.is_stalled(wall)
            fault = master.message if master.level == Level.ERROR else None
            with self._lock:
                self._fault = fault
            try:
                if stalled and wall >= next_zero:     # the control timer stands with the clock
                    next_zero = wall + self.period
                    self.cmd_pub.publish(Twist())
                    self._set_status(CLOCK_STOPPED)
                elif fault is not None and self._status != f'holding: {fault}':
                    self.cmd_pub.publish(Twist())     # at once, not at the next control step
                if wall >= next_progress:
                    next_progress = wall + PROGRESS_PERIOD
                    self._save_progress()
                if self._announce and wall >= next_announce:
                    next_announce = wall + ANNOUNCE_PERIOD
                    self._announce_cmd_vel()
                self.diagnostics.update(now, self.healths(now, master, wall))
            except rospy.ROSException:                # shutting down
                return

    def healths(self, now: float, master: Health, wall: float) -> list[Health]:
        status = self._status
        if status == 'running' or status.startswith('done'):
            level = Level.OK
        elif status.startswith(('error', CLOCK_OFFSET)) \
                or (status.startswith('holding') and self._fault is not None) \
                or (self.clock is not None and self.clock.is_stalled(wall)):
            level = Level.ERROR
        else:
            level = Level.WARN
        tracker = self.controller.tracker
        message = status if level == Level.OK else f'{status} (commanding zero)'
        values = (('status', status), ('controller', self.name),
                  ('progress_m', f'{tracker.s:.3f}'), ('path_m', f'{self.trajectory.length:.3f}'),
                  ('held_s', f'{self._paused + (now - self._hold_since if self._hold_since is not None else 0.0):.1f}'))
        stalled = self.clock.stalled_for(wall) if self.clock is not None and self.clock.is_stalled(wall) else 0.0
        out = [Health('control', level, message, values), self.pose_monitor.health(now + stalled), master]
        out.append(self.clock.health(wall) if self.clock is not None else self.clock_offset.health(now))
        return out

    def _announce_cmd_vel(self) -> None:
        """Announce /cmd_vel to the master again after a long hold, until the subscribers it had
        are back: a subscriber across the link whose connection the outage dropped (the plant)
        is told by the master where the publisher is and connects again, whatever its own
        watchdog is doing."""
        if self.cmd_pub.get_num_connections() >= self._subscribers_held:
            self._announce = 0
            return
        self._announce -= 1
        if self.master.register_publisher(self.cmd_pub.resolved_name, Twist._type, rospy.get_node_uri()):
            rospy.loginfo(f'{self.cmd_pub.resolved_name}: {self.cmd_pub.get_num_connections()} of '
                          f'{self._subscribers_held} subscribers after the hold; announced again')

    # -------------------------------------------------------------------- restarts
    def _save_progress(self) -> None:
        progress = {'s': round(float(self.controller.tracker.s), 4),
                    'done': self._status[len('done: '):] if self._status.startswith('done') else ''}
        if progress != self._progress_saved and self.master.set_param(
                rospy.resolve_name(PROGRESS_PARAM), progress):
            self._progress_saved = progress

    def _resume_progress(self) -> None:
        """A restarted controller (respawn) takes up the run where its predecessor left it."""
        saved = rospy.get_param(PROGRESS_PARAM, None)
        if not isinstance(saved, dict):
            return
        s = saved.get('s', 0.0)
        done = saved.get('done', '')
        if isinstance(done, str) and done:
            self._done_at = -math.inf
            self.exit_when_done = False           # it ended (and exited) already
            self._set_status(f'done: {done}')
            rospy.loginfo(f'{self.name} controller restarted after the run was over ({done}): '
                          f'holding still')
        elif isinstance(s, (int, float)) and 0.0 < s <= self.trajectory.length:
            self.controller.tracker.reset(float(s))
            rospy.loginfo(f'{self.name} controller restarted: resuming the trajectory at '
                          f'{s:.3f} m of {self.trajectory.length:.3f} m')
        self._progress_saved = saved

    def _say_stopped(self) -> None:
        """rospy's shutdown hook (run before its publishers close): unless the run is over, the
        last status says the controller stopped, so that no subscriber is left with 'running'
        from a controller that is gone; a moment for it to go out."""
        with self._status_lock:
            last = self._status
        if not last.startswith('done'):
            self._set_status(f'{STOPPED}the controller node ended ({last})')
            time.sleep(SHUTDOWN_FLUSH)

    def shutdown(self) -> None:
        """Leave the robot with a zero command (the plant's guard would stop it anyway)."""
        try:
            self.cmd_pub.publish(Twist())
        except rospy.ROSException:
            pass


def main() -> None:
    run_node('lqr_DR', ControllerNode)
