"""The simulated sensors: encoder quantisation, gyro noise, bias and mount, accelerometer,
fused orientation, and the delivery of readings (latency, jitter, order, dropouts)."""
import math

import numpy as np
import pytest

from diffbot.estimation.mount import ImuMount
from diffbot.kinematics import RobotGeometry
from diffbot.sim import Simulator, load_sim_config
from diffbot.sim.sensors import mount_matrix, mount_quaternion
from diffbot.types import BodyTwist, ImuSample, WheelAngles

GEOMETRY = RobotGeometry()
G = 9.80665


def _run(sim: Simulator, duration: float, step: float = 0.01):
    """Advance in steps; return the deliveries and the true wheel rotation at each step's end."""
    deliveries, rotation = [], {}
    for k in range(1, int(round(duration / step)) + 1):
        deliveries += sim.advance(k * step)
        rotation[round(sim.truth.stamp, 6)] = sim.wheel_rotation
    return deliveries, rotation


def _imu(deliveries):
    return [d.reading for d in deliveries if isinstance(d.reading, ImuSample)]


def _encoders(deliveries):
    return [d.reading for d in deliveries if isinstance(d.reading, WheelAngles)]


def test_encoders_report_whole_counts_of_1440_per_revolution_at_100_hz():
    sim = Simulator(load_sim_config(), GEOMETRY, seed=2)
    sim.set_wheel_targets(0.2, 0.25)
    readings = _encoders(_run(sim, 2.0)[0])
    count = 2 * math.pi / 1440
    for r in readings:
        for angle in (r.left, r.right):
            assert angle / count == pytest.approx(round(angle / count), abs=1e-6)
    stamps = np.array([r.stamp for r in readings])
    assert np.allclose(np.diff(stamps), 0.01)


def test_encoder_quantisation_error_is_uniform_over_one_count():
    sim = Simulator(load_sim_config(), GEOMETRY, seed=3)
    sim.set_motor_commands(150.0, 110.0)        # steady speeds, no feedback from the counts
    deliveries, rotation = _run(sim, 4.0)
    count = 2 * math.pi / GEOMETRY.counts_per_wheel_rev
    errors = {'left': [], 'right': []}
    for r in _encoders(deliveries):
        if r.stamp < 0.5:
            continue
        true_left, true_right = rotation[round(r.stamp, 6)]
        errors['left'].append((r.left - true_left) / count - sim.encoders.phase_left)
        errors['right'].append((r.right - true_right) / count - sim.encoders.phase_right)
    for side, e in errors.items():
        e = np.array(e)
        # floor(x + phase) - x - phase lies in (-1, 0]: uniform when the wheel moves steadily.
        assert e.max() <= 1e-9 and e.min() > -1.0, side
        # The fraction sweeps steadily through (-1, 0], many times over the run: mean -1/2 and
        # standard deviation 1/sqrt(12), up to the last incomplete sweep.
        assert e.mean() == pytest.approx(-0.5, abs=0.05), side
        assert e.std() == pytest.approx(math.sqrt(1 / 12), rel=0.1), side


def test_encoders_at_rest_read_constant_angles():
    sim = Simulator(load_sim_config(), GEOMETRY, seed=4)
    readings = _encoders(_run(sim, 1.0)[0])
    assert len(readings) > 90
    assert {(r.left, r.right) for r in readings} == {(0.0, 0.0)}


def test_gyro_at_rest_has_the_configured_bias_and_noise():
    config = load_sim_config()
    gyro = config.imu.gyro
    sim = Simulator(config, GEOMETRY, seed=5)
    duration = 12.0
    samples = _imu(_run(sim, duration, step=0.1)[0])
    rates = np.array([s.angular_velocity for s in samples])
    n = len(rates)
    assert n == pytest.approx(duration * config.imu.rate, abs=3)
    # Mean: white noise sigma / sqrt(n), plus the random walk's wander of the bias: its mean over
    # the run has standard deviation q sqrt(T / 3).
    spread = math.hypot(gyro.noise_std / math.sqrt(n), gyro.bias_random_walk * math.sqrt(duration / 3))
    for axis in range(3):
        assert rates[:, axis].mean() == pytest.approx(gyro.bias[axis], abs=5 * spread)
        # A sample standard deviation is within 5 / sqrt(2 n) of sigma, relative (the bias walk
        # adds variance q^2 T / 12, under 1 % here).
        assert rates[:, axis].std() == pytest.approx(gyro.noise_std, rel=5 / math.sqrt(2 * n) + 0.01)
    assert samples[0].angular_velocity_cov[2, 2] == pytest.approx(gyro.reported_std ** 2)


