"""The generated bag the replay benchmarks read: IMU 250 Hz, encoders 100 Hz, commands 20 Hz."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from diffbot.bag import BagWriter
from diffbot.kinematics import RobotGeometry, wheels_from_body
from diffbot.types import BodyTwist, ImuSample, WheelAngles


@dataclass(frozen=True)
class BenchBagConfig:
    """duration: s. imu_rate, encoder_rate, command_rate: Hz. lag: s, the wheel-speed loop's time
    constant. gyro_bias: rad/s. gyro_noise: rad/s, standard deviation per sample. seed: of the
    commands and the gyro noise. t0: s, the first stamp."""
    duration: float = 1800.0
    imu_rate: float = 250.0
    encoder_rate: float = 100.0
    command_rate: float = 20.0
    lag: float = 0.1
    gyro_bias: float = 0.016
    gyro_noise: float = 0.002
    seed: int = 7
    t0: float = 1000.0


def _commands(config: BenchBagConfig, geometry: RobotGeometry, rng) -> tuple[np.ndarray, np.ndarray]:
    """Segment start times (s from t0) and (k, 2) wheel-speed targets (v_right, v_left), m/s."""
    starts, targets, t = [], [], 0.0
    while t < config.duration:
        v = rng.uniform(0.0, 0.3)
        omega = rng.uniform(-1.5, 1.5) if rng.random() < 0.7 else 0.0
        starts.append(t)
        targets.append(wheels_from_body(v, omega, geometry.track_width))
        t += rng.uniform(2.0, 5.0)
    return np.array(starts), np.array(targets)


def _wheels_at(times: np.ndarray, starts: np.ndarray, targets: np.ndarray, lag: float):
    """Wheel speeds (k, 2) and distances (k, 2) at ``times`` (s from t0), in closed form:
    v = u + (v0 - u) exp(-s / lag) and its integral, s the time into the segment."""
    v0 = np.zeros_like(targets)
    d0 = np.zeros_like(targets)
    for k in range(1, len(starts)):               # speeds and distances at each segment start
        span = starts[k] - starts[k - 1]
        decay = math.exp(-span / lag)
        u, v = targets[k - 1], v0[k - 1]
        v0[k] = u + (v - u) * decay
        d0[k] = d0[k - 1] + u * span + (v - u) * lag * (1.0 - decay)
    k = np.searchsorted(starts, times, side='right') - 1
    s = (times - starts[k])[:, None]
    decay = np.exp(-s / lag)
    u, v = targets[k], v0[k]
    return u + (v - u) * decay, d0[k] + u * s + (v - u) * lag * (1.0 - decay)


def write_bench_bag(path: str | Path, config: BenchBagConfig = BenchBagConfig(),
                    geometry: RobotGeometry = RobotGeometry()) -> int:
    """Write the bag; returns the number of messages."""
    rng = np.random.default_rng(config.seed)
    starts, targets = _commands(config, geometry, rng)
    t_imu = np.arange(0.0, config.duration, 1.0 / config.imu_rate)
    t_enc = np.arange(0.0, config.duration, 1.0 / config.encoder_rate)
    t_cmd = np.arange(0.0, config.duration, 1.0 / config.command_rate)
    speeds, _ = _wheels_at(t_imu, starts, targets, config.lag)
    rate = (speeds[:, 0] - speeds[:, 1]) / geometry.track_width
    gyro_z = -(rate + config.gyro_bias + config.gyro_noise * rng.standard_normal(len(t_imu)))  # upside down
    _, dist = _wheels_at(t_enc, starts, targets, config.lag)
    count = 2.0 * math.pi / geometry.counts_per_wheel_rev
    angles = np.floor(dist / geometry.wheel_radius / count) * count        # (right, left), whole counts
    segment = np.searchsorted(starts, t_cmd, side='right') - 1
    v_cmd = 0.5 * (targets[segment, 0] + targets[segment, 1])
    w_cmd = (targets[segment, 0] - targets[segment, 1]) / geometry.track_width
    events = np.concatenate([t_imu, t_enc, t_cmd])
    kinds = np.concatenate([np.zeros(len(t_imu), int), np.ones(len(t_enc), int), np.full(len(t_cmd), 2)])
    index = np.concatenate([np.arange(len(t_imu)), np.arange(len(t_enc)), np.arange(len(t_cmd))])
    order = np.lexsort((kinds, events))
    gyro_cov = np.diag([config.gyro_noise ** 2] * 3)
    with BagWriter(path) as bag:
        for e in order.tolist():
            kind, i = kinds[e], index[e]
            stamp = config.t0 + float(events[e])
            if kind == 0:
                bag.imu(stamp + 0.002, ImuSample(stamp, np.array([0.0, 0.0, gyro_z[i]]), gyro_cov,
                                                 linear_acceleration=np.array([0.0, 0.0, -9.81])))
            elif kind == 1:
                bag.wheels(stamp + 0.002, WheelAngles(stamp, float(angles[i, 1]), float(angles[i, 0])))
            else:
                bag.cmd_vel(stamp, BodyTwist(stamp, float(v_cmd[i]), float(w_cmd[i])))
    return len(order)




def bench_bag(duration: float, folder: Path) -> Path:
    """The generated bag of ``duration`` seconds, written once into ``folder`` and reused (a
    half-written one that an interrupted run left is written again)."""
    config = BenchBagConfig(duration=duration)
    path = folder / f'bench_{duration:g}s_seed{config.seed}.bag'
    if not path.exists():
        tmp = path.with_suffix('.tmp')
        tmp.unlink(missing_ok=True)
        write_bench_bag(tmp, config)
        tmp.rename(path)
    return path
