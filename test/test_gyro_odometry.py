"""Gyro odometry (estimation/gyro_odometry.py): the gyro's heading less its bias learnt at rest,
the encoders' distance; on a robot whose turns scrub more than the configuration knows."""
from dataclasses import replace

import numpy as np
import pytest

from diffbot.estimation import Pipeline, load_estimation_config
from diffbot.estimation.records import estimate_of, readings_of
from synthetic import TOUR, drive, gyro_samples, wheel_angles

BIAS = 0.016            # rad/s, the paper robot's gyro bias
NOISE = 0.002           # rad/s, its noise at rest
SCRUB = 1.15            # the robot turns 15 % less than its wheels claim; the configuration says 1.0


def readings(d, imu=True, gap=None):
    """Wheel angles and (unless imu is False) gyro samples of drive d in stamp order; gap: (t0, t1)
    s in which the gyro is silent."""
    values = wheel_angles(d, quantise=True)
    if imu:
        values += [s for s in gyro_samples(d, bias=BIAS, noise=NOISE)
                   if gap is None or not gap[0] <= s.stamp < gap[1]]
    values.sort(key=lambda v: v.stamp)
    return readings_of(values)


def final(name, readings, config=None):
    """(the last estimate, the pipeline) of estimator ``name`` fed the readings in stamp order."""
    pipeline = Pipeline(name, config=config, ordered=True)
    out = np.concatenate([pipeline.feed(readings), pipeline.flush()])
    return estimate_of(out[-1], name), pipeline


@pytest.fixture(scope='module')
def tour():
    return drive(TOUR, scrub=SCRUB)


def position_error(estimate, d):
    return float(np.hypot(estimate.pose.x - d.truth[-1, 0], estimate.pose.y - d.truth[-1, 1]))


def test_the_heading_is_the_gyros_less_the_bias_learnt_at_rest(tour):
    estimate, pipeline = final('gyro_odometry', readings(tour))
    assert pipeline.state[0]['rest_bias'] == pytest.approx(BIAS, abs=5 * NOISE / np.sqrt(250))
    heading_error = abs(estimate.pose.theta - tour.truth[-1, 2])
    dead_reckoning, _ = final('dead_reckoning', readings(tour))
    # the tour turns 4.6 rad in all: 15 % scrub leaves the wheels' heading about 0.3 rad off
    assert abs(dead_reckoning.pose.theta - tour.truth[-1, 2]) > 0.2
    assert heading_error < 0.01
    assert position_error(estimate, tour) < 0.02 < position_error(dead_reckoning, tour) / 5


def test_where_the_gyro_is_silent_the_wheels_heading_fills_in(tour):
    silent = (6.5 + tour.t[0], 8.5 + tour.t[0])           # 2 s without a gyro reading, in the arc
    with_gap, _ = final('gyro_odometry', readings(tour, gap=silent))
    without, _ = final('gyro_odometry', readings(tour))
    # the 2 s of turning at the wheels' claimed rate: 15 % of that turn off, not all of it
    turned = abs(np.interp(silent[1], tour.t, tour.truth[:, 2]) - np.interp(silent[0], tour.t, tour.truth[:, 2]))
    assert abs(with_gap.pose.theta - without.pose.theta) == pytest.approx(turned * (SCRUB - 1), rel=0.3)


def test_without_an_imu_it_is_dead_reckoning(tour):
    alone, _ = final('gyro_odometry', readings(tour, imu=False))
    dead_reckoning, _ = final('dead_reckoning', readings(tour, imu=False))
    assert alone.pose == dead_reckoning.pose


def test_gyrodometry_takes_the_wheels_heading_where_the_two_agree():
    straight = drive(TOUR[:1] + [replace(TOUR[1], v_left=0.2, v_right=0.2)])   # at rest, then straight
    config = load_estimation_config()
    switching = replace(config, gyro_odometry=replace(config.gyro_odometry, switch_threshold=0.05))
    gyrodometry, _ = final('gyro_odometry', readings(straight), switching)
    dead_reckoning, _ = final('dead_reckoning', readings(straight))
    assert gyrodometry.pose == dead_reckoning.pose          # the gyro's noise never enters
    plain, _ = final('gyro_odometry', readings(straight))
    assert plain.pose != dead_reckoning.pose


def test_a_bad_setting_is_an_error_naming_it():
    config = load_estimation_config()
    with pytest.raises(ValueError, match='switch_threshold'):
        replace(config.gyro_odometry, switch_threshold=-1.0)
