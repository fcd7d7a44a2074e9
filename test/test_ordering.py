"""Stamp order across topics: released oldest first, waiting only for live streams."""
import math

import pytest

from diffbot.estimation.ordering import StampOrder


def stamps(released):
    return [item for _, item in released]


def test_items_wait_until_every_stream_has_passed_their_stamp():
    order = StampOrder(('wheels', 'imu'), max_wait=0.1)
    assert order.push('wheels', 1.00, 1.00) == []          # imu not heard from yet: wait
    assert stamps(order.push('imu', 0.996, 0.996)) == [0.996]
    assert stamps(order.push('imu', 1.004, 1.004)) == [1.00]
    assert stamps(order.push('wheels', 1.01, 1.01)) == [1.004]


def test_interleaving_of_arrival_does_not_change_the_release_order():
    """Two receivers see the topics skewed either way by up to 50 ms (within max_wait)."""
    wheels = [(0.01 * k, 'wheels') for k in range(1, 50)]
    imu = [(0.004 * k + 0.001, 'imu') for k in range(1, 120)]
    results = []
    for wheel_delay, imu_delay in ((0.0, 0.05), (0.05, 0.0), (0.0, 0.0)):
        arrivals = sorted(wheels + imu, key=lambda e: e[0] + (wheel_delay if e[1] == 'wheels' else imu_delay))
        order = StampOrder(('wheels', 'imu'), max_wait=0.1)
        out = []
        for t, stream in arrivals:
            out += stamps(order.push(stream, t, t))
        results.append(out + stamps(order.flush()))
        assert order.dropped_old == 0
    assert results[0] == results[1] == results[2] == sorted(results[0])


def test_a_silent_stream_is_waited_for_at_most_max_wait():
    order = StampOrder(('wheels', 'imu'), max_wait=0.1)
    order.push('imu', 0.0, 'i0')
    order.push('wheels', 0.0, 'w0')
    released = stamps(order.push('wheels', 0.05, 'w1'))       # imu at 0.0: still live
    assert 'w1' not in released
    released = stamps(order.push('wheels', 0.2, 'w2'))        # imu 0.2 s behind: silent
    assert 'w1' in released and 'w2' in released


def test_ties_go_in_stream_order_and_held_items_last():
    order = StampOrder(('wheels', 'imu'), max_wait=0.1)
    released = order.push('imu', 1.0, 'imu') + order.hold('cmd_vel', 1.0, 'cmd')
    released += order.push('wheels', 1.0, 'wheels')
    assert stamps(released) == ['wheels', 'imu', 'cmd']


def test_a_command_is_released_after_the_older_sensor_readings():
    order = StampOrder(('wheels', 'imu'), max_wait=0.1)
    order.push('wheels', 1.00, 'w')
    order.push('imu', 1.00, 'i')
    assert order.hold('cmd_vel', 1.005, 'cmd') == []          # sensors only reached 1.00
    order.push('imu', 1.004, 'i2')
    released = stamps(order.push('wheels', 1.01, 'w2') + order.push('imu', 1.008, 'i3')
                      + order.push('imu', 1.012, 'i4'))
    assert released.index('i2') < released.index('cmd') < released.index('w2')


def test_an_item_older_than_what_was_released_is_dropped_and_counted():
    order = StampOrder(('wheels', 'imu'), max_wait=0.1)
    order.push('wheels', 1.0, 'w')
    order.push('imu', 1.0, 'i')
    order.push('wheels', 1.01, 'w1')
    order.push('imu', 1.01, 'i1')
    assert order.first_dropped == math.inf
    order.push('wheels', 0.7, 'old')
    order.push('imu', 0.5, 'older')
    order.push('wheels', 0.9, 'newer')
    assert order.dropped_old == 3 and len(order) == 0
    assert order.first_dropped == 0.5                  # where the lost readings begin


def test_max_wait_must_be_positive():
    with pytest.raises(ValueError, match='max_wait'):
        StampOrder(('a',), 0.0)
