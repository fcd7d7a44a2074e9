"""Instruments for the reliability tests (no tests here): small rospy programs the tests start
as processes of the graph under test, and the readers of what they wrote.

  python reliability_probe.py record OUT TOPIC:KIND ...
      Writes one JSON line per message received (wall and ROS time of receipt, the newest /clock
      if any, and the fields the tests need) to OUT, flushed at once so a test can follow the run. KIND is odom,
      twist, string, diag or clock. Its subscriptions go through diffbot's ReachableWatchdog,
      so that it records again after a link loss long enough to drop connections.
  python reliability_probe.py load OUT DURATION IMU_HZ ENCODER_HZ
      Publishes /imu/data and /joint_states at those rates for DURATION s (stamped with their
      nominal times, on the wall clock) once a subscriber is connected to both, then writes the
      stamps and publication times of every message to OUT (.npz).
  python reliability_probe.py relay CLOCK_START FREEZE_FROM FREEZE_TO CLIP_FROM CLIP_TO CLIP
      An IMU driver gone wrong: republishes /imu/raw as /imu/data, repeating the last message's
      values (new stamps) for readings measured in [FREEZE_FROM, FREEZE_TO) s of simulated time
      (stamp - CLOCK_START), and clipping the angular velocity to +-CLIP rad/s in
      [CLIP_FROM, CLIP_TO).

  python reliability_probe.py rogue TOPIC OUT COUNT DURATION AHEAD
      A second publisher of TOPIC (/imu/data: node /rogue_imu; /joint_states: node
      /rogue_joint_states): once the estimator is connected and a genuine message of
      TOPIC has come, publishes COUNT copies of the newest genuine one
      (plausible values) evenly over DURATION s (as fast as it can where that is faster than it
      can), each stamped AHEAD s after its ROS time of publication, then writes the wall times
      of its first and last publication and the count to OUT (JSON).

  python reliability_probe.py spin DURATION OMEGA
      The command source of an open-loop run: once a /cmd_vel subscriber is connected, turns in
      place at OMEGA rad/s for DURATION s of wall time (20 commands a second), then commands zero
      for a second.

The test process itself never imports rospy; the readers below use only the JSON lines.
"""
from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

from diffbot.ros.launcher import Process

PROBE = Path(__file__).resolve()


def start(mode: str, args, env: dict, log: Path, netns: str | None = None) -> Process:
    """One of this file's programs as a process of the graph (``env``), optionally in a netns."""
    return Process([sys.executable, str(PROBE), mode, *map(str, args)], env, log, netns)


# ------------------------------------------------------------------------------ reading
def records(path: Path, topic: str | None = None) -> list[dict]:
    """The records written so far (all, or one topic's), in order of receipt."""
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:        # a line being written
            continue
        if topic is None or rec['topic'] == topic:
            out.append(rec)
    return out


def statuses(path: Path, name: str) -> list[dict]:
    """Every DiagnosticStatus named ``name`` received, each with the message's wall, ros, stamp."""
    out = []
    for rec in records(path, '/diagnostics'):
        for s in rec['status']:
            if s['name'] == name:
                out.append({**s, 'wall': rec['wall'], 'ros': rec['ros'], 'stamp': rec['stamp']})
    return out


