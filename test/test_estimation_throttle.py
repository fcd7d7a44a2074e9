"""Which estimates a node publishes: the first of each period, and over again after a jump back."""
from diffbot.estimation.throttle import PublishThrottle


def test_the_first_estimate_of_each_period_is_published_and_a_jump_back_starts_over():
    throttle = PublishThrottle(50.0)
    stamps = [10.0, 10.005, 10.019, 10.02, 10.021, 10.1, 10.099, 9.5, 9.51, 5.0, 5.001, 5.03, 5.0]
    assert [throttle.starts_period(t) for t in stamps] == [True] * len(stamps)   # takes nothing
    due = throttle.due(stamps)
    assert [i in due for i in range(len(stamps))] == [True, False, False, True, False, True, False, False, False,
                                                      True, False, True, False]
    assert PublishThrottle(0.0).due(stamps) == list(range(len(stamps)))
    throttle.reset()
    assert throttle.due([5.0]) == [0] and not throttle.starts_period(5.01)
