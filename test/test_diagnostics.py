"""diffbot.diagnostics without ROS: what a SensorMonitor, the ClockMonitor and estimator_health
say about streams whose faults are made up here, reading by reading.

Times are seconds of a made-up clock; a 100 Hz stream has readings 0.01 s apart.
"""
import dataclasses
import math

import numpy as np
import pytest

from diffbot.config import ConfigError, from_mapping
from diffbot.diagnostics import (FROZEN, SATURATED, ClockMonitor, DiagnosticsConfig, Health, Level,
                                 SensorHealthConfig, SensorMonitor, estimator_health, worst)
from diffbot.types import Estimate

CONFIG = SensorHealthConfig(min_rate=50.0, window=1.0, stale_after=0.1, silent_after=0.5,
                            frozen_after=0.2, clip_level=8.7, max_rejected_fraction=0.05)


def feed(monitor, t0, t1, rate=100.0, values=None, ranged=(), changing=True):
    """Readings every 1 / rate s in [t0, t1); values(t) gives each reading's numbers."""
    verdicts = []
    for t in np.arange(t0, t1, 1.0 / rate):
        v = values(t) if values else (math.sin(7.0 * t), t)
        verdicts.append(monitor.reading(float(t), float(t) - 0.002, v, ranged, changing))
    return verdicts


def test_a_steady_stream_is_ok_with_its_rate_age_and_delay():
    m = SensorMonitor('/imu/data', CONFIG)
    feed(m, 0.0, 2.0)
    h = m.health(2.0)
    assert h.level == Level.OK
    assert float(h.value('rate_hz')) == pytest.approx(100.0, abs=1.0)     # one reading per window
    assert float(h.value('age_s')) <= 0.01 + 1e-9
    assert float(h.value('delay_s')) == pytest.approx(0.002, abs=1e-6)
    assert h.value('received') == '200'


def test_silence_is_late_then_an_error_that_says_what_to_check():
    m = SensorMonitor('/joint_states', CONFIG, 'is the plant running?')
    feed(m, 0.0, 1.0)
    assert m.health(1.05).level == Level.OK
    late = m.health(1.2)
    assert late.level == Level.WARN and 'late' in late.message
    gone = m.health(1.6)
    assert gone.level == Level.ERROR
    assert 'no /joint_states reading for 0.6 s' in gone.message and 'is the plant running?' in gone.message


def test_a_stream_that_never_starts_is_an_error_after_the_silence_time():
    m = SensorMonitor('/imu/data', CONFIG)
    m.health(0.0)
    assert m.health(0.4).level == Level.OK
    assert m.health(0.6).level == Level.ERROR
    assert 'no /imu/data reading received' in m.health(0.6).message


def test_a_slow_stream_warns_once_a_whole_window_was_seen():
    m = SensorMonitor('/imu/data', CONFIG)
    feed(m, 0.0, 0.5, rate=20.0)          # 20 Hz: below 50 Hz, but only half a window seen
    assert m.health(0.5).level == Level.OK
    feed(m, 0.5, 2.0, rate=20.0)
    h = m.health(2.0)
    assert h.level == Level.WARN and 'below the 50 Hz' in h.message


def test_a_stream_back_after_a_silence_counts_its_rate_from_its_return():
    m = SensorMonitor('/imu/data', CONFIG)
    feed(m, 0.0, 1.0)
    feed(m, 3.0, 3.3)                     # back after 2 s: not "slow", and its rate is its own
    h = m.health(3.3)
    assert h.level == Level.OK and float(h.value('rate_hz')) == pytest.approx(100.0, rel=0.05)


def test_identical_readings_while_changing_are_frozen_and_not_to_be_used():
    m = SensorMonitor('/imu/data', CONFIG)
    feed(m, 0.0, 1.0)
    verdicts = feed(m, 1.0, 1.5, values=lambda t: (0.1, 0.2, 9.8))
    stuck_for = np.arange(1.0, 1.5, 0.01) - 1.0
    # A reading is frozen once the same values have come for frozen_after s; earlier ones are not.
    assert [v == FROZEN for v in verdicts] == list(stuck_for >= 0.2 - 1e-9)
    h = m.health(1.5)
    assert h.level == Level.ERROR and 'repeated exactly the same reading' in h.message
    feed(m, 1.5, 1.6)                     # moving values again: no longer frozen
    assert m.health(1.6).level == Level.OK


