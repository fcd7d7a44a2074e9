"""The pipeline gives the same estimates and counts however its readings are batched, ordered or
not, and tells a configuration it cannot run (a quantity a sensor does not offer) by its setting."""
import random
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from diffbot.bag import read_bag
from diffbot.estimation import Pipeline, load_estimation_config
from diffbot.estimation.config import SensorSettings
from diffbot.estimation.mount import ImuMount
from diffbot.estimation.records import ESTIMATORS, IMU, MOUNT, reading_of
from diffbot.replay import fed_readings, run_replay
from diffbot.bag import Topics
from diffbot.types import ImuSample

ROOT = Path(__file__).resolve().parents[1]
BAGS = sorted((ROOT / 'bags').glob('*.bag'))


def bag_readings(path):
    return read_bag(path).readings


def fed_in_batches(pipeline, readings, rng):
    """The readings fed in batches of random sizes (1 to 40), then flushed."""
    out, i = [], 0
    while i < len(readings):
        n = rng.randint(1, 40)
        out.append(pipeline.feed(readings[i:i + n]))
        i += n
    out.append(pipeline.flush())
    return np.concatenate(out)


@pytest.mark.parametrize('name', ESTIMATORS)
@pytest.mark.parametrize('ordered', [False, True])
def test_batches_of_any_size_give_what_one_call_gives(bad_readings_bag, name, ordered):
    readings = bag_readings(bad_readings_bag)
    assert np.count_nonzero(readings['kind'] == MOUNT) == 1       # a mount change mid-bag
    whole = Pipeline(name, ordered=ordered)
    expected = np.concatenate([whole.feed(readings), whole.flush()])
    for seed in range(3):
        pipeline = Pipeline(name, ordered=ordered)
        got = fed_in_batches(pipeline, readings, random.Random(seed))
        assert got.tobytes() == expected.tobytes()
        assert pipeline.rejections == whole.rejections and pipeline.stats == whole.stats
    assert len(expected) > 1000 and whole.rejections


@pytest.mark.parametrize('bag', BAGS, ids=lambda p: p.stem)
def test_fed_in_arrival_order_as_a_node_feeds_it_gives_the_replays_estimates(bag):
    """A node hands its pipeline the readings in batches as they come; the replay the whole bag
    (the recorder's interleaving undone): the same estimates."""
    result = run_replay(bag, ['ekf'])
    node = Pipeline('ekf', ordered=True)
    got = fed_in_batches(node, fed_readings(read_bag(bag), Topics(), use_bag_mount=True), random.Random(1))
    assert got.tobytes() == result.tracks['ekf'].rows.tobytes()


def test_one_reading_at_a_time_through_the_core_types():
    readings = bag_readings(ROOT / 'bags' / 'paper.bag')[:3000]
    whole = Pipeline('ekf').feed(readings)
    one = Pipeline('ekf')
    made = []
    for r in readings:
        if r['kind'] == IMU:
            sample = ImuSample(float(r['stamp']), r['rate'].copy(), r['rate_cov'].reshape(3, 3).copy())
            e = one.imu(sample)
        else:
            e = None
            one.feed(r.reshape(1))
            if r['kind'] == 0:
                e = one.latest()
        if e is not None:
            made.append((e.stamp, e.x, e.y, e.theta))
    assert made[-1] == tuple(whole[-1][['stamp', 'x', 'y', 'theta']].tolist())


def test_a_measurement_that_is_not_valid_is_counted_and_the_pipeline_goes_on():
    config = load_estimation_config()
    sensors = replace(config.sensors, gyro=SensorSettings(('yaw_rate',), (0.0,), use_message_covariance=False))
    pipeline = Pipeline('ekf', config=replace(config, sensors=sensors))
    assert pipeline.imu(ImuSample(1.0, np.array([0.0, 0.0, 0.1]))) is None
    assert pipeline.imu(ImuSample(1.01, np.array([0.0, 0.0, 0.1]))) is None
    assert pipeline.rejections == {'gyro/numeric': 2}
    assert pipeline.stats.accepted == {'imu': 2}


def test_a_quantity_a_sensor_does_not_offer_is_an_error_naming_the_setting():
    config = load_estimation_config()
    sensors = replace(config.sensors, gyro=SensorSettings(('yaw',), (1e-3,)))
    with pytest.raises(ValueError, match=r"sensors\.gyro\.fuse: 'yaw' is not offered"):
        Pipeline('ekf', config=replace(config, sensors=sensors))
    with pytest.raises(ValueError, match='unknown estimator'):
        Pipeline('kalman')


def test_a_new_mount_applies_from_the_next_reading():
    flipped = Pipeline('ekf')
    upright = Pipeline('ekf', mount=ImuMount())
    sample = ImuSample(1.0, np.array([0.0, 0.0, 0.2]), np.eye(3) * 1e-4)
    assert flipped.imu(sample).omega < 0 < upright.imu(sample).omega       # the paper's IMU is upside down
    flipped.mount = ImuMount()
    later = ImuSample(1.01, np.array([0.0, 0.0, 0.2]), np.eye(3) * 1e-4)
    assert flipped.imu(later).omega > 0
    assert reading_of(later)['kind'] == IMU
