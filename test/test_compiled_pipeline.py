"""The compiled pipeline (estimation.compiled_pipeline, what the EKF node runs) gives what the
Pipeline gives: the same estimates bit for bit, the same counts, fed one reading at a time or in
the batches the stamp ordering releases, and its state carried from one call to the next."""
import math
import random
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from diffbot.bagio import BagReader
from diffbot.estimation import ekf_batch, load_estimation_config, make_pipeline
from diffbot.estimation.compiled_pipeline import CompiledPipeline, imu_row, supports
from diffbot.estimation.imu_mount import ImuMount
from diffbot.estimation.ordering import OrderedInput
from diffbot.estimation.pipeline import PublishSlots
from diffbot.estimation.sensors import SensorSettings
from diffbot.types import BodyTwist, ImuRates, ImuSample

ROOT = Path(__file__).resolve().parents[1]
BAGS = sorted((ROOT / 'bags').glob('*.bag'))


def fields(e):
    return (e.stamp, e.x, e.y, e.theta, e.v, e.omega, e.source, e.pose_cov.tolist(), e.twist_cov.tolist())


def as_rates(sample: ImuSample) -> ImuRates:
    """What the node decodes for the compiled pipeline."""
    row = imu_row(sample)
    return ImuRates(row[0], row[1:4], row[4:])


def readings(bag):
    return [(item.kind, item.reading) for item in BagReader(bag) if item.kind != 'truth']


def feed_ordered(pipeline, items, rates=False, due=None):
    """Through the stamp ordering, as the node feeds (a mount change goes to the pipeline); the
    estimates ``due`` accepts."""
    order, out = OrderedInput([pipeline], 0.1), []
    for kind, reading in items:
        if kind == 'mount':
            pipeline.mount = ImuMount.from_quaternion(reading)
            continue
        if kind == 'imu' and rates:
            reading = as_rates(reading)
        out += [fields(e) for _, e in order.push(kind, reading, arrival=reading.stamp, due=due)]
    return out + [fields(e) for _, e in order.flush()]


def assert_same_counts(compiled, pipeline):
    assert compiled.rejections == pipeline.rejections
    assert compiled.stats.accepted == pipeline.stats.accepted
    assert compiled.stats.rejected == pipeline.stats.rejected
    assert fields(compiled.latest()) == fields(pipeline.latest())


ESTIMATORS = ('ekf', 'dead_reckoning')


@pytest.mark.parametrize('name', ESTIMATORS)
@pytest.mark.parametrize('bag', BAGS, ids=lambda p: p.stem)
def test_the_compiled_pipeline_equals_the_pipeline_on_every_recorded_bag(bag, name):
    items = readings(bag)
    pipeline = make_pipeline(name)
    expected = feed_ordered(pipeline, items)
    compiled = CompiledPipeline(make_pipeline(name))
    assert feed_ordered(compiled, items, rates=True) == expected
    assert len(expected) > 100
    assert_same_counts(compiled, pipeline)


@pytest.mark.parametrize('name, reasons', [
    ('ekf', ('clock/jumped_back', 'gyro/late', 'wheels/jump_or_stamp', 'wheels/stamp', 'imu/non_finite',
             'imu/out_of_range', 'command/non_finite', 'command/out_of_range')),
    ('dead_reckoning', ('clock/jumped_back', 'wheels/jump_or_stamp', 'wheels/stamp', 'imu/out_of_range'))])
def test_the_compiled_pipeline_equals_the_pipeline_on_bad_readings_in_bag_order(bad_readings_bag, name, reasons):
    """Without the ordering the pipeline meets late readings and clock jumps; the compiled one
    is fed in batches of random sizes (its state carried between calls), with ImuSample and
    ImuRates alike."""
    items = readings(bad_readings_bag)
    pipeline = make_pipeline(name)
    expected = []
    for kind, reading in items:
        if kind == 'mount':
            pipeline.mount = ImuMount.from_quaternion(reading)
        else:
            expected += [fields(e) for e in pipeline.feed([(kind, reading)])]
    compiled = CompiledPipeline(make_pipeline(name))
    rng, got, batch = random.Random(4), [], []
    for k, (kind, reading) in enumerate(items + [('end', None)]):
        if kind in ('mount', 'end') or rng.random() < 0.3:
            got += [fields(e) for e in compiled.feed(batch)]
            batch = []
        if kind == 'mount':
            compiled.mount = ImuMount.from_quaternion(reading)
        elif kind != 'end':
            batch.append((kind, as_rates(reading) if kind == 'imu' and k % 2 else reading))
    assert got == expected
    assert_same_counts(compiled, pipeline)
    for reason in reasons:
        assert compiled.rejections[reason] > 0, reason


@pytest.mark.parametrize('name', ESTIMATORS)
def test_one_reading_at_a_time_and_other_settings(bad_readings_bag, name):
    config = load_estimation_config()
    config = replace(config, ekf=replace(config.ekf, use_commands=False, use_gyro_bias=False),
                     sensors=replace(config.sensors, encoders=replace(config.sensors.encoders, fuse=('v', 'omega'))),
                     dead_reckoning=replace(config.dead_reckoning, track_width_multiplier=1.08,
                                            left_variance_per_metre=3e-4))
    items = [(k, r) for k, r in readings(bad_readings_bag) if k != 'mount']
    pipeline, compiled = make_pipeline(name, config=config), CompiledPipeline(make_pipeline(name, config=config))
    for kind, reading in items:
        if kind == 'cmd_vel':
            assert pipeline.command(reading) is compiled.command(reading) is None
            continue
        a, b = getattr(pipeline, kind)(reading), getattr(compiled, kind)(reading)
        assert (a is None and b is None) or fields(a) == fields(b)
    assert_same_counts(compiled, pipeline)


