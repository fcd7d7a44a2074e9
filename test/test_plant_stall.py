"""One wheel's stall detection (diffbot.plant.stall): found within one reading of the configured
time while driven without rolling, never while rolling or barely driven, and the cut lasts the
cool-down. Times are plant seconds passed in."""
from diffbot.plant.config import StallConfig
from diffbot.plant.stall import StallWatch

PERIOD = 0.01                   # s between encoder readings


def test_a_driven_wheel_that_does_not_roll_stalls_within_the_configured_time():
    config = StallConfig()
    watch = StallWatch(config, 'left')
    t, position = 0.0, 0.0
    while not watch.update(t, 300.0, position):
        t += PERIOD
        assert t <= config.time + PERIOD + 1e-9
    assert t >= config.time - 1e-9 and watch.cutting(t)
    assert watch.cutting(t + config.cooldown - PERIOD)
    assert not watch.cutting(t + config.cooldown + 1e-9)


def test_a_wheel_rolling_or_barely_driven_is_not_stalled():
    config = StallConfig()
    watch = StallWatch(config, 'left')
    for k in range(300):                                    # 3 s rolling at 0.02 m/s
        assert not watch.update(k * PERIOD, 300.0, 0.02 * k * PERIOD)
    for k in range(300):                                    # 3 s blocked below min_command
        assert not watch.update(3.0 + k * PERIOD, config.min_command - 1.0, 0.06)
