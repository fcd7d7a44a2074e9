"""Stamp order across streams: released oldest first, waiting only for live streams; and the
replay's undoing of a recorder's interleaving of the topics."""
import math

import numpy as np
import pytest

from diffbot.estimation import records
from diffbot.estimation.ordering import Ordering, recorder_interleave
from diffbot.estimation.records import COMMAND, IMU, MOUNT, WHEELS


def reading(kind, stamp, label=None):
    """A READING of ``kind`` at ``stamp`` (s) carrying ``label`` (a number) in its left field."""
    r = records.readings(1)
    r['kind'], r['stamp'], r['left'] = kind, stamp, stamp if label is None else label
    return r


def push(order, kind, stamp, label=None):
    """Push a reading; the labels of what is released then, in order."""
    early = order.push(reading(kind, stamp, label))
    out = [] if early is None else [float(early[0]['left'])]
    while (r := order.release()) is not None:
        out.append(float(r[0]['left']))
    return out


def warm(order, until=0.95):
    """Encoders and IMU heard from at 0 and at ``until`` s (released): the first max_wait, in
    which a stream not heard from yet (odometry) is waited for, is over."""
    for kind, t in ((WHEELS, 0.0), (IMU, 0.0), (WHEELS, until), (IMU, until)):
        push(order, kind, t, -1)
    return order


def flush(order):
    out = []
    while (r := order.release(any_held=True)) is not None:
        out.append(float(r[0]['left']))
    return out


def test_readings_wait_until_every_stream_has_passed_their_stamp():
    order = warm(Ordering(max_wait=0.1))
    assert push(order, WHEELS, 1.00) == []                   # imu not heard from yet: wait
    assert push(order, IMU, 0.996) == [0.996]
    assert push(order, IMU, 1.004) == [1.00]
    assert push(order, WHEELS, 1.01) == [1.004]


def test_interleaving_of_arrival_does_not_change_the_release_order():
    """Two receivers see the topics skewed either way by up to 50 ms (within max_wait)."""
    wheels = [(0.01 * k, WHEELS) for k in range(1, 50)]
    imu = [(0.004 * k + 0.001, IMU) for k in range(1, 120)]
    results = []
    for wheel_delay, imu_delay in ((0.0, 0.05), (0.05, 0.0), (0.0, 0.0)):
        arrivals = sorted(wheels + imu, key=lambda e: e[0] + (wheel_delay if e[1] == WHEELS else imu_delay))
        order = Ordering(max_wait=0.1)
        out = []
        for t, kind in arrivals:
            out += push(order, kind, t)
        results.append(out + flush(order))
        assert order.dropped == 0
    assert results[0] == results[1] == results[2] == sorted(results[0])


def test_a_silent_stream_is_waited_for_at_most_max_wait():
    order = Ordering(max_wait=0.1)
    push(order, IMU, 0.0, 10)
    push(order, WHEELS, 0.0, 20)
    released = push(order, WHEELS, 0.05, 21)                 # imu at 0.0: still live
    assert 21 not in released
    released = push(order, WHEELS, 0.2, 22)                  # imu 0.2 s behind: silent
    assert 21 in released and 22 in released


def test_a_stream_not_heard_from_is_waited_for_during_the_first_max_wait():
    order = Ordering(max_wait=0.1)
    assert push(order, WHEELS, 1.0) + push(order, IMU, 1.0) + push(order, WHEELS, 1.09) == []
    assert push(order, WHEELS, 1.11) == [1.0, 1.0, 1.09, 1.11]       # odometry never came: not waited for


def test_ties_go_in_stream_order_and_commands_last():
    order = warm(Ordering(max_wait=0.1))
    released = push(order, IMU, 1.0, 2) + push(order, COMMAND, 1.0, 3) + push(order, WHEELS, 1.0, 1)
    assert released == [1, 2, 3]


def test_a_command_is_released_after_the_older_sensor_readings():
    order = warm(Ordering(max_wait=0.1))
    push(order, WHEELS, 1.00, 1)
    push(order, IMU, 1.00, 2)
    assert push(order, COMMAND, 1.005, 9) == []              # sensors only reached 1.00
    push(order, IMU, 1.004, 3)
    released = push(order, WHEELS, 1.01, 4) + push(order, IMU, 1.008, 5) + push(order, IMU, 1.012, 6)
    assert released.index(3) < released.index(9) < released.index(4)


def test_a_reading_older_than_what_was_released_is_dropped_and_counted():
    order = warm(Ordering(max_wait=0.1))
    for kind, t in ((WHEELS, 1.0), (IMU, 1.0), (WHEELS, 1.01), (IMU, 1.01)):
        push(order, kind, t)
    assert order.first_dropped == math.inf
    push(order, WHEELS, 0.7)
    push(order, IMU, 0.5)
    push(order, WHEELS, 0.9)
    assert order.dropped == 3 and len(order) == 0
    assert order.dropped_from == {'wheels': 2, 'imu': 1}
    assert order.first_dropped == 0.5                        # where the lost readings begin