def wait_for(predicate, timeout: float, what: str, poll: float = 0.2, alive=()):
    """Poll ``predicate`` until it returns something truthy; AssertionError after ``timeout``
    or when a process of ``alive`` has ended."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        for p in alive:
            if not p.running():
                raise AssertionError(f'{p.cmd} ended while waiting for {what}:\n{p.output()[-3000:]}')
        time.sleep(poll)
    raise AssertionError(f'timed out after {timeout:.0f} s waiting for {what}')


def status_after(path: Path, wall: float, prefix: str, topic: str = '/robot_controller/status'):
    """The first controller status starting with ``prefix`` received after wall time ``wall``."""
    return next((r for r in records(path, topic)
                 if r['wall'] > wall and r['data'].startswith(prefix)), None)


# ------------------------------------------------------------------------------ programs
def _yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _record(out: str, specs: list[str]) -> None:
    import rospy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String

    from diffbot.ros.diagnostics import ReachableWatchdog

    def stamp(header):
        return header.stamp.to_sec()

    extract = {
        'odom': (Odometry, lambda m: {'stamp': stamp(m.header), 'x': m.pose.pose.position.x,
                                      'y': m.pose.pose.position.y, 'yaw': _yaw(m.pose.pose.orientation),
                                      'v': m.twist.twist.linear.x, 'omega': m.twist.twist.angular.z,
                                      'var_yaw': m.pose.covariance[35],
                                      'var_omega': m.twist.covariance[35]}),
        'twist': (Twist, lambda m: {'v': m.linear.x, 'omega': m.angular.z}),
        'string': (String, lambda m: {'data': m.data}),
        'clock': (Clock, lambda m: {'clock': m.clock.to_sec()}),
        'diag': (DiagnosticArray, lambda m: {'stamp': stamp(m.header), 'status': [
            {'name': s.name, 'level': s.level, 'message': s.message,
             'values': {kv.key: kv.value for kv in s.values}} for s in m.status]}),
    }
    rospy.init_node('reliability_probe', anonymous=True, disable_signals=True)
    sink = open(out, 'a', buffering=1)
    clock = {'now': None}                   # the newest /clock, the plant's time under sim time

    def on_clock(msg):
        clock['now'] = msg.clock.to_sec()

    def callback_for(topic, fields):
        def callback(msg):
            rec = {'topic': topic, 'wall': time.time(), 'ros': rospy.get_time(),
                   'clock': clock['now'], **fields(msg)}
            sink.write(json.dumps(rec) + '\n')
        return callback

    watchdog = ReachableWatchdog(period=1.0, checks=2)
    watchdog.subscribe('/clock', Clock, on_clock, queue_size=10)
    for spec in specs:
        topic, kind = spec.rsplit(':', 1)
        data_class, fields = extract[kind]
        watchdog.subscribe(topic, data_class, callback_for(topic, fields), queue_size=1000)
    watchdog.start()
    try:
        while not rospy.is_shutdown():
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    sink.close()


def _load(out: str, duration: float, imu_hz: float, encoder_hz: float) -> None:
    """A robot on a steady arc: wheel angles and a gyro that agree, with noise and bias."""
    import numpy as np
    import rospy
    from sensor_msgs.msg import Imu, JointState

    rospy.init_node('load_generator', disable_signals=True)
    imu_pub = rospy.Publisher('/imu/data', Imu, queue_size=1000)
    joint_pub = rospy.Publisher('/joint_states', JointState, queue_size=1000)
    while imu_pub.get_num_connections() < 1 or joint_pub.get_num_connections() < 1:
        time.sleep(0.05)
    time.sleep(1.0)                         # the subscriber's other connections settle
    rng = np.random.default_rng(7)
    radius, track = 0.03, 0.151 * 1.087     # m: wheel radius, effective track (estimation.yaml)
    v_left, v_right = 0.15, 0.20            # m/s on the arc
    omega = (v_right - v_left) / track      # rad/s, as the EKF's model turns
    t0 = math.ceil(time.time()) + 0.5
    n_imu, n_enc = int(duration * imu_hz), int(duration * encoder_hz)
    imu_stamps, imu_sent = np.arange(n_imu) / imu_hz + t0, np.zeros(n_imu)
    enc_stamps, enc_sent = np.arange(n_enc) / encoder_hz + t0, np.zeros(n_enc)
    noise = rng.normal(0.0, 0.002, n_imu)
    imu = Imu()
    imu.header.frame_id = 'imu_link'
    imu.orientation_covariance[0] = -1.0
    imu.angular_velocity_covariance = [4e-4, 0, 0, 0, 4e-4, 0, 0, 0, 4e-4]
    imu.linear_acceleration.z = -9.81                  # upside down (config/estimation.yaml)
    joint = JointState()
    joint.name = ['left_wheel_joint', 'right_wheel_joint']
    i = j = 0
    while i < n_imu or j < n_enc:
        now = time.time()
        next_due = min(imu_stamps[i] if i < n_imu else math.inf, enc_stamps[j] if j < n_enc else math.inf)
        if next_due > now:
            time.sleep(min(next_due - now, 0.002))
            continue
        while i < n_imu and imu_stamps[i] <= now:
            imu.header.stamp = rospy.Time.from_sec(imu_stamps[i])
            imu.angular_velocity.z = -omega + 0.016 + noise[i]    # upside down, biased
            imu_pub.publish(imu)
            imu_sent[i] = time.time()
            i += 1
        while j < n_enc and enc_stamps[j] <= now:
            t = enc_stamps[j] - t0
            joint.header.stamp = rospy.Time.from_sec(enc_stamps[j])
            joint.position = [math.floor(v_left * t / radius * 1440 / (2 * math.pi)) * 2 * math.pi / 1440,
                              math.floor(v_right * t / radius * 1440 / (2 * math.pi)) * 2 * math.pi / 1440]
            joint_pub.publish(joint)
            enc_sent[j] = time.time()
            j += 1
    time.sleep(1.0)
    np.savez(out, imu_stamps=imu_stamps, imu_sent=imu_sent, enc_stamps=enc_stamps, enc_sent=enc_sent)


def _relay(clock_start: float, freeze_from: float, freeze_to: float, clip_from: float,
           clip_to: float, clip: float) -> None:
    import copy

    import rospy
    from sensor_msgs.msg import Imu

    rospy.init_node('imu_fault_relay', disable_signals=True)
    pub = rospy.Publisher('/imu/data', Imu, queue_size=100)
    held = {}

    def on_imu(msg):
        t = msg.header.stamp.to_sec() - clock_start
        if freeze_from <= t < freeze_to:
            frozen = held.setdefault('msg', copy.deepcopy(msg))
            frozen.header.stamp = msg.header.stamp
            return pub.publish(frozen)
        held.pop('msg', None)
        if clip_from <= t < clip_to:
            w = msg.angular_velocity
            w.x, w.y, w.z = (max(-clip, min(clip, c)) for c in (w.x, w.y, w.z))
        pub.publish(msg)

    rospy.Subscriber('/imu/raw', Imu, on_imu, queue_size=100, tcp_nodelay=True)
    try:
        while not rospy.is_shutdown():
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass


def _spin(duration: float, omega: float) -> None:
    import rospy
    from geometry_msgs.msg import Twist

    rospy.init_node('spin_command', disable_signals=True)
    pub = rospy.Publisher('/cmd_vel', Twist, queue_size=10)
    while pub.get_num_connections() < 1:
        time.sleep(0.05)
    cmd = Twist()
    cmd.angular.z = omega
    end = time.monotonic() + duration
    while time.monotonic() < end:
        pub.publish(cmd)
        time.sleep(0.05)
    for _ in range(20):
        pub.publish(Twist())
        time.sleep(0.05)


def _rogue(topic: str, out: str, count: int, duration: float, ahead: float) -> None:
    import rospy
    from sensor_msgs.msg import Imu, JointState

    name, data_class = {'/imu/data': ('imu', Imu), '/joint_states': ('joint_states', JointState)}[topic]
    rospy.init_node(f'rogue_{name}', disable_signals=True)
    own = rospy.get_name()
    newest = {}

    def on_message(msg):
        if msg._connection_header.get('callerid') != own:
            newest['msg'] = msg

    rospy.Subscriber(topic, data_class, on_message, queue_size=10)
    pub = rospy.Publisher(topic, data_class, queue_size=count)
    while pub.get_num_connections() < 1 or 'msg' not in newest:
        time.sleep(0.02)
    time.sleep(0.5)                      # the connection's first messages are not lost
    first = time.time()
    start = time.monotonic()
    for k in range(count):
        due = start + duration * k / count
        wait = due - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        msg = newest['msg']
        msg.header.stamp = rospy.Time.from_sec(rospy.get_time() + ahead)
        pub.publish(msg)
    last = time.time()
    time.sleep(1.0)                      # let the queue go out
    Path(out).write_text(json.dumps({'first': first, 'last': last, 'count': count}))


if __name__ == '__main__':
    mode, rest = sys.argv[1], sys.argv[2:]
    if mode == 'record':
        _record(rest[0], rest[1:])
    elif mode == 'load':
        _load(rest[0], *map(float, rest[1:4]))
    elif mode == 'relay':
        _relay(*map(float, rest[:6]))
    elif mode == 'rogue':
        _rogue(rest[0], rest[1], int(rest[2]), float(rest[3]), float(rest[4]))
    elif mode == 'spin':
        _spin(*map(float, rest[:2]))
    else:
        raise SystemExit(f'unknown mode {mode!r}')

