"""The compiled replay (bag_columns, replay_order, estimation.ekf_batch) gives what the classes give.

The classes (TopicInterleave, OrderedInput, Pipeline, Ekf) are the reference: the feeding order
is held to them item for item on random streams, and whole replays are held to them estimate for
estimate, bit for bit, with the same rejection counts, on the recorded bags and on a bag made of
every kind of bad reading; for the EKF, dead reckoning and the paper's filter.
"""
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from diffbot.bag_columns import read_columns
from diffbot.bagio import ITEM_KINDS, BagReader
from diffbot.estimation import ekf_batch, load_estimation_config, make_pipeline
from diffbot.estimation.imu_mount import ImuMount
from diffbot.estimation.ordering import SENSOR_STREAMS, OrderedInput
from diffbot.estimation.sensors import SensorSettings
from diffbot.replay import TopicInterleave, run_replay
from diffbot.replay_order import CODES, feed_order

ROOT = Path(__file__).resolve().parents[1]
KINDS = {code: kind for kind, code in CODES.items()}


# --------------------------------------------------------------------------- the feeding order
class _Item:
    def __init__(self, index, stamp):
        self.index, self.stamp = index, stamp


def reference_order(codes, stamps, expected, lag, max_wait):
    """What run_replay's classes feed, as item indices, and how many the ordering dropped."""
    fed = []

    class Recorder:
        name = 'recorder'

        def feed(self, readings, due=None):
            fed.extend(item.index for _, item in readings)
            return []

    interleave, feed = TopicInterleave(lag), OrderedInput([Recorder()], max_wait)

    def go_on(ready):
        for kind, item, arrival in ready:
            if kind == 'mount':
                fed.append(item.index)
            else:
                feed.push(kind, item, arrival=arrival)
    interleave.expect(k for k, e in zip(SENSOR_STREAMS, expected) if e)
    for i, (code, stamp) in enumerate(zip(codes, stamps)):
        kind = KINDS[code]
        if kind in SENSOR_STREAMS:
            go_on(interleave.push(kind, stamp, _Item(i, stamp)))
        else:
            go_on(interleave.keep_place(kind, _Item(i, stamp), stamp))
    go_on(interleave.flush())
    feed.flush()
    return fed, feed.dropped_old


@st.composite
def streams(draw):
    """Items of every code with stamps that mostly advance: jitter, ties on a coarse grid, jumps
    back, topics that fall silent or arrive late, and the two stages' waits drawn too."""
    n = draw(st.integers(0, 50))
    codes = draw(st.lists(st.sampled_from(list(CODES.values())), min_size=n, max_size=n))
    steps = draw(st.lists(st.sampled_from([0.0, 0.004, 0.01, 0.05, 0.3]), min_size=n, max_size=n))
    jitter = draw(st.lists(st.sampled_from([0.0, 0.0, -0.01, 0.02, -0.2, -3.0, 1.0]), min_size=n, max_size=n))
    stamps = [round(t + j, 3) for t, j in zip(np.cumsum(steps).tolist(), jitter)]
    expected = draw(st.lists(st.booleans(), min_size=3, max_size=3))
    return codes, stamps, expected, draw(st.sampled_from([0.05, 0.5, 2.0])), draw(st.sampled_from([0.01, 0.1, 1.0]))


@settings(max_examples=400, deadline=None)
@given(streams())
def test_feed_order_is_the_interleave_then_the_stamp_order_item_for_item(stream):
    codes, stamps, expected, lag, max_wait = stream
    order, dropped, _ = feed_order(np.array(codes, np.int64), np.array(stamps, float),
                                   np.array(expected), lag, max_wait)
    assert (order.tolist(), dropped) == reference_order(codes, stamps, expected, lag, max_wait)


# --------------------------------------------------------------------------- whole replays
def assert_same_replay(bag, estimators=('ekf',), kernel=None, **kwargs):
    """The compiled replay and the classes' give the same; kernel: the estimators expected to
    go through the kernel (default: all)."""
    compiled = run_replay(bag, list(estimators), **kwargs)
    classes = run_replay(bag, list(estimators), compiled=False, **kwargs)
    kernel = set(estimators) if kernel is None else set(kernel)
    assert set(compiled.compiled) == kernel and not classes.compiled
    for name in estimators:
        a, b = compiled.tracks[name].array(), classes.tracks[name].array()
        assert a.shape == b.shape and np.array_equal(a, b), name
    assert compiled.metrics == classes.metrics
    assert compiled.error == classes.error
    assert np.array_equal(compiled.truth, classes.truth)
    return compiled