def test_gyro_noise_grows_with_wheel_speed():
    config = load_sim_config({'imu': {'gyro': {'bias_random_walk': 0.0}}})
    gyro = config.imu.gyro
    sim = Simulator(config, GEOMETRY, seed=6)
    sim.set_wheel_targets(0.3, 0.3)
    samples = [s for s in _imu(_run(sim, 4.0, step=0.1)[0]) if s.stamp > 1.5]
    z = np.array([s.angular_velocity[2] for s in samples])
    expected = math.hypot(gyro.noise_std, gyro.noise_per_wheel_speed * 0.3)
    # The wheel loops hold the speed within a few counts per tick: true yaw rate ~1e-3 rad/s.
    assert z.std() == pytest.approx(expected, rel=5 / math.sqrt(2 * len(z)) + 0.05)


@pytest.mark.parametrize('roll, sign', [(math.pi, -1.0), (0.0, 1.0)])
def test_mount_sets_the_sign_of_the_raw_z_rate(roll, sign):
    config = load_sim_config({'imu': {'mount': {'roll': roll}, 'gyro': {'bias': [0.0, 0.0, 0.0],
                                                                         'bias_random_walk': 0.0}}})
    sim = Simulator(config, GEOMETRY, seed=7)
    sim.set_command(BodyTwist(0.0, 0.0, 1.0))
    deliveries = []
    truth = []
    for k in range(1, 201):
        deliveries += sim.advance(k * 0.01)
        truth.append(sim.truth.omega)
    z = np.array([s.angular_velocity[2] for s in _imu(deliveries) if s.stamp > 1.0])
    omega = np.mean(truth[100:])
    assert omega > 0.5
    assert z.mean() == pytest.approx(sign * omega, abs=0.01)


def test_scale_error_scales_the_rate():
    config = load_sim_config({'imu': {'gyro': {'scale_error': 0.05, 'bias': [0.0, 0.0, 0.0],
                                               'bias_random_walk': 0.0}}})
    sim = Simulator(config, GEOMETRY, seed=8)
    sim.set_command(BodyTwist(0.0, 0.0, 1.0))
    deliveries, omegas = [], []
    for k in range(1, 201):
        deliveries += sim.advance(k * 0.01)
        omegas.append(sim.truth.omega)
    z = np.array([s.angular_velocity[2] for s in _imu(deliveries) if s.stamp > 1.0])
    assert -z.mean() == pytest.approx(1.05 * np.mean(omegas[100:]), rel=0.01)


def test_gyro_measured_in_place_turn_is_about_8_percent_short_of_the_encoders_claim():
    config = load_sim_config({'imu': {'gyro': {'bias': [0.0, 0.0, 0.0], 'bias_random_walk': 0.0}}})
    sim = Simulator(config, GEOMETRY, seed=9)
    sim.set_command(BodyTwist(0.0, 0.0, 0.8))
    deliveries, _ = _run(sim, 4.0, step=0.1)
    sim.set_command(BodyTwist(0.0, 0.0, 0.0))
    deliveries += _run_more(sim, 5.0)
    mount = ImuMount(config.imu.mount)
    samples = _imu(deliveries)
    gyro_turn = sum(mount.to_base(s).yaw_rate for s in samples) / config.imu.rate
    encoders = _encoders(deliveries)
    r, W = GEOMETRY.wheel_radius, GEOMETRY.track_width
    encoder_turn = ((encoders[-1].right - encoders[-1].left) - (encoders[0].right - encoders[0].left)) * r / W
    assert encoder_turn > 3.0
    # Noise: sigma / rate * sqrt(n) ~ 1e-3 rad; quantisation: one count over the turn.
    assert gyro_turn / encoder_turn == pytest.approx(0.92, abs=0.005)


def _run_more(sim, until, step=0.1):
    deliveries = []
    t = sim.time
    while t < until - 1e-9:
        t = min(until, t + step)
        deliveries += sim.advance(t)
    return deliveries


