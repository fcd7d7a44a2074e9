"""diffbot.clock_offset without ROS: the offset between a sender's clock and the receiver's,
from made-up streams of (arrival, stamp) pairs with known offsets and latencies.

Times are seconds; the sender's clock is the receiver's minus ``offset`` (positive: behind).
"""
import math

import numpy as np
import pytest

from diffbot.clock_offset import ADVICE, ClockOffsetMonitor
from diffbot.config import ConfigError, from_mapping
from diffbot.diagnostics import ClockOffsetConfig, DiagnosticsConfig, Level

CONFIG = ClockOffsetConfig(window=2.0, min_span=0.1, warn_above=0.05, error_above=0.25)


def feed(monitor, t0, t1, offset, latency, rate=100.0):
    """Readings measured every 1 / rate s of receiver time in [t0, t1), stamped with the
    sender's clock, each sent ``latency(t)`` s after its measurement over one connection (in
    order: a late one holds up those behind it)."""
    arrival = -math.inf
    for t in np.arange(t0, t1, 1.0 / rate):
        arrival = max(arrival, float(t + latency(t)))
        monitor.reading(arrival, float(t - offset))


def jittery(smallest, seed=1):
    """Latencies of at least ``smallest`` s, with an exponential extra of mean 10 ms and one
    reading in twenty 100 ms later (a busy WiFi)."""
    rng = np.random.default_rng(seed)
    return lambda t: smallest + rng.exponential(0.01) + (0.1 if rng.random() < 0.05 else 0.0)


@pytest.mark.parametrize('offset', [0.3, -0.3, 2.0, -2.0, 0.0])
def test_the_offset_is_measured_as_the_offset_plus_the_smallest_latency(offset):
    m = ClockOffsetMonitor('/joint_states', CONFIG)
    feed(m, 0.0, 3.0, offset, jittery(0.004))
    assert m.offset(3.0) == pytest.approx(offset + 0.004, abs=0.002)


@pytest.mark.parametrize('offset, level', [(0.0, Level.OK), (0.03, Level.OK), (-0.03, Level.OK),
                                           (0.1, Level.WARN), (-0.1, Level.WARN),
                                           (0.3, Level.ERROR), (-0.3, Level.ERROR),
                                           (2.0, Level.ERROR), (-2.0, Level.ERROR)])
def test_levels_follow_the_magnitude_of_the_offset(offset, level):
    m = ClockOffsetMonitor('/joint_states', CONFIG)
    feed(m, 0.0, 2.0, offset, lambda t: 0.001)
    assert m.level(2.0) == level
    assert m.health(2.0).level == level


def test_an_error_says_which_way_by_how_much_what_it_does_and_what_to_do():
    m = ClockOffsetMonitor('/joint_states and /imu/data', CONFIG, 'the controller holds the robot still')
    feed(m, 0.0, 2.0, 2.0, lambda t: 0.002)
    h = m.health(2.0)
    assert h.level == Level.ERROR
    assert '/joint_states and /imu/data arrive stamped 2.002 s behind this computer\'s clock' in h.message
    assert 'the controller holds the robot still until they agree' in h.message
    assert ADVICE in h.message and 'chrony' in h.message
    assert float(h.value('offset_s')) == pytest.approx(2.002, abs=1e-6)
    assert m.summary(2.0) == 'the robot\'s clock is about 2.0 s behind this computer\'s'
    ahead = ClockOffsetMonitor('/joint_states', CONFIG)
    feed(ahead, 0.0, 2.0, -0.3, lambda t: 0.002)
    assert 'stamped 0.298 s ahead of this computer\'s clock' in ahead.health(2.0).message
    assert ahead.summary(2.0) == 'the robot\'s clock is about 0.3 s ahead of this computer\'s'


def test_a_warning_names_the_threshold_at_which_the_robot_is_held():
    m = ClockOffsetMonitor('/joint_states', CONFIG)
    feed(m, 0.0, 2.0, 0.1, lambda t: 0.0)
    h = m.health(2.0)
    assert h.level == Level.WARN
    assert 'beyond 0.25 s the controller holds the robot still' in h.message and ADVICE in h.message


