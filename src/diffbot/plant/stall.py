"""One wheel's stall detection (StallConfig): a motor driven with at least ``min_command`` (of
+-480) for ``time`` s without its wheel rolling ``min_travel`` is stalled. The plant then cuts
both motors (a stalled gearmotor draws its stall current and heats; the robot would pivot about
the blocked wheel), reports it, refuses commands for ``cooldown`` s and then drives again on the
next command."""
from __future__ import annotations

from typing import Optional

from diffbot.plant.config import StallConfig


class StallWatch:
    """One wheel's stall detection; times in s of plant time.

    ``update(now, command, position)`` after each encoder reading, with the motor command
    (driver units) and the wheel's ground travel so far (m); ``cutting(now)`` is True from the
    stall until the cool-down is over. stalls: how many so far.
    """

    def __init__(self, config: StallConfig, wheel: str):
        self.config = config
        self.wheel = wheel
        self.stalls = 0
        self.cut_at: Optional[float] = None
        self.last_stall: Optional[tuple[float, float, float]] = None   # (t, command, travel m)
        self._anchor: Optional[tuple[float, float]] = None             # (t, position) driven since

    def update(self, now: float, command: float, position: float) -> bool:
        """True when this reading finds the wheel stalled (once per stall)."""
        if self.cut_at is not None:
            return False
        c = self.config
        if abs(command) < c.min_command:
            self._anchor = None
            return False
        if self._anchor is None or abs(position - self._anchor[1]) >= c.min_travel:
            self._anchor = (now, position)
            return False
        if now - self._anchor[0] < c.time:
            return False
        self.stalls += 1
        self.cut_at = now
        self.last_stall = (now, command, abs(position - self._anchor[1]))
        self._anchor = None
        return True

    def cutting(self, now: float) -> bool:
        """While stalled and cooling down; after the cool-down the wheel may be driven again."""
        if self.cut_at is None:
            return False
        if now - self.cut_at >= self.config.cooldown or now < self.cut_at:
            self.cut_at = None
            return False
        return True