def test_accelerometer_reads_gravity_in_the_upside_down_frame_and_centripetal_acceleration():
    config = load_sim_config()
    sim = Simulator(config, GEOMETRY, seed=10)
    sim.set_command(BodyTwist(0.0, 0.2, 1.0))
    deliveries, _ = _run(sim, 3.0, step=0.1)
    truth = sim.truth
    acc = np.array([s.linear_acceleration for s in _imu(deliveries) if s.stamp > 2.0])
    # imu_link = base_link rolled by pi: x stays, y and z flip.
    assert acc[:, 2].mean() == pytest.approx(-G, abs=0.02)
    assert acc[:, 1].mean() == pytest.approx(-truth.v * truth.omega, abs=0.02)
    assert acc[:, 0].mean() == pytest.approx(0.0, abs=0.02)


def test_fused_orientation_gives_the_heading_with_its_drift():
    config = load_sim_config({'imu': {'orientation': {'enabled': True, 'heading_offset': 0.3,
                                                      'heading_random_walk': 0.0}}})
    drift_rate = config.imu.orientation.heading_drift_rate
    sim = Simulator(config, GEOMETRY, seed=11)
    sim.set_command(BodyTwist(0.0, 0.1, 0.4))
    mount = ImuMount(config.imu.mount)
    for k in range(1, 31):
        for d in sim.advance(k * 0.1):
            if isinstance(d.reading, ImuSample):
                last = d.reading
    # The last sample is at most latency + jitter old: compare with the truth then, rate-corrected.
    truth = sim.truth
    expected = truth.pose.theta - truth.omega * (truth.stamp - last.stamp) + 0.3 + drift_rate * last.stamp
    yaw = mount.to_base(last).yaw
    assert math.remainder(yaw - expected, 2 * math.pi) == pytest.approx(0.0, abs=1e-3)
    assert np.linalg.norm(last.orientation) == pytest.approx(1.0)


def test_orientation_is_absent_unless_enabled():
    sim = Simulator(load_sim_config(), GEOMETRY, seed=12)
    samples = _imu(sim.advance(0.5))
    assert samples and all(s.orientation is None and s.orientation_cov is None for s in samples)


@pytest.mark.parametrize('yaw, pitch, roll', [(0.3, -0.2, 0.1), (0.0, 0.0, math.pi), (2.0, 0.4, -1.0)])
def test_mount_matrix_and_quaternion_agree_with_the_estimators_mount(yaw, pitch, roll):
    from diffbot.estimation.config import MountConfig
    reference = ImuMount(MountConfig(yaw, pitch, roll))
    assert np.allclose(np.array(mount_matrix(yaw, pitch, roll)), reference.rotation.as_matrix())
    q = np.array(mount_quaternion(yaw, pitch, roll))
    q_ref = reference.rotation.as_quat()
    assert np.allclose(q, q_ref) or np.allclose(q, -q_ref)


def test_deliveries_come_in_delivery_order_after_their_latency():
    config = load_sim_config({'encoders': {'latency': 0.003, 'jitter': 0.004},
                              'imu': {'latency': 0.005, 'jitter': 0.002}})
    sim = Simulator(config, GEOMETRY, seed=13)
    sim.set_wheel_targets(0.1, 0.1)
    deliveries = []
    previous = 0.0
    for k in range(1, 201):
        batch = sim.advance(k * 0.01)
        assert all(previous < d.delivered_at <= sim.time for d in batch)
        if batch:
            previous = batch[-1].delivered_at
        deliveries += batch
    times = [d.delivered_at for d in deliveries]
    assert times == sorted(times)
    for kind, settings in ((WheelAngles, config.encoders), (ImuSample, config.imu)):
        mine = [d for d in deliveries if isinstance(d.reading, kind)]
        delays = np.array([d.delivered_at - d.reading.stamp for d in mine])
        assert delays.min() >= settings.latency - 1e-12
        stamps = [d.reading.stamp for d in mine]
        assert stamps == sorted(stamps)              # one sensor's readings stay in order
        # Exponential jitter: mean delay latency + jitter (a little more where order holds one back).
        assert delays.mean() == pytest.approx(settings.latency + settings.jitter,
                                              abs=5 * settings.jitter / math.sqrt(len(delays)) + 0.0005)


def test_random_dropouts_lose_the_configured_share():
    config = load_sim_config({'imu': {'dropout_probability': 0.1}})
    sim = Simulator(config, GEOMETRY, seed=14)
    n = len(_imu(_run(sim, 8.0, step=0.5)[0]))
    expected = 8.0 * config.imu.rate
    p = 0.1
    # Binomial: delivered = (1 - p) * samples +- sqrt(p (1 - p) samples); the last few may still
    # be in flight.
    assert n == pytest.approx((1 - p) * expected, abs=5 * math.sqrt(p * (1 - p) * expected) + 3)
