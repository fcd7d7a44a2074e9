"""Which /cmd_vel publishers the plant obeys: the allow-list, competing publishers, and a
publisher's name taken over by another connection (AllowListConfig; times in s of plant time).

- Allow-list: a command from a node whose name is not on it is ignored (NOT_ALLOWED) and
  counted; an empty list lets any node drive.
- Competing: while two admitted nodes both commanded within ``compete_window``, the plant
  refuses every command and holds the robot still, until one of them falls silent.
- Taken over: a *run* is a stretch of commands without a pause of ``takeover_window``. Within a
  run, each node name must keep the connection it drove with (its publisher's address: host and
  port). ROS lets a second node start under a name already in use, and the master then shuts the
  first one down; the second one's commands arrive under the same name, over another connection.
  The first command of a name over another address than the one that drove this run holds the
  robot still (TAKEN_OVER) for the rest of the run: every command is refused until no command
  has come for ``takeover_window``; the first command after that pause starts a new run, from
  whichever connection sends it (a controller started again after the old one ended). The same
  publisher connecting again after a lost link keeps its address and is not a takeover.

Not a security boundary: any node on the ROS network can pick any name and address. What this
guards against is one node silently replacing another mid-run.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Optional

from diffbot.plant.config import AllowListConfig

#: What CommandGate.admit says of one command.
ADMITTED = 'admitted'
NOT_ALLOWED = 'not allowed'
TAKEN_OVER = 'name taken over'


@dataclass(frozen=True)
class Takeover:
    """A publisher's name taken over: ``publisher`` (node name) drove this run from ``old``
    (address, host:port) and then sent a command from ``new``, at plant time ``at``."""
    publisher: str
    old: str
    new: str
    at: float


class CommandGate:
    """See the module docstring; no clock of its own, every call takes the plant time.

    ignored: commands dropped by publisher (not on the allow-list). last_publisher: the node
    whose command was last admitted. runs: runs started. takeover: the current run's Takeover,
    or None; last_takeover: the most recent one, also after its run ended. takeovers: how many.
    """

    def __init__(self, config: AllowListConfig):
        self.config = config
        self.allowed = frozenset(config.publishers)
        self.ignored: Counter = Counter()
        self.last_publisher = ''
        self.runs = 0
        self.takeovers = 0
        self.takeover: Optional[Takeover] = None
        self.last_takeover: Optional[Takeover] = None
        self._heard: dict[str, float] = {}          # admitted publisher -> plant time last heard
        self._ignored_at: dict[str, float] = {}
        self._addresses: dict[str, str] = {}        # publisher -> address it drives this run from
        self._last_command: Optional[float] = None  # plant time of the run's last command

    def admit(self, publisher: str, now: float, address: str = '') -> str:
        """ADMITTED, NOT_ALLOWED or TAKEN_OVER for a command from node ``publisher`` over the
        connection from ``address`` (host:port; '' when unknown: not compared) at plant time now."""
        if self.allowed and publisher not in self.allowed:
            self.ignored[publisher] += 1
            self._ignored_at[publisher] = now
            return NOT_ALLOWED
        if not self.in_run(now):
            self._start_run()
        self._last_command = now
        if self.takeover is not None:
            return TAKEN_OVER
        known = self._addresses.get(publisher)
        if address and known and address != known:
            self.takeover = self.last_takeover = Takeover(publisher, known, address, now)
            self.takeovers += 1
            return TAKEN_OVER
        if address:
            self._addresses[publisher] = address
        self._heard[publisher] = now
        self.last_publisher = publisher
        return ADMITTED

    def in_run(self, now: float) -> bool:
        """Whether a run is going on: a command came within takeover_window before now."""
        last = self._last_command
        return last is not None and 0.0 <= now - last < self.config.takeover_window

    def _start_run(self) -> None:
        self.runs += 1
        self.takeover = None
        self._addresses.clear()

    def taken_over(self, now: float) -> Optional[Takeover]:
        """The takeover holding the robot now (None when none, or once its run is over)."""
        return self.takeover if self.takeover is not None and self.in_run(now) else None

    def address(self, publisher: str) -> str:
        """The address ``publisher`` drives this run from ('' when unknown)."""
        return self._addresses.get(publisher, '')

    def competing(self, now: float) -> tuple[str, ...]:
        """The admitted publishers heard within compete_window, when there are two or more."""
        window = self.config.compete_window
        active = tuple(sorted(p for p, t in self._heard.items() if 0.0 <= now - t <= window))
        return active if len(active) >= 2 else ()

    def recently_ignored(self, now: float, within: float) -> tuple[str, ...]:
        return tuple(sorted(p for p, t in self._ignored_at.items() if 0.0 <= now - t <= within))
