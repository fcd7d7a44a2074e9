"""Synthetic drives for the estimator tests: true motion, encoder angles, gyro samples, bags.

A drive is a list of segments of constant wheel speeds; the truth is integrated exactly
(kinematics.arc_step), optionally with turn scrub (effective track wider than the geometric one),
so the encoders over-report turns the way a real robot's do.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from diffbot.bag import BagWriter
from diffbot.kinematics import RobotGeometry, arc_step, body_from_wheels
from diffbot.types import BodyTwist, ImuSample, Pose2D, WheelAngles

GEOM = RobotGeometry()


@dataclass(frozen=True)
class Segment:
    duration: float     # s
    v_right: float      # m/s
    v_left: float       # m/s


#: 1 m straight, a quarter circle, a half turn in place, 0.5 m back: about 12 s.
TOUR = [Segment(1.0, 0.0, 0.0), Segment(5.0, 0.2, 0.2), Segment(3.0, 0.25, 0.15),
        Segment(2.0, 0.1, -0.1), Segment(2.5, 0.2, 0.2), Segment(1.0, 0.0, 0.0)]


@dataclass
class Drive:
    t: np.ndarray            # s, truth times (1 kHz)
    truth: np.ndarray        # (k, 3) x, y, theta
    v_right: np.ndarray      # m/s
    v_left: np.ndarray
    omega: np.ndarray        # true yaw rate, rad/s


def drive(segments, geometry: RobotGeometry = GEOM, dt: float = 0.001, scrub: float = 1.0,
          t0: float = 100.0, lag: float = 0.1) -> Drive:
    """Integrate the segments; scrub > 1 makes the true turn rate (v_r - v_l) / (scrub * W).

    The wheels follow the segments' speeds through a first-order lag of ``lag`` seconds, as a
    wheel-speed loop makes them (0 for steps).
    """
    target_r = np.concatenate([np.full(int(round(s.duration / dt)), s.v_right) for s in segments])
    target_l = np.concatenate([np.full(int(round(s.duration / dt)), s.v_left) for s in segments])
    n = len(target_r)
    a = math.exp(-dt / lag) if lag > 0 else 0.0
    v_r, v_l = np.zeros(n), np.zeros(n)
    for k in range(n):
        prev_r, prev_l = (v_r[k - 1], v_l[k - 1]) if k else (target_r[0], target_l[0])
        v_r[k] = target_r[k] + (prev_r - target_r[k]) * a
        v_l[k] = target_l[k] + (prev_l - target_l[k]) * a
    pose = np.zeros((n + 1, 3))
    omega = (v_r - v_l) / (scrub * geometry.track_width)
    for k in range(n):
        ds = 0.5 * (v_r[k] + v_l[k]) * dt
        pose[k + 1] = arc_step(*pose[k], ds, omega[k] * dt)
    t = t0 + dt * np.arange(n + 1)
    return Drive(t, pose, np.r_[v_r, v_r[-1]], np.r_[v_l, v_l[-1]], np.r_[omega, omega[-1]])


def wheel_angles(d: Drive, rate: float = 100.0, geometry: RobotGeometry = GEOM, quantise: bool = False):
    """Encoder readings at ``rate`` Hz: each wheel's rolled distance as an angle (rad)."""
    dt = d.t[1] - d.t[0]
    dist_r = np.r_[0.0, np.cumsum(d.v_right[:-1] * dt)]
    dist_l = np.r_[0.0, np.cumsum(d.v_left[:-1] * dt)]
    step = int(round(1.0 / (rate * dt)))
    out = []
    for k in range(0, len(d.t), step):
        left, right = dist_l[k] / geometry.wheel_radius, dist_r[k] / geometry.wheel_radius
        if quantise:
            q = 2 * math.pi / geometry.counts_per_wheel_rev
            left, right = math.floor(left / q) * q, math.floor(right / q) * q
        out.append(WheelAngles(float(d.t[k]), left, right))
    return out


