"""The input checks of the one per-reading step (diffbot.estimation.step): a reading stamped far
ahead of its arrival is rejected before anything else sees it, and a clock jump back restarts
the estimate only on evidence (ROS time went back as well, or enough readings in a row say so).
"""
import math

import numpy as np
import pytest

from diffbot.estimation import Pipeline, records
from diffbot.estimation.config import EkfConfig, load_estimation_config, load_geometry
from diffbot.estimation.records import IMU, WHEELS

CONFIG = load_estimation_config()
EKF = CONFIG.ekf
SPEED = 0.2                 # m/s, both wheels
WHEEL_RADIUS = load_geometry().wheel_radius   # m


def drive(t0: float, seconds: float, arrival_offset: float = 0.0, start_angle: float = 0.0) -> np.ndarray:
    """Readings of a straight drive: encoders at 100 Hz and the IMU at 250 Hz from t0 (s),
    interleaved in stamp order, each arriving ``arrival_offset`` s after its stamp."""
    wheels = records.readings(int(seconds * 100))
    wheels['kind'] = WHEELS
    wheels['stamp'] = t0 + 0.01 * np.arange(1, wheels.size + 1)
    wheels['left'] = wheels['right'] = start_angle + SPEED / WHEEL_RADIUS * (wheels['stamp'] - t0)
    imu = records.readings(int(seconds * 250))
    imu['kind'] = IMU
    imu['stamp'] = t0 + 0.004 * np.arange(1, imu.size + 1) + 0.0005
    imu['rate'] = 0.0
    out = np.concatenate([wheels, imu])
    out = out[np.argsort(out['stamp'], kind='stable')]
    out['arrival'] = out['stamp'] + arrival_offset
    return out


def forged(stamps, arrivals) -> np.ndarray:
    """IMU readings stamped ``stamps`` (s) that arrive at ``arrivals`` (s)."""
    r = records.readings(len(stamps))
    r['kind'], r['stamp'], r['arrival'], r['rate'] = IMU, stamps, arrivals, 0.0
    return r


def interleave(genuine: np.ndarray, extra: np.ndarray, every: int) -> np.ndarray:
    """``extra``'s readings put into ``genuine`` one after every ``every``-th of it."""
    out, k = [], 0
    for i in range(genuine.size):
        out.append(genuine[i:i + 1])
        if (i + 1) % every == 0 and k < extra.size:
            out.append(extra[k:k + 1])
            k += 1
    assert k == extra.size
    return np.concatenate(out)


def test_readings_stamped_far_ahead_of_their_arrival_are_rejected_and_counted_and_change_nothing():
    run = drive(10.0, 3.0, arrival_offset=0.002)
    # a second's worth of forged IMU readings, 10 s ahead of ROS time, among the genuine ones
    at = run['arrival'][400:400 + 250 * 3:3][:50]
    hostile = interleave(run, forged(at + 10.0, at), every=15)
    clean, attacked = Pipeline('ekf', ordered=True), Pipeline('ekf', ordered=True)
    expected = np.concatenate([clean.feed(run), clean.flush()])
    got = np.concatenate([attacked.feed(hostile), attacked.flush()])
    assert attacked.rejections['imu/future'] == 50
    assert attacked.resets == 0 and 'clock/jumped_back' not in attacked.rejections
    assert 'order/out_of_order' not in attacked.rejections
    assert np.array_equal(got, expected)                  # the forged readings touched nothing
    assert got[-1]['x'] == pytest.approx(SPEED * 3.0, abs=0.02)


def test_a_stamp_within_the_tolerance_ahead_is_taken():
    pipeline = Pipeline('ekf', ordered=True)
    run = drive(10.0, 1.0, arrival_offset=-(EKF.future_tolerance - 0.1))   # a robot clock ahead
    pipeline.feed(run)
    pipeline.flush()
    assert 'imu/future' not in pipeline.rejections and 'wheels/future' not in pipeline.rejections
    assert pipeline.stats.accepted['imu'] == 250