@pytest.mark.parametrize('bag', sorted((ROOT / 'bags').glob('*.bag')), ids=lambda p: p.stem)
def test_compiled_replay_equals_the_classes_on_every_recorded_bag(bag):
    result = assert_same_replay(bag, ('ekf', 'dead_reckoning', 'ekf_paper'))
    assert result.metrics['ekf']['estimates'] > 1000


def test_compiled_replay_equals_the_classes_on_a_bag_of_bad_readings(bad_readings_bag):
    result = assert_same_replay(bad_readings_bag, ('ekf', 'ekf_paper'))
    rejected = result.metrics['ekf']['rejected']
    # the stamp ordering drops what is older than what it fed (the clock jump, the late IMU
    # reading): the pipeline never sees a stamp go back in a replay
    for reason in ('wheels/stamp', 'wheels/non_finite', 'wheels/jump_or_stamp', 'imu/non_finite',
                   'imu/out_of_range', 'command/non_finite', 'command/out_of_range', 'order/out_of_order'):
        assert rejected.get(reason, 0) > 0, reason


@pytest.mark.parametrize('name, reasons', [
    ('ekf', ('clock/jumped_back', 'gyro/late', 'wheels/jump_or_stamp', 'wheels/stamp')),
    ('dead_reckoning', ('clock/jumped_back', 'wheels/jump_or_stamp', 'wheels/stamp', 'imu/out_of_range')),
    ('ekf_paper', ('clock/jumped_back', 'wheels/jump_or_stamp', 'wheels/stamp', 'imu/non_finite'))])
def test_the_kernel_equals_a_pipeline_fed_the_same_items_in_bag_order(bad_readings_bag, name, reasons):
    """Without the ordering the pipeline meets stamps that go back: late readings, clock jumps."""
    items = [item for item in BagReader(bad_readings_bag) if item.kind != 'truth']
    pipeline = make_pipeline(name)
    expected = []
    for item in items:
        if item.kind == 'mount':
            pipeline.mount = ImuMount.from_quaternion(item.reading)
        elif item.kind == 'cmd_vel':
            pipeline.command(item.reading)
        else:
            e = getattr(pipeline, item.kind)(item.reading)
            if e is not None:
                expected.append((e.stamp, e.x, e.y, e.theta, e.pose_cov[0, 0], e.pose_cov[1, 1], e.pose_cov[2, 2]))
    columns = read_columns(bad_readings_bag)
    fed = np.flatnonzero(columns.code != ITEM_KINDS.index('truth'))
    estimates, rejected = ekf_batch.run(make_pipeline(name), fed, columns.code, columns.row, columns.tables,
                                        ekf_batch.mount_rows(columns.tables['mount']))
    assert np.array_equal(estimates, np.array(expected))
    assert rejected == dict(pipeline.rejections)
    for reason in reasons:
        assert rejected.get(reason, 0) > 0, reason


def test_compiled_replay_equals_the_classes_with_a_given_mount_and_other_settings(bad_readings_bag):
    from diffbot.estimation.imu_mount import MountConfig
    config = load_estimation_config()
    config = replace(config, ekf=replace(config.ekf, use_commands=False, use_gyro_bias=False),
                     dead_reckoning=replace(config.dead_reckoning, track_width_multiplier=1.08,
                                            left_variance_per_metre=3e-4),
                     ekf_paper=replace(config.ekf_paper, period=0.03, l=0.2, literal_eq12=False))
    assert_same_replay(bad_readings_bag, ('ekf', 'dead_reckoning', 'ekf_paper'), config=config,
                       mount=ImuMount(MountConfig(roll=math.pi)))


@pytest.mark.parametrize('fuse', [('v', 'omega'), ('v_left', 'v', 'omega')])
def test_compiled_replay_equals_the_classes_when_the_encoders_fuse_body_speeds(bad_readings_bag, fuse):
    config = load_estimation_config()
    sensors = replace(config.sensors, encoders=replace(config.sensors.encoders, fuse=fuse),
                      gyro=SensorSettings(('yaw_rate',), (4e-4,), use_message_covariance=False))
    assert_same_replay(bad_readings_bag, ('ekf', 'ekf_paper'), config=replace(config, sensors=sensors))


def test_an_ekf_fusing_absolute_yaw_goes_message_by_message_beside_the_compiled_ones():
    """The IMU table holds no orientation: that EKF is replayed as with --no-compiled, the others
    from the tables, and the result is the same."""
    config = load_estimation_config()
    sensors = replace(config.sensors, imu_orientation=replace(config.sensors.imu_orientation, fuse=('yaw',)))
    assert_same_replay(ROOT / 'bags' / 'paper.bag', ('ekf', 'dead_reckoning', 'ekf_paper'),
                       kernel=('dead_reckoning',), config=replace(config, sensors=sensors))


