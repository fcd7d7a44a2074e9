"""The offset between the clock that stamps a stream (the robot's) and this computer's clock.

ROS 1 stamps a sensor reading with the clock of the machine that measured it and leaves the
clocks to the machines: on the robot and the laptop they differ unless both run chrony or NTP.
The estimators order and fuse readings by these stamps, and the controller ages its estimate by
them, so a robot whose clock is behind looks stale and one whose clock is ahead looks fresher
than it is.

With stamps from one clock and arrival times from the other, every reading gives

    arrival - stamp = offset + latency,     offset = this clock - the robot's clock,

and the latency is never negative, so the smallest ``arrival - stamp`` over a window is the
offset plus the smallest latency of the window. That is what ``ClockOffsetMonitor`` reports as
the offset: it cannot tell a clock offset from a link whose every message is that late (one
that slow is unfit for the loop anyway), and it reads a true offset too high by the link's
smallest latency (a millisecond on a wire, ten on a busy WiFi). Positive: the robot's clock is
behind; negative: ahead.

Nothing here reads a clock: the caller gives every time, in seconds (arrivals on its own clock,
stamps on the robot's). The thresholds are diffbot.diagnostics.ClockOffsetConfig.
"""
from __future__ import annotations

import math
import threading
from collections import deque

from diffbot.diagnostics import ClockOffsetConfig, Health, Level

#: s; arrival times this far before the newest one mean this clock was set back (smaller steps
#: back come from the topics' threads taking their arrival times in one order and their turn in
#: another)
JUMP_BACK = 1.0

#: What to do about clocks that disagree (the commands are in docs/ros.md, section "Clocks").
ADVICE = ('synchronise the clocks: install chrony on both machines and make the laptop the '
          'robot\'s time server (docs/ros.md, "Clocks")')


class ClockOffsetMonitor:
    """The offset of the clock that stamps ``source`` from the receiver's; see the module
    docstring. Thread-safe.

    source: the stamped streams as people know them ('/joint_states and /imu/data').
    consequence: what an offset at ERROR does, as a clause ('the controller holds the robot still').
    """

    def __init__(self, source: str, config: ClockOffsetConfig = ClockOffsetConfig(),
                 consequence: str = 'the controller holds the robot still'):
        self.source = source
        self.config = config
        self.consequence = consequence
        self.readings = 0                       # readings taken in all
        self._lock = threading.Lock()
        self._minima: deque = deque()           # (arrival, delay), delays increasing: the window's minimum first
        self._arrivals: deque = deque()         # arrival times within the window
        self._last_arrival = -math.inf

    def reading(self, arrival: float, stamp: float) -> None:
        """Take one reading stamped ``stamp`` (s, the sender's clock) that arrived at
        ``arrival`` (s, this clock). An arrival more than JUMP_BACK before the newest (this
        clock was set back) starts the measurement over."""
        delay = arrival - stamp
        if not math.isfinite(delay):
            return
        with self._lock:
            if arrival < self._last_arrival - JUMP_BACK:
                self._minima.clear()
                self._arrivals.clear()
                self._last_arrival = arrival
            self._last_arrival = max(self._last_arrival, arrival)
            self.readings += 1
            while self._minima and self._minima[-1][1] >= delay:
                self._minima.pop()
            self._minima.append((arrival, delay))
            self._arrivals.append(arrival)
            self._trim(arrival)

    def _trim(self, now: float) -> None:
        start = now - self.config.window
        while self._minima and self._minima[0][0] < start:
            self._minima.popleft()
        while self._arrivals and self._arrivals[0] < start:
            self._arrivals.popleft()

    def offset(self, now: float) -> float:
        """s, this clock minus the sender's plus the smallest latency, over the window ending
        at ``now``; NaN until the window's readings span ``min_span`` s."""
        with self._lock:
            return self._offset(now)

    def _offset(self, now: float) -> float:
        self._trim(now)
        if not self._arrivals or self._arrivals[-1] - self._arrivals[0] < self.config.min_span:
            return math.nan
        return self._minima[0][1]

    def level(self, now: float) -> Level:
        """OK, WARN or ERROR for the offset at ``now`` (OK while it is not measured)."""
        with self._lock:
            return self._level(self._offset(now))

    def _level(self, offset: float) -> Level:
        c = self.config
        if abs(offset) > c.error_above:
            return Level.ERROR
        if abs(offset) > c.warn_above:
            return Level.WARN
        return Level.OK

    def summary(self, now: float) -> str:
        """A short clause for a status line: 'the robot's clock is about 2.0 s behind this
        computer's' (rounded to 0.1 s, so that it stays the same while the offset wanders);
        '' while not measured."""
        offset = self.offset(now)
        if math.isnan(offset):
            return ''
        return f'the robot\'s clock is about {abs(offset):.1f} s {_side(offset)} this computer\'s'

    def health(self, now: float, name: str = 'clock offset') -> Health:
        """The offset's level and a sentence that says what it means and what to do."""
        with self._lock:
            offset = self._offset(now)
            in_window = len(self._arrivals)
        c = self.config
        values = (('offset_s', f'{offset:.4f}' if math.isfinite(offset) else 'nan'),
                  ('readings_in_window', str(in_window)), ('window_s', f'{c.window:g}'),
                  ('warn_above_s', f'{c.warn_above:g}'), ('error_above_s', f'{c.error_above:g}'))
        if math.isnan(offset):
            return Health(name, Level.OK, f'not measured yet: {self.source} of the last '
                                          f'{c.window:g} s span less than {c.min_span:g} s',
                          values)
        level = self._level(offset)
        measured = (f'{self.source} arrive stamped {abs(offset):.3f} s {_side(offset)} this '
                    f'computer\'s clock (the smallest delay from stamp to arrival over '
                    f'{c.window:g} s, latency included)')
        cause = ('the robot\'s clock and this computer\'s disagree' if offset < 0.0 else
                 'the robot\'s clock and this computer\'s disagree (or every reading took that '
                 'long to arrive: see the link)')
        if level == Level.OK:
            return Health(name, Level.OK, f'clocks agree: {measured}', values)
        if level == Level.WARN:
            return Health(name, Level.WARN, f'{measured}: {cause}; readings are ordered and '
                                            f'aged wrongly by that much, and beyond '
                                            f'{c.error_above:g} s {self.consequence}; {ADVICE}',
                          values)
        return Health(name, Level.ERROR, f'{measured}: {cause}; by more than {c.error_above:g} s '
                                         f'an estimate\'s age and the order of readings and '
                                         f'commands are wrong, and {self.consequence} until they '
                                         f'agree; {ADVICE}', values)


def _side(offset: float) -> str:
    """Where the robot's clock is for an offset (this clock minus the robot's)."""
    return 'behind' if offset > 0.0 else 'ahead of'