def test_without_arrival_times_a_few_future_readings_cause_no_reset_storm():
    """A bag or a caller without arrival times: the forged readings get in, but the genuine
    readings after one, far behind it, are late, not a clock that went back, as long as they
    are not clock_jump_readings in a row (50 forged readings made 50 restarts before); once the
    forged readings stop, the genuine ones show their clock and the estimate restarts once."""
    run = drive(10.0, 3.0)
    run['arrival'] = math.nan
    at = run['stamp'][400:1000:12][:50]
    hostile = interleave(run, forged(at + 10.0, np.full(50, math.nan)), every=EKF.clock_jump_readings - 5)
    pipeline = Pipeline('ekf')
    last_forged = np.flatnonzero(hostile['stamp'] > 15.0)[-1]
    pipeline.feed(hostile[:last_forged + 1])
    assert 'clock/jumped_back' not in pipeline.rejections
    assert pipeline.rejections['wheels/late'] + pipeline.rejections['imu/late'] > 500
    pipeline.feed(hostile[last_forged + 1:])
    assert pipeline.rejections['clock/jumped_back'] == 1


def test_a_clock_that_went_back_with_ros_time_restarts_the_estimate_at_once():
    pipeline = Pipeline('ekf')
    pipeline.feed(drive(100.0, 2.0))
    first = pipeline.feed(drive(1.0, 1.0))                # a restarted simulation: ROS time back too
    assert pipeline.rejections['clock/jumped_back'] == 1
    assert first.size and first[0]['stamp'] < 2.0
    assert first[-1]['x'] == pytest.approx(SPEED * 1.0, abs=0.02)    # from the start pose again


def test_a_sensor_clock_set_back_while_ros_time_goes_on_restarts_after_enough_readings_in_a_row():
    pipeline = Pipeline('ekf')
    pipeline.feed(drive(100.0, 2.0))
    back = drive(50.0, 1.0)
    back['arrival'] = 102.0 + np.arange(back.size) * 0.0028     # ROS time goes on
    n = EKF.clock_jump_readings
    pipeline.feed(back[:n - 1])
    assert pipeline.resets == 0 and 'clock/jumped_back' not in pipeline.rejections
    late = pipeline.rejections['wheels/late'] + pipeline.rejections['imu/late']
    assert late == n - 1
    pipeline.feed(back[n - 1:])
    assert pipeline.rejections['clock/jumped_back'] == 1
    assert pipeline.latest().stamp == pytest.approx(51.0, abs=0.01)


@pytest.mark.parametrize('field,value', [('future_tolerance', 0.0), ('future_tolerance', -1.0),
                                         ('clock_jump_readings', 0)])
def test_the_settings_must_be_positive_and_the_error_names_them(field, value):
    with pytest.raises(ValueError, match=field):
        EkfConfig(**{field: value})


def test_the_pipeline_says_which_stamps_it_takes_for_the_future():
    pipeline = Pipeline('ekf')
    tolerance = EKF.future_tolerance
    assert pipeline.stamped_ahead(100.0 + tolerance + 0.01, 100.0)
    assert not pipeline.stamped_ahead(100.0 + tolerance - 0.01, 100.0)
    assert not pipeline.stamped_ahead(100.0, math.nan)


@pytest.mark.parametrize('bad_stamp', [0.0, math.nan])
def test_unstamped_readings_are_rejected_as_such_and_hold_nothing_up(bad_stamp):
    """A zero or NaN stamp is counted under its sensor's 'stamp' (the node's rejection window
    WARNs on it), never taken for a reading out of order, and the others' estimates stay as
    they were."""
    run = drive(10.0, 2.0, arrival_offset=0.002)
    unstamped = forged(np.full(20, bad_stamp), run['arrival'][100:120])
    mixed = interleave(run, unstamped, every=25)
    clean, fed = Pipeline('ekf', ordered=True), Pipeline('ekf', ordered=True)
    expected = np.concatenate([clean.feed(run), clean.flush()])
    got = np.concatenate([fed.feed(mixed), fed.flush()])
    assert fed.rejections == {'imu/stamp': 20}
    assert np.array_equal(got, expected)