def test_latency_alone_is_not_an_offset_when_some_readings_come_quickly():
    """A link whose readings are late (a queue 0.2 s long) for a tenth of each second: the
    smallest delay is the quick ones'."""
    m = ClockOffsetMonitor('/imu/data', CONFIG)
    feed(m, 0.0, 2.0, 0.0, lambda t: 0.002 if 0.5 <= t % 1.0 < 0.9 else 0.2)
    assert m.offset(2.0) == pytest.approx(0.002, abs=1e-9)
    assert m.level(2.0) == Level.OK


def test_nothing_is_judged_before_the_readings_span_min_span():
    m = ClockOffsetMonitor('/joint_states', CONFIG)
    assert math.isnan(m.offset(0.0)) and m.level(0.0) == Level.OK
    feed(m, 0.0, 0.095, 2.0, lambda t: 0.001)          # readings 0.09 s apart at most
    assert math.isnan(m.offset(0.095)) and m.level(0.095) == Level.OK
    assert 'not measured yet' in m.health(0.095).message and m.summary(0.095) == ''
    feed(m, 0.1, 0.12, 2.0, lambda t: 0.001)             # 0.101 - 0.001: a span of 0.1 s
    assert m.level(0.12) == Level.ERROR


def test_the_window_forgets_an_old_offset_after_the_clock_was_corrected():
    """The robot's clock stepped by chrony from 2 s behind to right: within a window the
    offset is the new one (the old readings' delays were larger, so the new minimum rules at
    once); when the clock steps the other way the old, smaller delays leave with the window."""
    m = ClockOffsetMonitor('/joint_states', CONFIG)
    feed(m, 0.0, 3.0, 2.0, lambda t: 0.001)
    feed(m, 3.0, 3.2, 0.0, lambda t: 0.001)
    assert m.offset(3.2) == pytest.approx(0.001) and m.level(3.2) == Level.OK
    feed(m, 3.2, 4.0, -2.0, lambda t: 0.001)            # now 2 s ahead
    assert m.offset(4.0) == pytest.approx(-1.999)
    feed(m, 4.0, 7.0, 0.0, lambda t: 0.001)             # back to right: after a window
    assert m.offset(5.0 + CONFIG.window) == pytest.approx(0.001)


def test_silence_empties_the_window_and_arrivals_running_back_start_over():
    m = ClockOffsetMonitor('/joint_states', CONFIG)
    feed(m, 10.0, 12.0, 1.0, lambda t: 0.001)
    assert m.level(12.0) == Level.ERROR
    assert math.isnan(m.offset(12.0 + CONFIG.window + 0.1))     # nothing arrived for a window
    feed(m, 20.0, 21.0, 1.0, lambda t: 0.001)
    feed(m, 0.0, 0.5, 0.0, lambda t: 0.001)                      # this clock was set back
    assert m.offset(0.5) == pytest.approx(0.001)


def test_non_finite_stamps_are_ignored():
    m = ClockOffsetMonitor('/joint_states', CONFIG)
    feed(m, 0.0, 1.0, 0.0, lambda t: 0.001)
    m.reading(1.0, math.nan)
    m.reading(1.0, math.inf)
    assert m.offset(1.0) == pytest.approx(0.001) and m.readings == 100


def test_the_configuration_is_checked_and_part_of_the_diagnostics_section():
    assert DiagnosticsConfig().clock_offset == ClockOffsetConfig()
    cfg = from_mapping(DiagnosticsConfig, {'clock_offset': {'warn_above': 0.02, 'error_above': 0.1}})
    assert cfg.clock_offset.warn_above == 0.02 and cfg.clock_offset.window == 30.0
    for bad in ({'warn_above': 0.3, 'error_above': 0.2}, {'window': 0.0}, {'min_span': -1.0},
                {'min_span': 40.0}, {'warn_above': 0.0}):
        with pytest.raises(ConfigError):
            from_mapping(ClockOffsetConfig, bad)
