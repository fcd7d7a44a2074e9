"""The Simulator's API: commands, time, deliveries, ground truth, determinism."""
import math

import numpy as np
import pytest

from diffbot.kinematics import RobotGeometry
from diffbot.sim import Delivery, Simulator, load_scenario, load_sim_config, run_open_loop
from diffbot.types import BodyTwist, GroundTruth, ImuSample, Pose2D, WheelAngles

GEOMETRY = RobotGeometry()
CONFIG = load_sim_config()


def _flatten(log):
    """Every number a run produced, in order, for exact comparison."""
    values = []
    for d in log.deliveries:
        r = d.reading
        values.append(d.delivered_at)
        if isinstance(r, WheelAngles):
            values += [r.stamp, r.left, r.right]
        else:
            values += [r.stamp, *r.angular_velocity, *r.linear_acceleration]
    for t in log.truth:
        values += [t.stamp, t.pose.x, t.pose.y, t.pose.theta, t.v, t.omega]
    return values


def test_same_seed_gives_the_same_run_bit_for_bit():
    scenario = load_scenario('out_and_back')
    first, second = run_open_loop(scenario), run_open_loop(scenario)
    assert _flatten(first) == _flatten(second)


def test_different_seeds_give_different_runs():
    scenario = load_scenario('out_and_back')
    first, second = run_open_loop(scenario, seed=1), run_open_loop(scenario, seed=2)
    assert first.seed == 1 and second.seed == 2
    assert _flatten(first) != _flatten(second)


def test_advance_returns_the_readings_delivered_since_the_last_call_in_order():
    sim = Simulator(CONFIG, GEOMETRY, seed=1)
    assert sim.time == 0.0
    batch = sim.advance(0.1)
    assert sim.time == 0.1
    assert all(isinstance(d, Delivery) and 0.0 < d.delivered_at <= 0.1 for d in batch)
    assert [d.delivered_at for d in batch] == sorted(d.delivered_at for d in batch)
    # 100 Hz encoders and 250 Hz IMU from t = 0; the last few are still in flight.
    n_enc = sum(isinstance(d.reading, WheelAngles) for d in batch)
    n_imu = sum(isinstance(d.reading, ImuSample) for d in batch)
    assert 9 <= n_enc <= 11 and 23 <= n_imu <= 26
    assert sim.advance(0.1) == []                        # nothing new at the same time
    later = sim.advance(0.1005)                           # between physics steps is fine
    assert all(0.1 < d.delivered_at <= 0.1005 for d in later)
    assert sim.truth.stamp == pytest.approx(0.1)
    with pytest.raises(ValueError):
        sim.advance(0.05)
    with pytest.raises(ValueError):
        sim.advance(math.nan)


def test_split_advances_give_the_same_run_as_one():
    one = Simulator(CONFIG, GEOMETRY, seed=3)
    one.set_command(BodyTwist(0.0, 0.2, 0.3))
    whole = one.advance(2.0)
    many = Simulator(CONFIG, GEOMETRY, seed=3)
    many.set_command(BodyTwist(0.0, 0.2, 0.3))
    parts = []
    for k in range(1, 201):
        parts += many.advance(k * 0.01)
    assert [(d.delivered_at, d.reading.stamp) for d in whole] == [(d.delivered_at, d.reading.stamp) for d in parts]
    assert one.truth == many.truth