def gyro_samples(d: Drive, rate: float = 250.0, bias: float = 0.0, noise: float = 0.0,
                 rng=None, upside_down: bool = True, variance: float = 4e-4):
    """Gyro samples in imu_link at ``rate`` Hz (upside down: the raw z rate has the opposite sign)."""
    rng = np.random.default_rng(0) if rng is None else rng
    dt = d.t[1] - d.t[0]
    step = int(round(1.0 / (rate * dt)))
    sign = -1.0 if upside_down else 1.0
    out = []
    for k in range(0, len(d.t), step):
        w = d.omega[k] + bias + noise * rng.standard_normal()
        out.append(ImuSample(float(d.t[k]), np.array([0.0, 0.0, sign * w]), np.diag([variance] * 3)))
    return out


def commands(segments, geometry: RobotGeometry = GEOM, t0: float = 100.0, rate: float = 20.0):
    """cmd_vel at ``rate`` Hz matching the segments' wheel speeds."""
    out, t = [], t0
    for s in segments:
        v, w = body_from_wheels(s.v_right, s.v_left, geometry.track_width)
        for k in range(int(round(s.duration * rate))):
            out.append(BodyTwist(t + k / rate, v, w))
        t += s.duration
    return out


def write_bag(path, d: Drive, wheels, imu, cmds, truth_rate: float = 50.0) -> None:
    """A bag in the project's topic contract, bag time = stamp + 2 ms."""
    events = [(w.stamp, 'w', w) for w in wheels] + [(s.stamp, 'i', s) for s in imu] + \
             [(c.stamp, 'c', c) for c in cmds]
    dt = d.t[1] - d.t[0]
    step = int(round(1.0 / (truth_rate * dt)))
    for k in range(0, len(d.t), step):
        events.append((float(d.t[k]), 't', k))
    events.sort(key=lambda e: e[0])
    with BagWriter(path) as bag:
        for stamp, kind, item in events:
            bt = stamp + 0.002
            if kind == 'w':
                bag.wheels(bt, item)
            elif kind == 'i':
                bag.imu(bt, item)
            elif kind == 'c':
                bag.cmd_vel(bt, item)
            else:
                v, _ = body_from_wheels(d.v_right[item], d.v_left[item], GEOM.track_width)
                bag.odometry(bt, stamp, Pose2D(*d.truth[item]), float(v), float(d.omega[item]))
def write_base_link_imu_bag(path, d: Drive, bias: float = 0.0, noise: float = 0.0) -> None:
    """Quantised encoders at 100 Hz and an upright gyro at 250 Hz whose messages are in
    base_link (no /tf_static), bag time = stamp + 2 ms."""
    received = sorted([(w.stamp, 0, w) for w in wheel_angles(d, quantise=True)] +
                      [(s.stamp, 1, s) for s in gyro_samples(d, bias=bias, noise=noise, upside_down=False)],
                      key=lambda e: e[:2])
    with BagWriter(path) as bag:
        for t, kind, item in received:
            if kind == 0:
                bag.wheels(t + 0.002, item)
            else:
                bag.imu(t + 0.002, item, frame='base_link')


