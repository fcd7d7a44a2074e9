"""A network link with a busy 2.4 GHz WiFi's delay, jitter, loss and bandwidth, between two
network namespaces, in user space (an instrument of the tests, no tests here).

``tc netem`` would do this in the kernel, but the kernels the tests run on here are built
without it (CONFIG_NET_SCH_NETEM is not set), so this program is the link instead: it makes two
TAP devices, the test moves one into each namespace, and it carries every Ethernet frame from
one to the other after the time the link would take:

- serialisation at ``rate`` bit/s, one frame after the other (a queue of at most ``limit``
  frames per direction; a full queue drops the frame);
- then a propagation delay of ``delay`` +- ``jitter`` s (uniform), and ``spike`` s more for a
  ``spike_fraction`` of the frames (a frame the access point had to send again and again);
- frames come out in the order they went in, as a WiFi link delivers them, so a delayed frame
  holds up those behind it;
- a ``loss`` fraction of the frames is lost (TCP sends them again).
Both directions are shaped alike and independently.

  python link_emulator.py STATS TAP_A TAP_B [--delay S] [--jitter S] [--loss F]
                          [--spike S] [--spike-fraction F] [--rate BIT/S] [--limit N] [--seed N]

It prints "ready" once both TAPs exist, and writes STATS (JSON) every STATS_PERIOD s and at the
end (SIGINT or SIGTERM): per direction ("a_to_b", "b_to_a") the frames and bytes in and out, the
frames lost and dropped by the full queue, with the wall time (time.time()) of the snapshot.
``wifi(stats, log)`` is this program as the ``link`` of rosgraph_helpers.netns_pair.
"""
from __future__ import annotations

import argparse
import contextlib
import fcntl
import json
import os
import random
import select
import signal
import struct
import sys
import time
from collections import deque
from dataclasses import asdict, dataclass
from pathlib import Path

from diffbot.ros.launcher import Process

PROGRAM = Path(__file__).resolve()
TUNSETIFF = 0x400454ca          # linux/if_tun.h
IFF_TAP = 0x0002
IFF_NO_PI = 0x1000
STATS_PERIOD = 1.0              # s between snapshots of the counters
PRIORITY = -5                   # niceness of the program: a link does not wait for a busy machine
FRAME_MAX = 65536               # bytes read at most per frame


@dataclass(frozen=True)
class LinkModel:
    """One direction of the link; see the module docstring. Times in s, rate in bit/s."""
    delay: float = 0.020
    jitter: float = 0.010
    loss: float = 0.01
    spike: float = 0.100
    spike_fraction: float = 0.05
    rate: float = 2e6
    limit: int = 1000


@dataclass
class Counts:
    frames_in: int = 0
    bytes_in: int = 0
    frames_out: int = 0
    bytes_out: int = 0
    lost: int = 0
    queue_full: int = 0


class Direction:
    """The frames of one direction in flight: ``offer`` takes a frame at ``now`` (monotonic s),
    ``due`` gives those whose time has come, in order."""

    def __init__(self, model: LinkModel, rng: random.Random):
        self.model = model
        self.rng = rng
        self.counts = Counts()
        self.queue: deque = deque()       # (delivery time, frame), delivery times increasing
        self._free_at = 0.0               # when the sender's end has sent what it holds
        self._last_delivery = 0.0

    def offer(self, now: float, frame: bytes) -> None:
        m, c = self.model, self.counts
        c.frames_in += 1
        c.bytes_in += len(frame)
        if len(self.queue) >= m.limit:
            c.queue_full += 1
            return
        sent = max(now, self._free_at) + 8.0 * len(frame) / m.rate
        self._free_at = sent
        if self.rng.random() < m.loss:
            c.lost += 1
            return
        delay = m.delay + self.rng.uniform(-m.jitter, m.jitter)
        if self.rng.random() < m.spike_fraction:
            delay += m.spike
        self._last_delivery = max(sent + delay, self._last_delivery)
        self.queue.append((self._last_delivery, frame))

    def next_due(self) -> float:
        return self.queue[0][0] if self.queue else float('inf')

    def due(self, now: float) -> list[bytes]:
        out = []
        while self.queue and self.queue[0][0] <= now:
            frame = self.queue.popleft()[1]
            self.counts.frames_out += 1
            self.counts.bytes_out += len(frame)
            out.append(frame)
        return out


