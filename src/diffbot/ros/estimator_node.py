"""An estimator node: one diffbot.estimation pipeline between the plant's topics and an Odometry.

The paper's graph runs two: /robot_state_estimate/dead_reckoning publishing /robot_pose_estimated
and /robot_state_estimate/ekf publishing /robot_pose_ekf.

Private parameters: ``~estimator`` (ekf | ekf_paper | dead_reckoning), ``~pose_topic`` (default
by estimator: the dead_reckoning or ekf topic of /diffbot/ros/topics), ``~publish_tf`` (bool:
broadcast odom -> base_link; exactly one estimator of a graph does). For another robot
(launch/ekf.launch): a topic per optional sensor of the contract (diffbot.bag.contract
OPTIONAL_SENSORS: ``~odom_topic``, a base's nav_msgs/Odometry whose twist is fused; '' off),
``~use_joint_states`` (bool, default true), ``~imu_orientation`` (bool: fuse the IMU's absolute
yaw), ``~imu_mount`` ('auto', the default: none when the IMU's messages are in base_link, else
base_link -> their frame from TF, the configured mount until it is found; 'tf' the same; 'config'
or '' the configured mount; or "YAW PITCH ROLL" in radians), ``~odom_combined_topic``
(robot_pose_ekf's geometry_msgs/PoseWithCovarianceStamped output; '' off).
Subscribes: joint_states (sensor_msgs/JointState), imu (sensor_msgs/Imu) and the optional
sensors' topics that are set, all taken as bytes (rospy.AnyMsg) and decoded by diffbot.ros.wire
(a publisher of another type is rejected and counted, 'wrong_type'), and cmd_vel
(geometry_msgs/Twist, stamped on arrival with this node's clock, as a bag records it).
Publishes: nav_msgs/Odometry, pose in odom (origin at the robot's start) and twist in base_link,
with their covariances, and with ``~publish_tf`` the same pose as TF (built only while /tf has a
subscriber); at most ``publish_rate`` estimates per second of message time (the first of each
period: diffbot.estimation.throttle); and /diagnostics (below).

Each message is put in the inbox with its arrival time, in arrival order. Reading the inbox
decodes each message, counts it in its stream's monitor and hands the readings of the pass, in
arrival order, to the pipeline, which puts them in stamp order (diffbot.estimation.ordering: how
the topics' threads interleave does not matter; a command counts at its arrival) as
``python -m diffbot replay`` does for a bag, so that online and offline estimates agree. The
inbox is read when a message comes that may give an estimate to publish (its header's stamp
starts a publish period), when DEFER_AT_MOST messages wait (or the inbox is full), and before
each health evaluation; a command waits for the next reading (it gives no estimate, and it keeps
its place in arrival order). So the messages between two publications are read together, in one
pass and one call of the compiled pipeline, and every estimate to publish is published as soon
as its messages are in. One thread at a time reads, the subscriber thread that finds the feed
lock free; one that finds it taken leaves its message to the holder, which looks at the inbox
again after letting go.

Health (diffbot.diagnostics, configuration /diffbot/diagnostics): every input topic has a
monitor (rate, age, delay, rejections; a flood above its max_rate; its publishers, two at once
named; the IMU also frozen and clipped readings, the encoders frozen while a motion is
commanded; readings the pipeline rejected as stamped in the future, with the publisher that
sent them), and the estimate its own status: degraded (WARN) while a fused sensor is unusable,
the filter going on with the others and the commands while its covariance grows, ERROR with
none; WARN for STOPPED_REPORT s after this process did not run (stopped, starved); WARN from
LOST_WARN readings dropped out of order in LOST_WINDOW s, ERROR (lost, key ``estimate_lost``
true, which the controller reads) once every fused sensor lost a second's worth. They are published on /diagnostics every
``diagnostics.period`` s of wall time and at once on a change of level. IMU readings found
frozen (the same values again and again) are not fused (counted as rejected ``imu/frozen``);
readings at the sensor's range (clipped) are reported and left to the filter's gate, which
rejects a rate that disagrees with the encoders (the orientation of such a reading is good).
A node that fuses the gyro also compares its turns with the wheels' (diffbot.estimation.gyro_check,
'gyro vs wheels', with the IMU mount in use and where it came from): a gyro that turns against
them, or does not follow them, is WARN and a warning in the log that names the likely fix.
Off simulated time the node also reports the offset between the clock that stamps the sensor
readings (the robot's) and its own, from their arrival times (diffbot.clock_offset, 'clock
offset'; under use_sim_time it reports its ROS clock instead, since every node then runs on the
one /clock). The readings are fed with their stamps as they are: the controller holds the robot
while the offset is at ERROR (docs/ros.md, "Clocks").

A clock that jumps back (a simulation restarted, a bag played in a loop: ROS time and the
readings' stamps both go back by more than ``ekf.clock_jump_back``) starts the estimate over:
the readings waiting for their turn are dropped, the stamp order starts afresh, and the pipeline
resets its estimator to the initial pose at the new time.
"""
from __future__ import annotations

