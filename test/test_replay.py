"""Offline replay of bags the tests write with rosbags: outputs, accuracy bounds, every error case."""
import csv
import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from diffbot.bag import BagWriter
from diffbot.estimation import load_estimation_config
from diffbot.estimation.mount import ImuMount
from diffbot.replay import ESTIMATES_HEADER, RECORDER_LAG, run_replay
from synthetic import TOUR, commands, drive, gyro_samples, wheel_angles, write_bag, write_base_link_imu_bag

ROOT = Path(__file__).resolve().parents[1]
GYRO_NOISE = 0.002      # rad/s, the paper robot's gyro at rest
GYRO_BIAS = 0.016       # rad/s


@pytest.fixture(scope='module')
def tour_bag(tmp_path_factory):
    """The tour with 8 % turn scrub, quantised encoders and a biased, noisy gyro."""
    path = tmp_path_factory.mktemp('bags') / 'tour.bag'
    d = drive(TOUR, scrub=1.08)
    write_bag(path, d, wheel_angles(d, quantise=True), gyro_samples(d, bias=GYRO_BIAS, noise=GYRO_NOISE),
              commands(TOUR))
    return path


def run_cli(*args, cwd=None, estimator='ekf'):
    env = dict(os.environ, PYTHONPATH=str(ROOT / 'src'))
    return subprocess.run([sys.executable, '-m', 'diffbot', 'replay', *map(str, args), '--no-progress',
                           '--estimator', estimator],
                          capture_output=True, text=True, cwd=cwd, env=env, timeout=120)


def test_replay_writes_the_three_outputs_with_the_contract_header(tour_bag, tmp_path):
    r = run_cli(tour_bag, '--out', tmp_path / 'out', estimator='all')
    assert r.returncode == 0, r.stderr
    with open(tmp_path / 'out' / 'estimates.csv') as f:
        rows = list(csv.reader(f))
    assert rows[0] == ESTIMATES_HEADER
    assert {row[0] for row in rows[1:]} == {'ekf', 'dead_reckoning', 'ekf_paper', 'gyro_odometry'}
    metrics = json.loads((tmp_path / 'out' / 'metrics.json').read_text())
    assert set(metrics['ekf']) >= {'position_rmse', 'heading_rmse', 'final_position_error'}
    assert (tmp_path / 'out' / 'trajectory.png').stat().st_size > 10_000


def test_replay_accuracy_against_ground_truth(tour_bag):
    result = run_replay(tour_bag, ['ekf', 'dead_reckoning'])
    ekf, dr = result.metrics['ekf'], result.metrics['dead_reckoning']
    # Heading: 8 % scrub on 0.6 rad of turning in place plus the arc leaves dead reckoning about
    # 0.34 rad off at the end; the gyro with its bias state keeps the EKF within a few hundredths
    # of a radian on average. Position follows: a few centimetres over 2.3 m driven.
    assert ekf['heading_rmse'] < 0.1
    assert ekf['position_rmse'] < 0.04
    assert ekf['final_position_error'] < dr['final_position_error'] / 3


def test_theta_is_unwrapped_in_estimates(tour_bag):
    result = run_replay(tour_bag, ['ekf'])
    theta = result.tracks['ekf'].array()[:, 3]
    assert theta.max() > 4.0           # the tour turns by 4.6 rad in all: past pi, no wrap-around
    assert abs(theta[1:] - theta[:-1]).max() < 0.05


def test_missing_bag_is_one_line_exit_2(tmp_path):
    r = run_cli(tmp_path / 'nope.bag', '--out', tmp_path / 'out')
    assert r.returncode == 2
    assert r.stderr.strip().count('\n') == 0 and 'no such file' in r.stderr
    assert 'Traceback' not in r.stderr


def test_a_directory_given_as_bag_is_one_line_exit_2(tmp_path):
    r = run_cli(tmp_path, '--out', tmp_path / 'out')
    assert r.returncode == 2
    assert r.stderr.strip().count('\n') == 0 and 'not a file' in r.stderr
    assert not (tmp_path / 'out').exists()