def test_readings_that_may_repeat_are_not_frozen_while_nothing_should_change():
    m = SensorMonitor('/joint_states', CONFIG, frozen_level=Level.WARN)
    assert FROZEN not in feed(m, 0.0, 1.0, values=lambda t: (3.0, 4.0), changing=False)
    assert m.health(1.0).level == Level.OK
    verdicts = feed(m, 1.0, 1.5, values=lambda t: (3.0, 4.0), changing=True)
    assert FROZEN in verdicts and m.health(1.5).level == Level.WARN


def test_readings_at_the_range_are_saturated_counted_and_reported_for_a_window():
    m = SensorMonitor('/imu/data', CONFIG)
    rates = lambda t: (math.sin(7.0 * t), 0.0, 8.7 if 1.0 <= t < 1.2 else 3.0 + math.cos(7.0 * t))
    verdicts = feed(m, 0.0, 2.0, values=rates, ranged=())
    assert SATURATED not in verdicts
    m2 = SensorMonitor('/imu/data', CONFIG)
    verdicts = [m2.reading(float(t), float(t), rates(t), rates(t)) for t in np.arange(0.0, 2.0, 0.01)]
    assert verdicts.count(SATURATED) == 20
    h = m2.health(2.0)                    # the clipped readings are 0.8-1.0 s old: in the window
    assert h.level == Level.WARN and '20 /imu/data readings' in h.message and '8.7' in h.message
    assert m2.health(2.3).level in (Level.WARN, Level.ERROR)   # silent by now, still reported
    m2.reading(2.3, 2.3, (0.1, 0.0, 1.0), (0.1, 0.0, 1.0))
    assert m2.health(2.3).value('saturated_in_window') == '0' and m2.saturated == 20
    # either sign, an integer level, a NaN beside a clipped value
    m3 = SensorMonitor('/imu/data', dataclasses.replace(CONFIG, clip_level=9))
    assert [m3.reading(3.0 + 0.01 * i, None, (), r) for i, r in enumerate(
        [(0.0, -9.0), (math.nan, 9.5), (math.nan, 8.9), (8.99,)])] == [SATURATED, SATURATED, None, None]


def test_rejections_above_the_allowed_share_warn_and_name_the_reason():
    m = SensorMonitor('/joint_states', CONFIG)
    feed(m, 0.0, 1.0)
    m.rejected('non_finite', 0.95, count=3)                    # 3 of 103: below 5 %
    assert m.health(1.0).level == Level.OK
    m.rejected('non_finite', 0.99, count=10)
    h = m.health(1.0)
    assert h.level == Level.WARN and 'non_finite 13' in h.message
    assert h.value('rejected/non_finite') == '13'


def test_a_stream_far_above_its_rate_is_a_flood_once_a_whole_window_was_seen():
    m = SensorMonitor('/imu/data', dataclasses.replace(CONFIG, max_rate=200.0))
    feed(m, 0.0, 2.0)
    assert m.health(2.0).level == Level.OK
    feed(m, 2.0, 2.5, rate=2000.0)                       # 1000 more in half a second
    h = m.health(2.5)
    assert h.level == Level.WARN and 'flood' in h.message and '200 Hz expected' in h.message
    back = SensorMonitor('/imu/data', dataclasses.replace(CONFIG, max_rate=200.0))
    feed(back, 0.0, 0.5, rate=2000.0)                    # a backlog read at once, not a whole window
    assert 'flood' not in back.health(0.5).message


def test_two_publishers_at_once_are_a_warning_naming_both_until_one_is_gone():
    m = SensorMonitor('/imu/data', CONFIG)
    for k in range(100):
        m.reading(0.01 * k, 0.01 * k, publisher='/plant')
    assert m.health(1.0).level == Level.OK and m.health(1.0).value('publishers') == '/plant'
    m.reading(1.0, 1.0, publisher='/rogue')
    for k in range(101, 300):
        m.reading(0.01 * k, 0.01 * k, publisher='/plant')
    h = m.health(2.0)
    assert h.level == Level.WARN and '2 publishers at once: /plant, /rogue' in h.message
    assert m.health(3.0).level == Level.OK              # the rogue silent for a window


def test_readings_rejected_as_from_the_future_name_the_publisher_that_led():
    m = SensorMonitor('/imu/data', CONFIG)
    for k in range(100):
        m.reading(0.01 * k, 0.01 * k - 0.002, publisher='/plant')
        if k % 10 == 0:
            m.reading(0.01 * k, 0.01 * k + 10.0, publisher='/rogue')
            m.rejected('imu/future', 0.01 * k)
    h = m.health(1.0)
    assert h.level == Level.WARN and 'imu/future 10' in h.message
    assert '/rogue sent readings 10.0 s ahead' in h.message