def _mount_message(bag, roll):
    from rosbags.typesys import get_types_from_msg
    if 'tf2_msgs/msg/TFMessage' not in bag.store.types:
        bag.store.register(get_types_from_msg('geometry_msgs/TransformStamped[] transforms', 'tf2_msgs/msg/TFMessage'))
    T = bag.store.types
    tf = T['geometry_msgs/msg/TransformStamped'](
        header=bag._header(0.0, 'base_link'), child_frame_id='imu_link',
        transform=T['geometry_msgs/msg/Transform'](
            translation=T['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.05),
            rotation=T['geometry_msgs/msg/Quaternion'](x=math.sin(roll / 2), y=0.0, z=0.0, w=math.cos(roll / 2))))
    return T['tf2_msgs/msg/TFMessage'](transforms=[tf])


def write_bad_readings_bag(path):
    """A bag at ``path`` of the tour with every kind of reading the door, the tracker or the filter turns away: stamps
    unset, non-finite, out of range, repeated, late and far back (clock jumps); wheel jumps; IMU
    covariances missing or unusable; bad commands; and the IMU's mount changed mid-bag."""
    d = drive(TOUR, scrub=1.08)
    wheels = wheel_angles(d, quantise=True)
    imu = gyro_samples(d, bias=0.016, noise=0.002)
    cmds = commands(TOUR)
    events = []
    for k, w in enumerate(wheels):
        if k == 40:
            w = WheelAngles(0.0, w.left, w.right)
        elif k == 60:
            w = WheelAngles(w.stamp, math.nan, w.right)
        elif k in (80, 81):
            w = WheelAngles(w.stamp, w.left + 5.0, w.right)            # a jump, twice
        elif k in (120, 121, 122):
            w = WheelAngles(w.stamp, w.left + 50.0, w.right)           # a counter reset
        elif k == 140:
            w = WheelAngles(wheels[k - 1].stamp, w.left, w.right)      # stamp repeated
        events.append((w.stamp + 0.002, 'w', w))
    for k, s in enumerate(imu):
        stamp, rate, cov = s.stamp, s.angular_velocity.copy(), s.angular_velocity_cov
        if k == 100:
            rate[2] = math.nan
        elif k == 150:
            rate[2] = 60.0
        elif k % 97 == 0:
            cov = None
        elif k % 89 == 0:
            cov = -np.eye(3)
        elif k == 400:
            stamp = s.stamp - 0.08                                      # late for the filter
        events.append((s.stamp + 0.002, 'i', ImuSample(stamp, rate, cov)))
    for k, c in enumerate(cmds):
        if k == 10:
            c = BodyTwist(c.stamp, math.nan, 0.0)
        elif k == 11:
            c = BodyTwist(c.stamp, 50.0, 0.0)
        events.append((c.stamp + 0.002, 'c', c))
    t_back = wheels[len(wheels) // 2].stamp
    for w in wheels[len(wheels) // 2:len(wheels) // 2 + 30]:           # a clock jump back by 5 s
        events.append((t_back + 0.5 + (w.stamp - t_back), 'w', WheelAngles(w.stamp - 5.0 + 0.5, w.left, w.right)))
    events.append((wheels[300].stamp + 0.0021, 'm', math.pi - 0.05))
    events.sort(key=lambda e: e[0])
    with BagWriter(path) as bag:
        for bag_time, kind, item in events:
            if kind == 'm':
                bag.write_message('/tf_static', 'tf2_msgs/msg/TFMessage', bag_time, _mount_message(bag, item))
            else:
                {'w': bag.wheels, 'i': bag.imu, 'c': bag.cmd_vel}[kind](bag_time, item)
    return path


def vo_poses(d: Drive, rate: float = 30.0, origin=(1.0, -2.0, 0.7), yaw_drift: float = 0.003,
             scale: float = 1.01, noise: float = 0.0005, seed: int = 5):
    """A visual odometry of the drive at ``rate`` Hz in its own frame: it starts at ``origin``
    (x, y, yaw) and integrates the true motion between its frames with a scale error ``scale``,
    a heading drift of ``yaw_drift`` rad/s and white noise of ``noise`` m (and rad) a frame.
    Returns (stamp, Pose2D) pairs."""
    rng = np.random.default_rng(seed)
    dt = d.t[1] - d.t[0]
    step = int(round(1.0 / (rate * dt)))
    x, y, yaw = origin
    out = [(float(d.t[0]), Pose2D(x, y, yaw))]
    for k in range(step, len(d.t), step):
        a, b = d.truth[k - step], d.truth[k]
        c, s = math.cos(a[2]), math.sin(a[2])
        dx, dy = c * (b[0] - a[0]) + s * (b[1] - a[1]), -s * (b[0] - a[0]) + c * (b[1] - a[1])   # body frame
        dyaw = b[2] - a[2] + yaw_drift * step * dt
        dx, dy = scale * dx + noise * rng.standard_normal(), scale * dy + noise * rng.standard_normal()
        x += math.cos(yaw) * dx - math.sin(yaw) * dy
        y += math.sin(yaw) * dx + math.cos(yaw) * dy
        yaw += dyaw + noise * rng.standard_normal()
        out.append((float(d.t[k]), Pose2D(x, y, yaw)))
    return out