def test_a_full_order_releases_its_oldest_reading_early():
    order = warm(Ordering(max_wait=0.1))                     # the IMU stays at 0.95 s: wheels wait
    capacity = order.waiting.size
    out = []
    for k in range(capacity + 5):
        out += push(order, WHEELS, 1.0 + 1e-6 * k, k)
    assert out == [0, 1, 2, 3, 4] and len(order) == capacity
    assert flush(order) == list(range(5, capacity + 5))     # nothing lost, in order


def test_max_wait_must_be_positive():
    with pytest.raises(ValueError, match='reorder_wait'):
        Ordering(0.0)


# --------------------------------------------------------------------------- the recorder's interleave
def interleaved(items, expected=(True, True), lag=2.0):
    """recorder_interleave of (kind, stamp) items in bag order: the indices it gives, in order."""
    kinds = np.array([k for k, _ in items], np.int64)
    stamps = np.array([t for _, t in items], float)
    return recorder_interleave(kinds, stamps, np.array(list(expected) + [False] * (len(records.SENSOR_KINDS) - 2)),
                               lag).tolist()


def test_interleave_goes_by_stamp_across_topics_and_a_command_after_the_readings_before_it():
    items = [(WHEELS, 1.00), (WHEELS, 1.01), (COMMAND, 1.01), (IMU, 0.996), (IMU, 1.004), (IMU, 1.012)]
    assert interleaved(items) == [3, 0, 4, 1, 2, 5]


def test_interleave_waits_for_a_silent_topic_at_most_the_recorder_lag():
    items = [(IMU, 1.0), (WHEELS, 1.2), (WHEELS, 1.6), (WHEELS, 1.75)]
    assert interleaved(items[:1], expected=(False, True), lag=0.5) == [0]
    # the IMU may send older ones: w1.2 waits until it is lag s older than the newest stamp
    order = interleaved(items, expected=(False, True), lag=0.5)
    assert order == [0, 1, 2, 3]


def test_interleave_passes_mounts_at_their_place():
    items = [(WHEELS, 1.0), (MOUNT, 1.005), (IMU, 1.001), (WHEELS, 1.01)]
    assert interleaved(items) == [0, 1, 2, 3]


def backlog(arrival_known: bool, clock_lags: bool = False):
    """Encoders (100 Hz) and IMU (250 Hz) arriving as stamped until 1 s, then a 3 s pause of
    the receiving process: afterwards the IMU's thread reads its whole backlog before the
    encoders' thread reads theirs (all at 4 s; with ``clock_lags``, a simulated clock not yet
    caught up: still 1 s). The order's release; what it dropped."""
    order = Ordering(max_wait=0.1)
    live = [(0.01 * k, WHEELS) for k in range(1, 101)] + [(0.004 * k + 0.0005, IMU) for k in range(1, 250)]
    late = ([(0.004 * k + 0.0005, IMU) for k in range(250, 1000)]
            + [(0.01 * k, WHEELS) for k in range(101, 401)])
    out = []
    resumed = 1.0 if clock_lags else 4.0
    for i, (stamp, kind) in enumerate(sorted(live) + late):
        r = reading(kind, stamp)
        r['arrival'] = (stamp if stamp < 1.0 else resumed + 1e-5 * i) if arrival_known else math.nan
        assert order.push(r) is None
        while (released := order.release()) is not None:
            out.append(float(released[0]['left']))
    return out + flush(order), order.dropped


def test_the_backlog_of_a_paused_process_is_merged_in_stamp_order_not_dropped():
    released, dropped = backlog(arrival_known=True)
    assert dropped == 0
    assert len(released) == 400 + 999
    assert released == sorted(released)


def test_without_arrival_times_the_backlog_read_one_stream_first_is_dropped():
    """What the catch-up prevents: the encoders' backlog looks older than the IMU's already
    released (this is the stamp order without arrival times, as before)."""
    _, dropped = backlog(arrival_known=False)
    assert dropped > 250


def test_the_backlog_is_merged_also_while_a_simulated_clock_has_not_caught_up():
    """Under use_sim_time the node's ROS clock, read right after the pause, may not have moved
    yet: the arrivals show no gap, and the streams heard from are waited for."""
    released, dropped = backlog(arrival_known=True, clock_lags=True)
    assert dropped == 0 and released == sorted(released)


def test_a_second_publisher_stamped_ahead_holds_up_nothing_and_drops_nothing():
    """A rogue IMU reading stamped 2 s ahead (within the estimators' future_tolerance) among
    live streams: the genuine readings go on in stamp order, the rogue one waits for its turn;
    without arrival times the encoders looked silent and 2 s of readings were dropped."""
    for arrival_known in (True, False):
        order = Ordering(max_wait=0.1)
        stream = sorted([(0.01 * k, WHEELS) for k in range(1, 400)] + [(0.004 * k + 0.0005, IMU) for k in range(1, 1000)])
        out = []
        for i, (stamp, kind) in enumerate(stream):
            pushed = [(stamp, kind)] + ([(stamp + 2.0, IMU)] if i == 300 else [])
            for s, k in pushed:
                r = reading(k, s)
                r['arrival'] = stamp if arrival_known else math.nan
                order.push(r)
                while (released := order.release()) is not None:
                    out.append(float(released[0]['left']))
        out += flush(order)
        if arrival_known:
            assert order.dropped == 0 and len(out) == len(stream) + 1 and out == sorted(out)
        else:
            assert order.dropped > 400