def test_a_few_stamps_out_of_order_are_a_warning_and_strict_makes_them_exit_1(tmp_path):
    """Three IMU messages stamped 0.5 s behind their neighbours, in the bag where they were
    received: dropped by the ordering and counted; the replay's result is usable (exit 0) and
    says so on stderr; --strict makes any loss exit code 1."""
    d = drive(TOUR)
    late = {300, 900, 1500}
    imu = [dataclasses.replace(s, stamp=s.stamp - 0.5) if k in late else s
           for k, s in enumerate(gyro_samples(d, noise=GYRO_NOISE))]
    received = sorted([(w.stamp, 0, w) for w in wheel_angles(d)] +
                      [(s.stamp + (0.5 if k in late else 0.0), 1, s) for k, s in enumerate(imu)],
                      key=lambda e: e[:2])
    path = tmp_path / 'late.bag'
    with BagWriter(path) as bag:
        for t, kind, item in received:
            (bag.wheels if kind == 0 else bag.imu)(t + 0.002, item)
    r = run_cli(path, '--out', tmp_path / 'out')
    assert r.returncode == 0, r.stderr
    warning = r.stderr.strip()
    assert warning.count('\n') == 0 and warning.startswith('diffbot replay: warning:'), warning
    assert '3 imu messages out of order' in warning and 'order/out_of_order' in warning
    metrics = json.loads((tmp_path / 'out' / 'metrics.json').read_text())
    assert metrics['ekf']['rejected'] == {'order/out_of_order': 3}
    strict = run_cli(path, '--out', tmp_path / 'out', '--force', '--strict')
    assert strict.returncode == 1 and strict.stderr == r.stderr
    clean = run_cli(tour_bag_path(tmp_path), '--out', tmp_path / 'clean', '--strict')
    assert clean.returncode == 0 and clean.stderr == '', clean.stderr


def tour_bag_path(tmp_path):
    """The tour without disturbances, nothing in it for an estimator to reject."""
    path = tmp_path / 'clean.bag'
    d = drive(TOUR)
    write_bag(path, d, wheel_angles(d), gyro_samples(d, noise=GYRO_NOISE), commands(TOUR))
    return path


def base_link_imu_bag(path):
    """The tour with a gyro mounted upright whose messages are in base_link, no /tf_static."""
    d = drive(TOUR, scrub=1.08)
    write_base_link_imu_bag(path, d, noise=GYRO_NOISE)
    return path, d


def test_an_imu_in_base_link_needs_no_mount_and_the_replay_says_which_it_used(tmp_path):
    path, d = base_link_imu_bag(tmp_path / 'base_link_imu.bag')
    result = run_replay(path, ['ekf'])
    assert result.imu_mount == "none: the IMU's messages are in base_link"
    theta = result.tracks['ekf'].array()[-1, 3]
    assert abs(theta - d.truth[-1, 2]) < 0.02
    # the configured mount (upside down, the paper robot's) would turn the gyro against the wheels
    flipped = run_replay(path, ['ekf'], mount=ImuMount(load_estimation_config().imu_mount))
    assert abs(flipped.tracks['ekf'].array()[-1, 3] - d.truth[-1, 2]) > 0.1
    assert flipped.imu_mount.endswith('as given')
    r = run_cli(tour_bag_path(tmp_path), '--out', tmp_path / 'out')
    assert 'IMU mount: yaw 0 pitch 0 roll 3.142 rad from config/estimation.yaml' in r.stdout, r.stdout


def test_a_gyro_that_turns_against_the_wheels_is_a_warning_that_names_the_fix(tmp_path):
    """The base_link bag's upright gyro through the paper robot's upside-down mount: the replay
    warns on stderr with the mount to try (exit code 0, 1 with --strict) and metrics.json says
    what the check found; through no mount (its messages' frame) the gyro agrees."""
    path, _ = base_link_imu_bag(tmp_path / 'base_link_imu.bag')
    flipped = run_cli(path, '--out', tmp_path / 'flipped', '--imu-mount', '0 0 3.141592653589793')
    assert flipped.returncode == 0, flipped.stderr
    warning, rejected = flipped.stderr.strip().split('\n')      # the gyro's, then the rejections it causes
    assert warning.startswith("diffbot replay: warning: the gyro's yaw rate runs opposite to the wheels' over ")
    assert "try --imu-mount '0 0 0'" in warning and 'gyro/gate' in rejected, flipped.stderr
    check = json.loads((tmp_path / 'flipped' / 'metrics.json').read_text())['gyro_check']
    assert check['verdict'] == 'opposite' and check['correlation'] < -0.99 and check['turning_s'] >= 4.0
    strict = run_cli(path, '--out', tmp_path / 'flipped', '--force', '--strict', '--imu-mount', '0 0 3.141592653589793')
    assert strict.returncode == 1 and strict.stderr == flipped.stderr
    right = run_cli(path, '--out', tmp_path / 'right', '--strict')
    assert right.returncode == 0 and right.stderr == '', right.stderr
    check = json.loads((tmp_path / 'right' / 'metrics.json').read_text())['gyro_check']
    assert check['verdict'] == 'agrees' and abs(check['scale'] - 1 / 1.08) < 0.02, check
    dead = run_cli(path, '--out', tmp_path / 'dead', estimator='dead_reckoning')
    assert 'gyro_check' not in json.loads((tmp_path / 'dead' / 'metrics.json').read_text())