import dataclasses
import functools
import math
import threading
import time
from collections import Counter, deque
from typing import Optional

import rospy
import tf2_ros
from geometry_msgs.msg import PoseWithCovarianceStamped, Twist
from nav_msgs.msg import Odometry

from diffbot.bag.contract import OPTIONAL_SENSORS
from diffbot.clock_offset import ClockOffsetMonitor
from diffbot.diagnostics import FROZEN, ClockMonitor, Health, Level, SensorMonitor, estimator_health
from diffbot.estimation import ESTIMATORS, SENSORS_USED, EstimationConfig, Pipeline, records
from diffbot.estimation.gyro_check import GyroWheelCheck, mount_text
from diffbot.estimation.mount import ImuMount, parse_mount
from diffbot.estimation.throttle import PublishThrottle
from diffbot.kinematics import RobotGeometry
from diffbot.ros import convert, params, plant_convert, wire
from diffbot.ros.diagnostics import DiagnosticsPublisher, ReachableWatchdog, load_config
from diffbot.ros.runner import run_node
from diffbot.ros.watchdog import publisher
from diffbot.types import Estimate

INBOX_FACTOR = 5               # messages the inbox holds: this many subscriber queues
DEFER_AT_MOST = 32             # messages left in the inbox for a later one to read (fewer in a smaller inbox)
HEALTH_PERIOD = 0.25           # s of wall time between health evaluations (published when due: a change of level within this)
MOVING = 1e-3                  # m/s or rad/s: a command above this should make the wheels turn
OUT_OF_ORDER = 'order/out_of_order'
STOPPED_AFTER = 1.0            # s of wall time the health thread overslept by: the process was stopped or starved
STOPPED_REPORT = 5.0           # s of wall time a pause of the process is reported (WARN) after it ended
LOST_WINDOW = 2.0              # s of wall time over which readings dropped out of order are counted
LOST_WARN = 25                 # readings dropped out of order in the window that make the estimate degraded (WARN)

#: Which input stream a rejection key (``prefix/reason``) of the pipeline or its filter is about.
REJECTION_STREAMS = {'wheels': 'joint_states', 'encoders': 'joint_states', 'imu': 'imu',
                     'gyro': 'imu', 'imu_orientation': 'imu', 'odometry': 'odometry',
                     'command': 'cmd_vel'}
AUTO_MOUNT = ('auto', 'tf')    # ~imu_mount values: from the messages' frame and TF
CONFIG_MOUNT = ('config', '')  # ~imu_mount values: config/estimation.yaml's
PLANT_CHECK = 'is the plant (or the robot driver) running and the link to the robot up?'