def test_a_clock_that_goes_back_starts_the_windows_afresh():
    m = SensorMonitor('/imu/data', CONFIG)
    feed(m, 100.0, 101.0)
    feed(m, 1.0, 2.0)                     # a restarted simulation
    h = m.health(2.0)
    assert h.level == Level.OK and float(h.value('rate_hz')) == pytest.approx(100.0, abs=1.0)


def test_the_clock_monitor_sees_a_stopped_and_a_jumping_clock():
    c = ClockMonitor(stall_after=2.0, jump_back=1.0)
    for k in range(10):
        assert not c.tick(wall=0.1 * k, ros=100.0 + 0.2 * k)
    assert c.health(1.0).level == Level.OK
    c.tick(wall=3.5, ros=101.8)           # the same ROS time for 2.6 s of wall time
    assert c.is_stalled(3.5) and c.health(3.5).level == Level.ERROR
    assert '/clock' in c.health(3.5).message
    assert c.tick(wall=4.0, ros=1.0)      # jumped back: a new run
    assert not c.is_stalled(4.0) and c.jumps_back == 1


def estimate(heading_var):
    return Estimate(10.0, 0.0, 0.0, 0.0, 0.0, 0.0, pose_cov=np.diag([1e-4, 1e-4, heading_var]))


def test_an_estimator_missing_one_sensor_is_degraded_and_missing_all_is_an_error():
    ok = Health('/joint_states', Level.OK, 'fine')
    lost = Health('/imu/data', Level.ERROR, 'no /imu/data reading for 3.0 s')
    h = estimator_health('estimate', {'joint_states': ok, 'imu': ok}, estimate(1e-4))
    assert h.level == Level.OK and '+-0.6 deg' in h.message
    h = estimator_health('estimate', {'joint_states': ok, 'imu': lost}, estimate(4e-3))
    assert h.level == Level.WARN and 'degraded: imu not usable' in h.message
    assert float(h.value('heading_std_rad')) == pytest.approx(math.sqrt(4e-3), rel=1e-5)
    h = estimator_health('estimate', {'joint_states': lost, 'imu': lost}, None)
    assert h.level == Level.ERROR and 'no usable sensor readings' in h.message
    assert worst([Level.OK, Level.ERROR, Level.WARN]) == Level.ERROR


def test_the_configuration_is_typed_and_names_a_bad_key():
    config = from_mapping(DiagnosticsConfig, {'imu': {'clip_level': 4.3}})
    assert config.imu.clip_level == 4.3
    with pytest.raises(ConfigError, match='imu.clip_levle'):
        from_mapping(DiagnosticsConfig, {'imu': {'clip_levle': 4.3}})
    with pytest.raises(ConfigError, match='silent_after'):
        from_mapping(DiagnosticsConfig, {'pose': {'stale_after': 1.0, 'silent_after': 0.5}})


class FakeSubscription:
    """Stands in for diffbot.ros.watchdog.WatchedSubscription."""

    def __init__(self, name):
        self.resolved_name, self.idle_checks, self.resubscribed = name, 0, 0

    def connections(self):
        return 0

    def remake(self):
        self.resubscribed += 1
        self.idle_checks = 0


class FakeMaster:
    reachable = False

    def publisher_reachable(self, topic):
        return self.reachable


def test_the_watchdog_subscribes_again_only_once_the_publisher_can_be_reached():
    from diffbot.ros.diagnostics import ReachableWatchdog
    imu = FakeSubscription('/imu/data')
    dog = ReachableWatchdog(period=1.0, checks=2)
    dog.subscriptions.append(imu)
    dog._master = FakeMaster()
    for _ in range(10):                   # the link is down: no new subscriptions meanwhile
        assert dog.check({'/imu/data'}) == []
    dog._master.reachable = True          # back: the usual two checks, then one new subscription
    assert dog.check({'/imu/data'}) == [] and dog.check({'/imu/data'}) == ['/imu/data']
    assert imu.resubscribed == 1


def test_config_file_holds_the_documented_defaults():
    import dataclasses
    from diffbot.config import CONFIG_DIR, from_mapping, load_yaml
    from diffbot.diagnostics import DiagnosticsConfig

    def merged(base, given):
        return {k: merged(base[k], v) if isinstance(v, dict) else v for k, v in given.items()} | \
               {k: v for k, v in base.items() if k not in given}
    given = load_yaml(CONFIG_DIR / 'diagnostics.yaml')
    assert from_mapping(DiagnosticsConfig, merged(dataclasses.asdict(DiagnosticsConfig()), given)) == DiagnosticsConfig()
