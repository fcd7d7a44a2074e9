"""Which estimates a node publishes: the first of each 1 / rate s of message time.

An estimator makes an estimate for nearly every reading (about 350 a second on the paper's robot);
its node publishes at most ``rate`` a second of the readings' time: the first estimate whose
stamp falls in a period of 1 / rate s not published yet (every estimate with a rate of 0). A
stamp more than a second's periods behind the last one published (a clock that jumped back)
starts the periods over.
"""
from __future__ import annotations

import math
from typing import Optional


class PublishThrottle:
    """rate: Hz of message time; 0 publishes every estimate."""

    def __init__(self, rate: float):
        self.rate = rate
        self.last: Optional[int] = None          # the period published last

    def reset(self) -> None:
        self.last = None

    def starts_period(self, stamp: float) -> bool:
        """Whether an estimate stamped ``stamp`` (s) would be published now (nothing is taken)."""
        return self.rate <= 0.0 or _starts(math.floor(stamp * self.rate), self.last, self.rate)

    def due(self, stamps) -> list[int]:
        """The positions in ``stamps`` (s, in order) of the estimates to publish; their periods
        are taken."""
        rate, last = self.rate, self.last
        if rate <= 0.0:
            return list(range(len(stamps)))
        due = []
        for i, stamp in enumerate(stamps):
            period = math.floor(stamp * rate)
            if _starts(period, last, rate):
                last = period
                due.append(i)
        self.last = last
        return due


def _starts(period: int, last: Optional[int], rate: float) -> bool:
    """Whether ``period`` starts after ``last`` was published."""
    return last is None or period > last or period < last - rate