def test_truncated_bag_writes_what_could_be_read_and_exits_2(tour_bag, tmp_path):
    data = tour_bag.read_bytes()
    cut = tmp_path / 'cut.bag'
    cut.write_bytes(data[:len(data) // 2])
    r = run_cli(cut, '--out', tmp_path / 'out')
    assert r.returncode == 2 and r.stderr.strip().count('\n') == 0, r.stderr
    assert 'truncated' in r.stderr
    with open(tmp_path / 'out' / 'estimates.csv') as f:
        rows = list(csv.reader(f))[1:]
    t_max = max(float(row[1]) for row in rows)
    assert 100.0 + 3.0 < t_max < 100.0 + 14.5          # about half of the 14.5 s drive


def test_corrupt_bag_is_one_line_exit_2(tour_bag, tmp_path):
    data = bytearray(tour_bag.read_bytes())
    mid = len(data) // 2
    data[mid:mid + 4096] = os.urandom(4096)
    bad = tmp_path / 'bad.bag'
    bad.write_bytes(bytes(data))
    r = run_cli(bad, '--out', tmp_path / 'out')
    assert r.returncode == 2 and r.stderr.strip().count('\n') == 0 and 'Traceback' not in r.stderr


def test_not_a_bag_is_one_line_exit_2(tmp_path):
    junk = tmp_path / 'junk.bag'
    junk.write_text('this is not a bag\n')
    r = run_cli(junk, '--out', tmp_path / 'out')
    assert r.returncode == 2 and 'not a readable ROS 1 bag' in r.stderr
    assert not (tmp_path / 'out').exists()


def test_bag_without_needed_topics_is_exit_2(tour_bag, tmp_path):
    r = run_cli(tour_bag, '--out', tmp_path / 'out', '--joint-states-topic', '/wheels', '--imu-topic', '/nothing')
    assert r.returncode == 2 and 'none of the needed topics' in r.stderr


def test_wrong_topic_type_is_exit_2(tour_bag, tmp_path):
    r = run_cli(tour_bag, '--out', tmp_path / 'out', '--imu-topic', '/joint_states')
    assert r.returncode == 2 and 'expected sensor_msgs/msg/Imu' in r.stderr


def test_existing_outputs_are_kept_unless_force(tour_bag, tmp_path):
    out = tmp_path / 'out'
    out.mkdir()
    (out / 'estimates.csv').write_text('precious\n')
    r = run_cli(tour_bag, '--out', out)
    assert r.returncode == 2 and '--force' in r.stderr
    assert (out / 'estimates.csv').read_text() == 'precious\n'
    assert run_cli(tour_bag, '--out', out, '--force').returncode == 0
    assert (out / 'estimates.csv').read_text().startswith('estimator,t,')


def test_bad_flag_values_are_one_line_errors(tour_bag, tmp_path):
    r = run_cli(tour_bag, '--out', tmp_path / 'o', '--imu-mount', '1 2')
    assert r.returncode == 2 and 'YAW PITCH ROLL' in r.stderr
    sensors = tmp_path / 's.yaml'
    sensors.write_text('odom_topc: /odom\n')
    r = run_cli(tour_bag, '--out', tmp_path / 'o', '--sensors', sensors)
    assert r.returncode == 2 and 'odom_topc' in r.stderr and 'Traceback' not in r.stderr


def test_help_lists_the_subcommands():
    env = dict(os.environ, PYTHONPATH=str(ROOT / 'src'))
    r = subprocess.run([sys.executable, '-m', 'diffbot', '--help'], capture_output=True, text=True, env=env)
    assert r.returncode == 0 and 'replay' in r.stdout


def test_empty_bag_is_one_line_exit_2(tmp_path):
    from diffbot.bag import BagWriter
    empty = tmp_path / 'empty.bag'
    BagWriter(empty).close()
    r = run_cli(empty, '--out', tmp_path / 'out')
    assert r.returncode == 2 and 'empty' in r.stderr and r.stderr.strip().count('\n') == 0


def test_unsorted_stamps_are_processed_counted_and_a_warning(tmp_path):
    from synthetic import Segment
    d = drive([Segment(1.0, 0.1, 0.1), Segment(1.0, 0.2, 0.2)])
    wheels = wheel_angles(d)
    bag = tmp_path / 'unsorted.bag'
    with BagWriter(bag) as w:
        for k, reading in enumerate(wheels):
            # every tenth message stamped 0.5 s in the past, as a misbehaving driver might
            stamp = reading.stamp - 0.5 if k % 10 == 5 else reading.stamp
            w.wheels(reading.stamp + 0.001, type(reading)(stamp, reading.left, reading.right))
    r = run_cli(bag, '--out', tmp_path / 'out', estimator='dead_reckoning')
    assert r.returncode == 0 and 'warning' in r.stderr and 'out of order' in r.stderr
    assert r.stderr.strip().count('\n') == 0
    assert (tmp_path / 'out' / 'estimates.csv').exists()
    # Dropped by the stamp ordering, as a node drops them, and counted. The first comes while
    # the ordering still waits for the other sensors at the start, and goes in by its stamp.
    late = sum(1 for k in range(len(wheels)) if k % 10 == 5)
    metrics = json.loads((tmp_path / 'out' / 'metrics.json').read_text())
    assert late - 1 <= metrics['dead_reckoning']['rejected']['order/out_of_order'] <= late


# --------------------------------------------------------- the recorder's interleaving of topics
IMU_RATE = 250.0        # Hz, synthetic.gyro_samples


def write_bag_with_imu_late(path, wheels, imu, cmds, start: float, length: float) -> None:
    """A bag as a recorder held up on the IMU topic writes it: the IMU readings stamped in
    [start, start + length) s all arrive at start + length, after the newer encoder readings;
    everything else arrives 2 ms after its stamp."""
    late_arrival = start + length + 0.0005

    def arrival(kind, stamp):
        return late_arrival if kind == 'i' and start <= stamp < start + length else stamp + 0.002
    events = [(w.stamp, 'w', w) for w in wheels] + [(s.stamp, 'i', s) for s in imu] + \
             [(c.stamp, 'c', c) for c in cmds]
    events = sorted(((arrival(kind, stamp), n, kind, item) for n, (stamp, kind, item) in enumerate(events)),
                    key=lambda e: e[:2])
    with BagWriter(path) as bag:
        for bag_time, _, kind, item in events:
            {'w': bag.wheels, 'i': bag.imu, 'c': bag.cmd_vel}[kind](bag_time, item)


@pytest.fixture(scope='module')
def tour_readings():
    d = drive(TOUR, scrub=1.08)
    return (wheel_angles(d, quantise=True), gyro_samples(d, bias=GYRO_BIAS, noise=GYRO_NOISE),
            commands(TOUR))


def test_imu_readings_recorded_late_give_the_estimates_of_a_bag_recorded_on_time(tour_readings, tmp_path):
    """The recorder held up on the IMU for 0.5 s, five times the nodes' reorder_wait: the bag's
    interleaving of the topics is not the data's, and the replay undoes it."""
    wheels, imu, cmds = tour_readings
    assert 0.5 > load_estimation_config().reorder_wait
    on_time, late = tmp_path / 'on_time.bag', tmp_path / 'late.bag'
    write_bag_with_imu_late(on_time, wheels, imu, cmds, start=105.0, length=0.0)
    write_bag_with_imu_late(late, wheels, imu, cmds, start=105.0, length=0.5)
    expected, result = run_replay(on_time, ['ekf']), run_replay(late, ['ekf'])
    assert 'order/out_of_order' not in result.metrics['ekf']['rejected']
    assert np.array_equal(result.tracks['ekf'].array(), expected.tracks['ekf'].array())


def test_readings_later_than_the_recorder_lag_are_dropped_and_counted(tour_readings, tmp_path):
    """Held up for 3 s: the IMU readings more than RECORDER_LAG older than the encoders' come
    after newer encoder readings were fed; every estimator's metrics count them."""
    wheels, imu, cmds = tour_readings
    bag = tmp_path / 'late.bag'
    write_bag_with_imu_late(bag, wheels, imu, cmds, start=105.0, length=3.0)
    result = run_replay(bag, ['ekf', 'dead_reckoning'])
    expected = (3.0 - RECORDER_LAG) * IMU_RATE     # to within an encoder period (2.5 IMU readings)
    for name in ('ekf', 'dead_reckoning'):
        assert abs(result.metrics[name]['rejected']['order/out_of_order'] - expected) <= 3
