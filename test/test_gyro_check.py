"""The gyro against the wheels (diffbot.estimation.gyro_check): each verdict from readings made for it."""
import math

import numpy as np
import pytest

from diffbot.estimation import records
from diffbot.estimation.config import GyroCheckConfig, MountConfig
from diffbot.estimation.gyro_check import (AGREES, OPPOSITE, SCALE, UNJUDGED, UNRELATED, GyroWheelCheck,
                                           flipped_mount, mount_text)
from diffbot.estimation.mount import ImuMount
from diffbot.types import ImuSample
from synthetic import GEOM, TOUR, drive, gyro_samples, wheel_angles

UPSIDE_DOWN = ImuMount(MountConfig(roll=math.pi))


def tour_readings(scrub=1.08, upside_down=True, gyro_scale=1.0, on_its_side=False):
    """Two tours (about 10 s of turning): encoders at 100 Hz, a noisy biased gyro at 250 Hz, its
    rate scaled; on its side, the turn is about the IMU's y axis and its z axis has its bias and
    noise only."""
    d = drive(TOUR + TOUR, scrub=scrub)
    rng = np.random.default_rng(1)
    imu = []
    for s in gyro_samples(d, bias=0.016, noise=0.002, upside_down=upside_down):
        z = s.angular_velocity[2] * gyro_scale
        rate = [0.0, z, 0.016 + 0.002 * rng.standard_normal()] if on_its_side else [0.0, 0.0, z]
        imu.append(ImuSample(s.stamp, np.array(rate), s.angular_velocity_cov))
    wheels = wheel_angles(d, quantise=True)
    return records.readings_of(wheels + imu, [records.WHEELS] * len(wheels) + [records.IMU] * len(imu))


def check_of(readings, mount=UPSIDE_DOWN, batch=None, **config):
    check = GyroWheelCheck(GEOM, mount, GyroCheckConfig(**config), fix="--imu-mount '{mount}'")
    if batch is None:
        check.add(readings)
    else:                       # in arrival order, a node's passes
        readings = readings[np.argsort(readings['stamp'], kind='stable')]
        for k in range(0, len(readings), batch):
            check.add(readings[k:k + batch])
    return check.verdict()


@pytest.mark.parametrize('scrub', [1.0, 1.08, 1.15])
def test_a_gyro_with_the_right_mount_agrees_with_the_wheels_whatever_the_scrub(scrub):
    v = check_of(tour_readings(scrub=scrub))
    assert v.verdict == AGREES and not v.problem, v.message
    assert v.turning >= 6.0 and v.correlation > 0.99
    assert abs(v.scale - 1.0 / scrub) < 0.02          # the gyro turns as the robot, the wheels claim the scrub


def test_a_gyro_mounted_the_other_way_is_opposite_and_the_fix_names_the_mount():
    v = check_of(tour_readings(upside_down=False))
    assert v.verdict == OPPOSITE and v.problem
    assert v.correlation < -0.99
    assert "the IMU mount's roll is probably wrong" in v.message and "try --imu-mount '0 0 0'" in v.message
    assert f'over {v.turning:.0f} s of turning' in v.message and 9.0 <= v.turning <= 12.0, v.message


def test_fed_in_small_batches_the_check_finds_what_it_finds_in_one():
    readings = tour_readings(upside_down=False)
    whole, passes = check_of(readings), check_of(readings, batch=7)
    assert passes.verdict == whole.verdict == OPPOSITE
    assert passes.turning == pytest.approx(whole.turning, abs=0.5)
    assert passes.correlation == pytest.approx(whole.correlation, abs=0.01)
    assert passes.scale == pytest.approx(whole.scale, abs=0.01)


def test_an_imu_on_its_side_does_not_follow_the_wheels():
    v = check_of(tour_readings(on_its_side=True))
    assert v.verdict == UNRELATED and v.problem, v.message
    assert "--imu-mount 'YAW PITCH ROLL'" in v.message


@pytest.mark.parametrize('scale', [57.3, 0.3])
def test_a_rate_in_the_wrong_units_is_a_scale_problem(scale):
    v = check_of(tour_readings(gyro_scale=scale))
    assert v.verdict == SCALE and v.problem
    assert v.scale == pytest.approx(scale / 1.08, rel=0.05)


def test_a_gyro_scale_error_of_a_few_percent_is_no_problem():
    assert check_of(tour_readings(gyro_scale=1.03)).verdict == AGREES


def test_without_enough_turning_nothing_is_judged():
    readings = tour_readings(upside_down=False)
    first = readings[readings['stamp'] < 100.0 + 7.0]      # the first quarter circle only
    v = check_of(first)
    assert v.verdict == UNJUDGED and not v.problem and 'not judged yet' in v.message


def test_a_base_odometry_stands_in_for_encoders():
    readings = tour_readings(upside_down=False)
    wheels = readings[readings['kind'] == records.WHEELS]
    odometry = records.readings(len(wheels) - 1)
    odometry['kind'], odometry['stamp'] = records.ODOMETRY, wheels['stamp'][1:]
    dtheta = GEOM.wheel_radius * (np.diff(wheels['right']) - np.diff(wheels['left'])) / GEOM.track_width
    odometry['omega'] = dtheta / np.diff(wheels['stamp'])
    v = check_of(np.concatenate([odometry, readings[readings['kind'] == records.IMU]]))
    assert v.verdict == OPPOSITE, v.message


@pytest.mark.parametrize('mount, flipped', [((0, 0, math.pi), '0 0 0'), ((0, 0, 0), '0 0 3.142'),
                                            ((1.5708, 0, math.pi), '1.571 0 0')])
def test_the_flipped_mount_turns_the_gyro_the_other_way(mount, flipped):
    m = ImuMount(MountConfig(*mount))
    assert mount_text(flipped_mount(m)) == flipped
    rate = np.array([0.1, -0.2, 0.5])
    assert (flipped_mount(m).R @ rate)[2] == pytest.approx(-(m.R @ rate)[2] + 2 * (m.R[2, 0] * rate[0]), abs=1e-9)


def test_readings_kept_pass_by_pass_and_added_later_give_the_same_verdict():
    readings = tour_readings(upside_down=False)
    readings = readings[np.argsort(readings['stamp'], kind='stable')]
    whole = GyroWheelCheck(GEOM, UPSIDE_DOWN)
    whole.add(readings)
    kept = GyroWheelCheck(GEOM, UPSIDE_DOWN)
    for k in range(0, len(readings), 9):
        kept.keep(readings[k:k + 9])
        if k % 900 == 0:
            kept.add_kept()
    kept.add_kept()
    a, b = kept.verdict(), whole.verdict()
    assert (a.verdict, a.turning) == (b.verdict, b.turning)
    assert a.correlation == pytest.approx(b.correlation, abs=1e-12) and a.scale == pytest.approx(b.scale, abs=1e-12)


def test_an_encoder_glitch_and_a_gyro_spike_do_not_sway_the_verdict():
    readings = tour_readings()
    wheels = np.flatnonzero(readings['kind'] == records.WHEELS)
    readings['left'][wheels[300:303]] += 50.0              # a counter reset, back after three readings
    imu = np.flatnonzero(readings['kind'] == records.IMU)
    readings['rate'][imu[500], 2] = 60.0
    v = check_of(readings)
    assert v.verdict == AGREES and v.correlation > 0.99, v.message