@pytest.mark.parametrize('name', ESTIMATORS)
@pytest.mark.parametrize('bag', BAGS + ['bad readings'], ids=lambda p: getattr(p, 'stem', p))
def test_readings_held_until_a_publish_slot_opens_give_the_same_published_estimates(
        bag, name, bad_readings_bag, monkeypatch):
    """The nodes' due (PublishSlots at 50 Hz): readings wait in the compiled pipeline until one
    could open a slot; what is published, counted and kept as the latest is the Pipeline's,
    with several readings to a kernel call."""
    items = readings(bad_readings_bag if bag == 'bad readings' else bag)
    pipeline = make_pipeline(name)
    expected = feed_ordered(pipeline, items, due=PublishSlots(50.0))
    compiled = CompiledPipeline(make_pipeline(name))
    calls, kernel = [], ekf_batch._run
    monkeypatch.setattr(ekf_batch, '_run', lambda order, *rest: calls.append(order.size) or kernel(order, *rest))
    assert feed_ordered(compiled, items, rates=True, due=PublishSlots(50.0)) == expected
    assert_same_counts(compiled, pipeline)
    assert len(expected) > 50 and len(calls) < sum(calls) / 3    # each reading runs once (the counts)


def test_publish_slots_take_the_first_estimate_of_each_slot_and_start_over_after_a_jump_back():
    slots = PublishSlots(50.0)
    stamps = [10.0, 10.005, 10.019, 10.02, 10.021, 10.1, 10.099, 9.5, 9.51, 5.0, 5.001, 5.03, 5.0]
    assert [slots.opens(t) for t in stamps] == [True] * len(stamps)   # takes nothing
    assert [slots(t) for t in stamps] == [True, False, False, True, False, True, False, False, False,
                                          True, False, True, False]
    assert all(PublishSlots(0.0)(t) for t in stamps)
    slots.reset()
    assert slots(5.0) and not slots.opens(5.01)


def test_only_the_estimates_due_are_made_and_the_latest_is_kept():
    items = [r for r in readings(ROOT / 'bags' / 'paper.bag')[:400] if r[0] != 'mount']
    every = CompiledPipeline(make_pipeline('ekf')).feed(items)
    asked = []
    compiled = CompiledPipeline(make_pipeline('ekf'))
    due = compiled.feed(items, due=lambda stamp: asked.append(stamp) or len(asked) % 5 == 0)
    assert asked == [e.stamp for e in every]
    assert [fields(e) for e in due] == [fields(e) for e in every[4::5]]
    assert fields(compiled.latest()) == fields(every[-1])
    pipeline = make_pipeline('ekf')
    assert [fields(e) for e in pipeline.feed(items, due=lambda stamp: True)] == [fields(e) for e in every]


def test_a_measurement_the_pipeline_refuses_is_counted():
    """A gyro variance of 0: the Pipeline's Measurement raises; the compiled pipeline counts the
    reading as the gyro's numeric rejection and goes on."""
    config = load_estimation_config()
    sensors = replace(config.sensors, gyro=SensorSettings(('yaw_rate',), (0.0,), use_message_covariance=False))
    config = replace(config, sensors=sensors)
    sample = ImuSample(1.0, np.array([0.0, 0.0, 0.1]))
    with pytest.raises(ValueError):
        make_pipeline('ekf', config=config).imu(sample)
    compiled = CompiledPipeline(make_pipeline('ekf', config=config))
    assert compiled.imu(sample) is None
    assert compiled.imu(ImuSample(1.01, np.array([0.0, 0.0, 0.1]))) is None
    assert compiled.rejections == {'gyro/numeric': 2}
    assert compiled.stats.accepted == {'imu': 2}


def test_what_it_does_not_take():
    config = load_estimation_config()
    yaw = replace(config, sensors=replace(config.sensors, imu_orientation=replace(
        config.sensors.imu_orientation, fuse=('yaw',))))
    for pipeline in (make_pipeline('ekf_paper'), make_pipeline('ekf', config=yaw)):
        assert not supports(pipeline)
        with pytest.raises(ValueError, match='compiled pipeline takes'):
            CompiledPipeline(pipeline)
    with pytest.raises(ValueError, match="no 'odometry' readings"):
        CompiledPipeline(make_pipeline('ekf')).feed([('odometry', BodyTwist(1.0, 0.1, 0.0))])


def test_long_batches():
    """More readings in one feed than its buffers first hold."""
    items = [r for r in readings(ROOT / 'bags' / 'paper.bag')[:5000] if r[0] != 'mount']
    pipeline = make_pipeline('ekf')
    expected = [fields(e) for e in pipeline.feed(items)]
    assert [fields(e) for e in CompiledPipeline(make_pipeline('ekf')).feed(items)] == expected
    assert math.isfinite(expected[-1][1])