def open_tap(name: str) -> int:
    """A TAP device named ``name`` (it lives as long as the descriptor), non-blocking."""
    fd = os.open('/dev/net/tun', os.O_RDWR | os.O_NONBLOCK)
    fcntl.ioctl(fd, TUNSETIFF, struct.pack('16sH', name.encode(), IFF_TAP | IFF_NO_PI))
    return fd


def write_stats(path: Path, directions: dict) -> None:
    tmp = path.with_suffix('.tmp')
    tmp.write_text(json.dumps({'wall': time.time(), **{k: asdict(d.counts) for k, d in directions.items()}}))
    tmp.replace(path)


def run(stats: Path, tap_a: str, tap_b: str, model: LinkModel, seed: int) -> None:
    fds = {'a': open_tap(tap_a), 'b': open_tap(tap_b)}
    rng = random.Random(seed)
    directions = {'a_to_b': Direction(model, rng), 'b_to_a': Direction(model, rng)}
    route = {fds['a']: (directions['a_to_b'], fds['b']), fds['b']: (directions['b_to_a'], fds['a'])}
    stopping = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stopping.append(True))
    print('ready', flush=True)
    next_stats = time.monotonic()
    while not stopping:
        now = time.monotonic()
        wake = min(min(d.next_due() for d in directions.values()), next_stats)
        try:
            readable, _, _ = select.select(list(route), [], [], max(0.0, wake - now))
        except InterruptedError:
            continue
        now = time.monotonic()
        for fd in readable:
            direction = route[fd][0]
            while True:
                try:
                    frame = os.read(fd, FRAME_MAX)
                except BlockingIOError:
                    break
                direction.offer(now, frame)
        now = time.monotonic()
        for direction, out in route.values():
            for frame in direction.due(now):
                try:
                    os.write(out, frame)
                except OSError:            # the device is down (a namespace being deleted)
                    pass
        if now >= next_stats:
            next_stats = now + STATS_PERIOD
            write_stats(stats, directions)
    write_stats(stats, directions)


def wifi(stats: Path, log: Path, model: LinkModel = LinkModel(), seed: int = 1):
    """A ``link`` for rosgraph_helpers.netns_pair: this program between two TAPs of the given
    names, until the link's context ends."""
    @contextlib.contextmanager
    def link(dev_a: str, dev_b: str):
        flags = [f'--{name.replace("_", "-")}={value}' for name, value in asdict(model).items()]
        emulator = Process([sys.executable, str(PROGRAM), str(stats), dev_a, dev_b, *flags,
                            f'--seed={seed}'], dict(os.environ), log)
        os.setpriority(os.PRIO_PROCESS, emulator.proc.pid, PRIORITY)    # the link is not this machine's
        try:
            deadline = time.monotonic() + 10.0
            while 'ready' not in emulator.output():
                if time.monotonic() > deadline or not emulator.running():
                    raise RuntimeError(f'the link emulator did not start:\n{emulator.output()}')
                time.sleep(0.05)
            yield
        finally:
            emulator.stop()
    return link


def read_stats(path: Path) -> dict:
    """The newest snapshot STATS holds."""
    return json.loads(path.read_text())


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('stats', type=Path)
    parser.add_argument('tap_a')
    parser.add_argument('tap_b')
    defaults = LinkModel()
    for name in ('delay', 'jitter', 'loss', 'spike', 'spike_fraction', 'rate'):
        parser.add_argument('--' + name.replace('_', '-'), type=float, default=getattr(defaults, name))
    parser.add_argument('--limit', type=int, default=defaults.limit)
    parser.add_argument('--seed', type=int, default=1)
    args = parser.parse_args(argv)
    model = LinkModel(args.delay, args.jitter, args.loss, args.spike, args.spike_fraction, args.rate, args.limit)
    run(args.stats, args.tap_a, args.tap_b, model, args.seed)


if __name__ == '__main__':
    main(sys.argv[1:])