def test_what_the_kernel_leaves_to_the_classes():
    """The IMU's absolute yaw, and a paper filter given one of the encoders' pairs alone (which
    it counts as unsupported)."""
    config = load_estimation_config()
    sensors = replace(config.sensors, imu_orientation=replace(config.sensors.imu_orientation, fuse=('yaw',)))
    for name in ('ekf', 'dead_reckoning', 'ekf_paper'):
        assert ekf_batch.supports(make_pipeline(name, config=config)), name
    assert not ekf_batch.supports(make_pipeline('ekf', config=replace(config, sensors=sensors)))
    assert not ekf_batch.supports(make_pipeline('ekf_paper', config=replace(config, sensors=sensors)))
    for fuse, taken in ((('v',), False), (('v_right', 'omega'), False), (('v_left', 'v', 'omega'), True),
                        (('v_right', 'v_left', 'omega'), True)):
        sensors = replace(config.sensors, encoders=replace(config.sensors.encoders, fuse=fuse))
        assert ekf_batch.supports(make_pipeline('ekf_paper', config=replace(config, sensors=sensors))) == taken, fuse


@pytest.mark.parametrize('encoders', [('v_right', 'v_left'), ('v', 'omega'), ()])
@pytest.mark.parametrize('name', ['ekf', 'dead_reckoning', 'ekf_paper'])
def test_the_kernel_takes_back_the_very_setup_it_was_packed(name, encoders):
    """pack and the kernel's _unpack: every field the same value of the same type and shape
    (an int array stays int, a bool a bool, an empty matrix keeps its columns)."""
    config = load_estimation_config()
    sensors = replace(config.sensors, encoders=replace(config.sensors.encoders, fuse=encoders))
    setup = ekf_batch.setup(make_pipeline(name, config=replace(config, sensors=sensors)))
    back = ekf_batch._unpack(*ekf_batch.pack(setup))
    assert back._fields == setup._fields
    for field, packed, unpacked in zip(setup._fields, setup, back):
        if isinstance(packed, np.ndarray):
            assert unpacked.dtype == packed.dtype and unpacked.shape == packed.shape, field
            np.testing.assert_array_equal(unpacked, packed, err_msg=field)
        else:
            assert type(unpacked) is type(packed) and unpacked == packed, field


def test_the_kernel_stops_where_a_measurement_would_be_refused():
    """A gyro variance of 0 makes a Measurement the classes refuse (MeasurementError); the kernel
    returns None, so that the replay takes the classes' path, which says so."""
    config = load_estimation_config()
    sensors = replace(config.sensors, gyro=SensorSettings(('yaw_rate',), (0.0,), use_message_covariance=False))
    pipeline = make_pipeline('ekf', config=replace(config, sensors=sensors))
    tables = {'wheels': np.zeros((0, 3)), 'cmd_vel': np.zeros((0, 3)),
              'imu': np.array([[1.0, 0.0, 0.0, 0.1] + [math.nan] * 9])}
    code, row = np.array([CODES['imu']]), np.array([0])
    assert ekf_batch.run(pipeline, np.array([0]), code, row, tables) is None


def test_compiled_replay_equals_the_classes_on_a_truncated_bag(bad_readings_bag, tmp_path):
    """The index is gone: both read the complete records by recovery and say so."""
    cut = tmp_path / 'cut.bag'
    cut.write_bytes(bad_readings_bag.read_bytes()[:-5000])
    result = assert_same_replay(cut, ('ekf', 'dead_reckoning'))
    assert 'truncated' in result.error and result.metrics['ekf']['estimates'] > 100


def test_the_cli_writes_the_same_estimates_without_the_compiled_path(bad_readings_bag, tmp_path):
    from test_replay import run_cli
    fast = run_cli(bad_readings_bag, '--out', tmp_path / 'fast', estimator='ekf')
    slow = run_cli(bad_readings_bag, '--out', tmp_path / 'slow', '--no-compiled', estimator='ekf')
    assert fast.returncode == slow.returncode and fast.stderr == slow.stderr.replace('slow', 'fast')
    assert (tmp_path / 'fast' / 'estimates.csv').read_bytes() == (tmp_path / 'slow' / 'estimates.csv').read_bytes()
    assert (tmp_path / 'fast' / 'metrics.json').read_bytes() == (tmp_path / 'slow' / 'metrics.json').read_bytes()