def test_leaving_sensors_out_changes_neither_the_plant_nor_the_other_sensor():
    scenario = load_scenario('slip')      # a slippery patch under the left wheel at the start
    sims = {sensors: Simulator(scenario.sim, scenario.geometry, 5, scenario.initial_pose,
                               scenario.disturbances, sensors)
            for sensors in (('encoders', 'imu'), ('encoders',), ('imu',), ())}
    delivered = {sensors: [] for sensors in sims}
    slipped = False
    for k in range(1, 121):
        t = 0.05 * k
        for sensors, sim in sims.items():
            sim.set_command(BodyTwist(t, 0.4, 2.0 * math.sin(0.2 * k)))
            delivered[sensors] += [(d.delivered_at, d.reading) for d in sim.advance(t)]
        truths = [sim.truth for sim in sims.values()]
        assert all(truth == truths[0] for truth in truths)
        assert len({sim.motor_commands for sim in sims.values()}) == 1
        slipped = slipped or any(sims[()].plant.slipping)
    assert slipped
    everything = delivered[('encoders', 'imu')]
    encoders = [(t, r) for t, r in everything if isinstance(r, WheelAngles)]
    imu = [(t, r.stamp, r.angular_velocity.tolist(), r.linear_acceleration.tolist())
           for t, r in everything if isinstance(r, ImuSample)]
    assert len(encoders) > 500 and len(imu) > 1000
    assert delivered[('encoders',)] == encoders
    assert [(t, r.stamp, r.angular_velocity.tolist(), r.linear_acceleration.tolist())
            for t, r in delivered[('imu',)]] == imu
    assert delivered[()] == []
    with pytest.raises(ValueError, match='gps'):
        Simulator(CONFIG, GEOMETRY, seed=1, sensors=('gps',))


def test_cmd_vel_sets_wheel_targets_with_the_geometric_track_width():
    sim = Simulator(CONFIG, GEOMETRY, seed=4)
    sim.set_command(BodyTwist(0.0, 0.2, 0.5))
    sim.advance(3.0)
    drive = sim.drive
    half = 0.5 * 0.5 * GEOMETRY.track_width
    assert (drive.target_left, drive.target_right) == pytest.approx((0.2 - half, 0.2 + half))
    truth = sim.truth
    assert isinstance(truth, GroundTruth)
    assert truth.v == pytest.approx(0.2, abs=0.01)
    # The wheels roll at the targets, but scrub turns the robot W / W_eff as fast.
    assert truth.omega == pytest.approx(0.5 / CONFIG.traction.effective_track_factor, abs=0.02)
    assert truth.v_right - truth.v_left == pytest.approx(truth.omega * GEOMETRY.track_width)


def test_motor_commands_bypass_the_loops_until_a_target_is_set():
    sim = Simulator(CONFIG, GEOMETRY, seed=5)
    sim.set_motor_commands(600.0, -100.0)
    sim.advance(0.5)
    assert sim.motor_commands == (480.0, -100.0)          # clipped to the driver's full scale
    assert math.isnan(sim.drive.target_left)
    sim.set_wheel_targets(0.0, 0.0)
    sim.advance(2.0)
    assert abs(sim.truth.v) < 0.01 and abs(sim.truth.omega) < 0.05


def test_initial_pose_is_the_truth_at_start():
    start = Pose2D(1.0, -2.0, 0.5)
    sim = Simulator(CONFIG, GEOMETRY, seed=6, initial_pose=start)
    assert sim.truth.pose == start
    sim.set_command(BodyTwist(0.0, 0.1, 0.0))
    sim.advance(2.0)
    pose = sim.truth.pose
    assert math.atan2(pose.y - start.y, pose.x - start.x) == pytest.approx(0.5, abs=0.01)


def test_bad_commands_raise_clear_errors():
    sim = Simulator(CONFIG, GEOMETRY, seed=7)
    with pytest.raises(ValueError):
        sim.set_wheel_targets(math.nan, 0.0)
    with pytest.raises(ValueError):
        sim.set_motor_commands(0.0, math.inf)


def test_truth_and_readings_stay_finite_under_a_violent_script():
    sim = Simulator(CONFIG, GEOMETRY, seed=8)
    rng = np.random.default_rng(0)
    for k in range(1, 41):
        sim.set_motor_commands(*rng.uniform(-480, 480, 2))
        for d in sim.advance(k * 0.05):
            r = d.reading
            values = [r.left, r.right] if isinstance(r, WheelAngles) else [*r.angular_velocity]
            assert all(math.isfinite(v) for v in values)
        t = sim.truth
        assert all(math.isfinite(v) for v in (t.pose.x, t.pose.y, t.pose.theta, t.v, t.omega))
        assert abs(t.v) < 1.0