class EstimatorNode:
    def __init__(self):
        ros = params.load_ros_config()
        self.config = ros.estimator
        self.frames = ros.frames
        self.name = params.choice('estimator', 'ekf', ESTIMATORS)
        default_topic = {'dead_reckoning': ros.topics.dead_reckoning,
                         'gyro_odometry': ros.topics.gyro_odometry}.get(self.name, ros.topics.ekf)
        self.pose_topic = params.private('pose_topic', default_topic, str)
        self.publish_tf = params.private('publish_tf', False, bool)
        geometry = params.load(RobotGeometry, 'robot')
        estimation = params.load(EstimationConfig, 'estimation')
        optional = {s.kind: params.private(f'{s.flag}_topic', '', str) for s in OPTIONAL_SENSORS}
        use_joint_states = params.private('use_joint_states', True, bool)
        if params.private('imu_orientation', False, bool):
            sensors = estimation.sensors
            estimation = dataclasses.replace(estimation, sensors=dataclasses.replace(
                sensors, imu_orientation=dataclasses.replace(sensors.imu_orientation, fuse=('yaw',))))
        self.mount_source = params.private('imu_mount', 'auto', str)
        mount = None
        if self.mount_source not in AUTO_MOUNT + CONFIG_MOUNT:
            mount = ImuMount(parse_mount(self.mount_source))
        diagnostics = load_config()
        self.pipeline = Pipeline(self.name, geometry, estimation, mount=mount, ordered=True)
        self.mount_used = (f"'{mount_text(mount)}', as given" if mount is not None else
                           f"'{mount_text(self.pipeline.mount)}' from config/estimation.yaml")
        self.gyro_check = None                   # the gyro against the wheels, when both are fused
        if 'imu' in SENSORS_USED[self.name] and (use_joint_states or optional.get('odometry')):
            self.gyro_check = GyroWheelCheck(geometry, self.pipeline.mount, estimation.gyro_check,
                                             fix=f"the estimator's ~imu_mount '{{mount}}' (ekf.launch imu_mount:=...)")
        self._gyro_verdict = None
        self.clock_jump_back = estimation.ekf.clock_jump_back
        # ROS time, s: rospy.get_time's value, without its Time object off simulated time
        self._now = rospy.get_time if rospy.get_param('/use_sim_time', False) else time.time
        self.tf_buffer = None
        if self.mount_source in AUTO_MOUNT and 'imu' in SENSORS_USED[self.name]:
            self.mount_used += f' until the IMU\'s frame is known'
            self.tf_buffer = tf2_ros.Buffer()       # listening until the mount is found (_mount_of_frame)
            self._tf_listener = tf2_ros.TransformListener(self.tf_buffer)
        self.rejected: Counter = Counter()       # readings this node did not feed, by reason
        self._count_lock = threading.Lock()
        self._feed_lock = threading.Lock()       # one pass at a time through the pipeline
        self._throttle = PublishThrottle(self.config.publish_rate)   # which estimates are published
        self._inbox: deque = deque()             # (stream, arrival time, message) waiting to be read
        self._readers = {'joint_states': self._joint_state, 'imu': self._imu, 'cmd_vel': self._cmd_vel,
                         **{s.kind: functools.partial(self._optional, s.kind) for s in OPTIONAL_SENSORS}}
        self._inbox_size = INBOX_FACTOR * self.config.queue_size
        self._read_at = min(DEFER_AT_MOST, self._inbox_size)   # messages waiting that are read anyway
        self._batch = records.readings(self._inbox_size + 1)   # the readings of one pass
        self._batched = 0
        self._reading = records.readings(1)      # the message being read (an array of one)
        self.inbox_max = 0                       # deepest the inbox has been
        self.published = 0                       # estimates published
        self.resets = 0                          # clock jumps back handled
        self._newest = -math.inf                 # newest sensor stamp taken, s
        self._heard = -math.inf                  # newest arrival (ROS time of receipt), s
        self._stopped: Optional[tuple] = None    # (wall time it ended, s it lasted): the last pause of this process
        self._lost = deque()                     # (wall time, stream, readings dropped out of order) in the last LOST_WINDOW
        self._latest: Optional[Estimate] = None  # newest estimate published, for the diagnostics
        self._moving = False                     # the last command asks the wheels to turn
        self._reporter = threading.Thread(target=self._report, name='diagnostics', daemon=True)
        q = self.config.queue_size
        self.odom_pub = publisher(self.pose_topic, Odometry, queue_size=q)
        self._odometry_msg = Odometry()          # filled in for each estimate published
        self.tf = tf2_ros.TransformBroadcaster() if self.publish_tf else None
        combined = params.private('odom_combined_topic', '', str)
        self.combined_pub = publisher(combined, PoseWithCovarianceStamped, queue_size=q) if combined else None
        self.watchdog = ReachableWatchdog(ros.watchdog.period, ros.watchdog.checks)
        self.monitors: dict[str, SensorMonitor] = {}
        # the robot's clock against this one's, from the sensors' stamps (reported off sim time)
        self.clock_offset = ClockOffsetMonitor('the sensor readings', diagnostics.clock_offset)
        if use_joint_states:
            self._watch('joint_states', ros.topics.joint_states, rospy.AnyMsg, self.on_joint_state, q,
                        diagnostics.joint_states, PLANT_CHECK,
                        frozen_hint='while a motion is commanded: both wheels are blocked, or the '
                                    'encoders or their driver are stuck; see the plant\'s '
                                    'diagnostics (the readings are still used)',
                        frozen_level=Level.WARN)
        for kind, topic in optional.items():
            if topic:
                self._watch(kind, topic, rospy.AnyMsg, functools.partial(self.on_optional, kind), q,
                            getattr(diagnostics, kind, diagnostics.odometry), 'is its driver running?')
        if 'imu' in SENSORS_USED[self.name]:     # dead reckoning does not read it at all
            self._watch('imu', ros.topics.imu, rospy.AnyMsg, self.on_imu, q, diagnostics.imu,
                        'is the IMU node (or the simulated plant) running and the link up?')
        self._watch('cmd_vel', ros.topics.cmd_vel, Twist, self.on_cmd_vel, q, diagnostics.cmd_vel,
                    'is the controller running?')
        # The sensors the estimator fuses (commands are inputs).
        self.fused = [s for s in self.monitors if s != 'cmd_vel']
        self.diagnostics = DiagnosticsPublisher(diagnostics.period, self.name)
        self.clock = (ClockMonitor(diagnostics.clock_stall, self.clock_jump_back)
                      if rospy.get_param('/use_sim_time', False) else None)
        self.watchdog.start()
        self._reporter.start()
        rospy.on_shutdown(self._summary)
        rospy.loginfo(f'{self.name} estimator publishing {rospy.resolve_name(self.pose_topic)}'
                      f'{" and TF " + self.frames.odom + " -> " + self.frames.base_link if self.tf else ""}')

    def _watch(self, stream: str, topic: str, data_class, callback, queue_size: int, config,
               check: str, **monitor_options) -> None:
        """Subscribe ``topic`` through the watchdog, with a health monitor for the stream
        (made first: the callback may run before subscribe returns)."""
        self.monitors[stream] = SensorMonitor(rospy.resolve_name(topic), config, check, **monitor_options)
        self.watchdog.subscribe(topic, data_class, callback, queue_size)

    # -------------------------------------------------------------------- inputs
    def on_joint_state(self, msg: rospy.AnyMsg) -> None:
        self._receive('joint_states', msg, wire.header_stamp(msg._buff))

    def on_imu(self, msg: rospy.AnyMsg) -> None:
        self._receive('imu', msg, wire.header_stamp(msg._buff))

    def on_optional(self, kind: str, msg: rospy.AnyMsg) -> None:
        self._receive(kind, msg, wire.header_stamp(msg._buff))

    def on_cmd_vel(self, msg: Twist) -> None:
        self._receive('cmd_vel', msg, None)

    def _receive(self, stream: str, msg, stamp: Optional[float]) -> None:
        """Put a message in the inbox with its arrival time; read the inbox if the message may
        give an estimate to publish (the module docstring). stamp: s, its header's (NaN when
        unknown: read at once), None for a command (it gives no estimate: read with the next)."""
        now = self._now()
        if len(self._inbox) >= self._inbox_size:    # feeding cannot keep up: drop, count, say so
            self._count(f'{stream}/backlog')
            rospy.logwarn_throttle(5.0, f'{self.name}: {len(self._inbox)} messages waiting; '
                                        f'dropping {stream} messages')
            return
        self._inbox.append((stream, now, msg))
        if len(self._inbox) >= self._read_at or (stamp is not None and (
                math.isnan(stamp) or self._throttle.starts_period(stamp))):
            self._drain()

    def _blank_reading(self):
        """The reading the message being read is decoded into, emptied."""
        self._reading[0] = records.BLANK_READING
        return self._reading[0]

    def _joint_state(self, now: float, msg: rospy.AnyMsg) -> None:
        monitor = self.monitors['joint_states']
        r = self._blank_reading()
        try:
            wire.joint_state(msg._buff, msg._connection_header.get('md5sum', ''), r)
        except convert.RejectedMessage as exc:
            monitor.rejected(exc.reason, now)
            return self._reject('joint_states', exc)
        monitor.reading(now, float(r['stamp']), (float(r['left']), float(r['right'])), changing=self._moving,
                        publisher=_publisher(msg))
        self._clock_reading(now, float(r['stamp']))
        self._take(now, float(r['stamp']))

    def _imu(self, now: float, msg: rospy.AnyMsg) -> None:
        monitor = self.monitors['imu']
        r = self._blank_reading()
        try:
            frame_id, values = wire.imu(msg._buff, msg._connection_header.get('md5sum', ''), r)
        except convert.RejectedMessage as exc:
            monitor.rejected(exc.reason, now)
            return self._reject('imu', exc)
        verdict = monitor.reading(now, float(r['stamp']), values, ranged=values[:3], publisher=_publisher(msg))
        self._clock_reading(now, float(r['stamp']))
        if verdict == FROZEN:          # stale values, orientation included: not fused
            count = self._count('imu/frozen')
            rospy.logwarn_throttle(5.0, f'{self.name}: the IMU repeats the same reading: not fused '
                                        f'({count} so far); see /diagnostics')
            return
        if self.tf_buffer is not None:
            self._mount_of_frame(frame_id)
        self._take(now, float(r['stamp']))

    def _optional(self, kind: str, now: float, msg: rospy.AnyMsg) -> None:
        """An optional sensor's message (nav_msgs/Odometry: the one type they have)."""
        monitor = self.monitors[kind]
        r = self._blank_reading()
        try:
            wire.odometry(msg._buff, msg._connection_header.get('md5sum', ''), r, records.KINDS.index(kind))
        except convert.RejectedMessage as exc:
            monitor.rejected(exc.reason, now)
            return self._reject(kind, exc)
        monitor.reading(now, float(r['stamp']), publisher=_publisher(msg))
        self._clock_reading(now, float(r['stamp']))
        self._take(now, float(r['stamp']))

    def _clock_reading(self, now: float, stamp: float) -> None:
        """A reading's stamp (s) and arrival (s) to the clock-offset measurement, unless the
        pipeline rejects the reading as stamped in the future: a forged stamp says nothing of
        the robot's clock (a robot clock that far ahead shows as those rejections instead)."""
        if not self.pipeline.stamped_ahead(stamp, now):
            self.clock_offset.reading(now, stamp)

    def _mount_of_frame(self, imu_frame: str) -> None:
        """The IMU's mount from its messages' frame: none in base_link, else TF's base_link -> that
        frame, looked up until it is found; it goes into the pass as a mount reading, applied from
        the next reading on."""
        base = self.frames.base_link
        if imu_frame.lstrip('/') == base.lstrip('/'):
            q, self.mount_used = (0.0, 0.0, 0.0, 1.0), f"none: the IMU's messages are in {base}"
        else:
            try:
                r = self.tf_buffer.lookup_transform(base, imu_frame, rospy.Time(0)).transform.rotation
            except (tf2_ros.LookupException, tf2_ros.ConnectivityException, tf2_ros.ExtrapolationException):
                rospy.logwarn_throttle(10.0, f'{self.name}: no transform {base} -> {imu_frame} yet; using '
                                             f'the configured IMU mount')
                return
            q = (r.x, r.y, r.z, r.w)
            self.mount_used = f"'{mount_text(ImuMount.from_quaternion(q))}' from TF {base} -> {imu_frame}"
        self._batch[self._batched] = records.BLANK_READING
        mount = self._batch[self._batched]
        mount['kind'], mount['stamp'], mount['orientation'] = records.MOUNT, self._now(), q
        self._batched += 1
        self.tf_buffer = None
        self._tf_listener.unregister()              # /tf is not needed any more
        rospy.loginfo(f'{self.name}: IMU mount {self.mount_used}')

    def _cmd_vel(self, now: float, msg: Twist) -> None:
        if now <= 0.0:          # use_sim_time and no /clock yet
            return
        cmd = plant_convert.body_twist_from_twist(msg, now)
        self.monitors['cmd_vel'].reading(now, publisher=_publisher(msg))
        self._moving = abs(cmd.v) > MOVING or abs(cmd.omega) > MOVING
        r = self._blank_reading()
        r['kind'], r['stamp'], r['v'], r['omega'] = records.COMMAND, now, cmd.v, cmd.omega
        r['arrival'] = now
        self._append(r)

    def _take(self, now: float, stamp: float) -> None:
        """The sensor reading just decoded, received at ROS time ``now`` (its arrival, s), goes
        into the pass; a clock that jumped back starts the estimate over first: ROS time went
        back (``now`` behind the newest arrival) and the stamps with it. A stamp far behind the
        newest alone is no evidence (the newest may be a reading stamped in the future, which the
        pipeline rejects)."""
        self._reading[0]['arrival'] = now
        jump = self.clock_jump_back
        if now < self._heard - jump and stamp < self._newest - jump:
            self._start_over(now, stamp)
        elif stamp > self._newest:
            self._newest = stamp
        self._heard = max(self._heard, now)
        self._append(self._reading[0])

    def _append(self, r) -> None:
        self._batch[self._batched] = r
        self._batched += 1

    def _drain(self) -> None:
        """Read the inbox's messages, oldest first, and feed their readings to the pipeline in
        one pass, if no other thread does (the module docstring)."""
        read = self._readers
        while self._inbox and self._feed_lock.acquire(blocking=False):
            try:
                while self._inbox and self._batched < self._batch.size - 2:     # a mount and a reading fit
                    stream, now, msg = self._inbox.popleft()
                    depth = len(self._inbox)
                    if depth > self.inbox_max:
                        self.inbox_max = depth
                    read[stream](now, msg)
                self._run_pass()
            except rospy.ROSException:      # publishing while shutting down
                pass
            finally:
                self._feed_lock.release()

    def _run_pass(self) -> None:
        """The readings of the pass through the pipeline; the estimates that are due published."""
        if not self._batched:
            return
        if self.gyro_check is not None:
            self.gyro_check.keep(self._batch[:self._batched])
        made = self.pipeline.feed(self._batch[:self._batched])
        self._batched = 0
        for i in self._throttle.due(made['stamp'].tolist()):
            self._latest = records.estimate_of(made[i], self.name)
            self._publish(self._latest)

    def _start_over(self, now: float, stamp: float) -> None:
        """The clock jumped back (a reading stamped well before the newest one while ROS time
        went back too; a late reading alone, a backlog after a lost link, is the stamp order's
        business): feed what the pass holds before this reading, drop what waits, order afresh;
        the pipeline resets its estimator at this reading."""
        self.resets += 1
        rospy.logwarn(f'{self.name}: the clock jumped back from {self._newest:.3f} s to '
                      f'{stamp:.3f} s (a restarted simulation or a looping bag): starting the '
                      f'estimate over')
        self._run_pass()
        dropped = 0
        while self._inbox:
            self._inbox.popleft()
            dropped += 1
        self._count('clock/dropped_on_reset', dropped)
        self.pipeline.restart_ordering()
        self._throttle.reset()
        self._newest = stamp
        self._heard = now
        self._latest = None

    def _pipeline_rejections(self) -> dict:
        """The pipeline's rejection counts so far (its stamp order's drops included), the inbox
        read first (for the diagnostics thread: the monitors then know every message received;
        messages that came while it held the feed lock are read after)."""
        self._drain()
        with self._feed_lock:
            counts = dict(self.pipeline.rejections)
            counts.update({f'{OUT_OF_ORDER}/{kind}': n for kind, n in self.pipeline.ordering.dropped_from.items()})
        self._drain()
        return counts

    def _summary(self) -> None:
        self._drain()
        with self._feed_lock:            # the counts of one moment: no reading is being fed
            received = {s: m.received for s, m in self.monitors.items() if s != 'cmd_vel'}
            waiting = len(self.pipeline.ordering)
            rejected = dict(Counter(self.pipeline.rejections) + self.rejected)
            accepted = dict(self.pipeline.stats.accepted)
        dropped = ''
        if self.pipeline.ordering.dropped:
            dropped = f', the first reading dropped out of order stamped {self.pipeline.ordering.first_dropped:.3f} s'
        rospy.loginfo(f'{self.name}: accepted {accepted} of {received} received, '
                      f'rejected {rejected or "nothing"}{dropped}, {waiting} readings and commands '
                      f'waiting in the stamp order, {self.published} estimates published, inbox at '
                      f'most {self.inbox_max} deep')

    def _reject(self, topic: str, exc: convert.RejectedMessage) -> None:
        count = self._count(f'{topic}/{exc.reason}')
        rospy.logwarn_throttle(10.0, f'{topic} message rejected ({count} so far): {exc.detail}')

    def _count(self, key: str, n: int = 1) -> int:
        """Count ``n`` readings not fed under ``key``; the total so far."""
        with self._count_lock:       # the topics' threads and the diagnostics
            self.rejected[key] += n
            return self.rejected[key]

    # -------------------------------------------------------------------- output
    def _publish(self, est: Estimate) -> None:
        """Publish an estimate that is due: Odometry, and the pose and TF where configured."""
        self.odom_pub.publish(convert.odometry_from_estimate(
            est, self.frames.odom, self.frames.base_link, self.config.planar_variance, self._odometry_msg))
        self.published += 1
        if self.combined_pub is not None:
            self.combined_pub.publish(convert.pose_with_covariance_from_estimate(
                est, self.frames.odom, self.config.planar_variance))
        if self.tf is not None and self.tf.pub_tf.get_num_connections():    # built only for a listener
            self.tf.sendTransform(plant_convert.transform_from_pose(
                est.stamp, est.pose, self.frames.odom, self.frames.base_link))

    # -------------------------------------------------------------------- health
    def _report(self) -> None:
        """The diagnostics thread, on wall time (it goes on while a simulated clock stands)."""
        synced: Counter = Counter()
        last = time.monotonic()
        while not rospy.is_shutdown():
            time.sleep(HEALTH_PERIOD)
            wall = time.monotonic()
            if wall - last > HEALTH_PERIOD + STOPPED_AFTER:
                self._stopped = (wall, wall - last - HEALTH_PERIOD)
                rospy.logwarn(f'{self.name}: this node did not run for {self._stopped[1]:.1f} s (its '
                              f'process was stopped or starved); the readings that waited in its '
                              f'sockets are read now, in stamp order')
            last = wall
            now = rospy.get_time()
            counts = self._pipeline_rejections()
            for key, total in counts.items():
                if key.startswith(OUT_OF_ORDER + '/'):         # by stream: the drops of the window
                    kind = key.rsplit('/', 1)[1]
                    if total > synced[key]:
                        self._lost.append((wall, REJECTION_STREAMS.get(kind, kind), total - synced[key]))
                    synced[key] = total
                    continue
                prefix = key.split('/', 1)[0]
                stream = REJECTION_STREAMS.get(prefix, prefix)
                if total > synced[key]:
                    if stream in self.monitors:
                        self.monitors[stream].rejected(key, now, total - synced[key])
                    if key.endswith('/future'):
                        rospy.logwarn_throttle(5.0, f'{self.name}: {total} {stream} readings stamped more than '
                                                    f'{self.pipeline.config.ekf.future_tolerance:g} s ahead '
                                                    f'of their arrival rejected; see /diagnostics for '
                                                    f'their publisher')
                synced[key] = total
            while self._lost and self._lost[0][0] < wall - LOST_WINDOW:
                self._lost.popleft()
            try:
                self.diagnostics.update(now, self.healths(now, counts))
            except rospy.ROSException:
                return

    def _continuity(self, estimate: Health, wall: float, per_second: dict) -> Health:
        """The estimate's health made worse by readings lost out of order in the last
        LOST_WINDOW s (degraded, WARN, from LOST_WARN; lost, ERROR, once every fused sensor lost a
        second of its readings, ``per_second``: its rate by stream, Hz, a flood counted at half
        its max_rate; one sensor's loss is a dropout, as when it is silent) and by a pause of
        this process that ended in the last STOPPED_REPORT s (WARN). wall: time.monotonic()."""
        by_stream: Counter = Counter()
        for _, stream, n in self._lost:
            by_stream[stream] += n
        lost = sum(by_stream.values())
        problems = []
        is_lost = bool(per_second) and all(by_stream[s] >= max(rate, 1.0) for s, rate in per_second.items())
        if is_lost:
            each = ', '.join(f'{s} {by_stream[s]}' for s in per_second)
            problems.append((Level.ERROR, f'lost: {lost} readings dropped out of order in the last '
                                          f'{LOST_WINDOW:g} s ({each}), more than a second of every '
                                          f'sensor\'s; the estimate is not usable'))
        elif lost >= LOST_WARN:
            problems.append((Level.WARN, f'degraded: {lost} readings dropped out of order in the last '
                                         f'{LOST_WINDOW:g} s'))
        if self._stopped is not None and wall - self._stopped[0] <= STOPPED_REPORT:
            problems.append((Level.WARN, f'this node did not run for {self._stopped[1]:.1f} s '
                                         f'{wall - self._stopped[0]:.1f} s ago (its process was '
                                         f'stopped or starved); the readings that waited were read '
                                         f'in stamp order, {lost} dropped'))
        if not problems:
            return estimate
        level = max(estimate.level, *(p[0] for p in problems))
        message = '; '.join([p[1] for p in problems] + [estimate.message])
        values = estimate.values + (('lost_in_window', str(lost)), ('estimate_lost', str(is_lost).lower()))
        return Health(estimate.name, level, message, values)

    def healths(self, now: float, rejections: dict) -> list[Health]:
        """The estimate's health first, then each input's, then the clock's (under sim time).
        rejections: the pipeline's counts (``_pipeline_rejections``).

        While a simulated clock stands still, the inputs are judged as if it ran on at the
        wall's pace: they are silent for that long."""
        wall = time.monotonic()
        clock = None
        if self.clock is not None:
            self.clock.tick(wall, now)
            clock = self.clock.health(wall)
            if self.clock.is_stalled(wall):
                now += self.clock.stalled_for(wall)
        inputs = {stream: monitor.health(now) for stream, monitor in self.monitors.items()}
        with self._count_lock:
            own = dict(self.rejected)
        extra = [('estimator', self.name), ('published', str(self.published)),
                 ('inbox', str(len(self._inbox))), ('inbox_max', str(self.inbox_max)),
                 ('clock_resets', str(self.resets))]
        extra += [(f'rejected/{k}', str(v)) for k, v in sorted({**rejections, **own}.items())]
        if OUT_OF_ORDER in rejections:
            extra.append(('first_out_of_order_stamp', f'{self.pipeline.ordering.first_dropped:.3f}'))
        estimate = estimator_health('estimate', {s: inputs[s] for s in self.fused}, self._latest, extra)
        nominal = {s: min(self.monitors[s].rate(now), self.monitors[s].config.max_rate / 2.0) for s in self.fused}
        estimate = self._continuity(estimate, wall, nominal)
        clocks = [clock] if clock is not None else [self.clock_offset.health(now)]
        gyro = [self._gyro_health()] if self.gyro_check is not None else []
        return [estimate] + list(inputs.values()) + gyro + clocks

    def _gyro_health(self) -> Health:
        """The gyro against the wheels so far, through the mount the pipeline uses (WARN for a
        problem, logged when the verdict changes), with the mount and where it came from."""
        with self._feed_lock:
            if self.gyro_check.mount is not self.pipeline.mount:
                self.gyro_check.set_mount(self.pipeline.mount)
            self.gyro_check.add_kept()
            verdict = self.gyro_check.verdict()
        if verdict.problem and (self._gyro_verdict is None or verdict.verdict != self._gyro_verdict.verdict):
            rospy.logwarn(f'{self.name}: {verdict.message}')
        self._gyro_verdict = verdict
        values = tuple((k, str(v)) for k, v in verdict.as_dict().items()) + (('imu_mount', self.mount_used),)
        return Health('gyro vs wheels', Level.WARN if verdict.problem else Level.OK,
                      f'{verdict.message}; IMU mount {self.mount_used}', values)


def _publisher(msg) -> str:
    """The node that published msg (its connection's callerid; '' unknown)."""
    header = getattr(msg, '_connection_header', None) or {}
    return header.get('callerid', '')


def main() -> None:
    run_node('estimator', EstimatorNode)
