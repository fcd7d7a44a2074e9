"""Processes of a ROS graph started from Python: roscore, roslaunch, each in its own process group.

Used by ``python -m diffbot demo`` and by the tests. No rospy: a master is found by its log line,
a launch ends by itself (a required node exits) or is stopped with SIGINT, like Ctrl-C, so that
roslaunch shuts its nodes down and rosbag closes its bag; SIGKILL follows after a grace period.
Commands may run inside a network namespace (``ip netns exec``).
"""
from __future__ import annotations

import contextlib
import os
import random
import signal
import socket
import subprocess
import time
from pathlib import Path
from typing import Optional, Sequence


#: Ports ``free_port`` draws from start here (up to the kernel's ephemeral range).
LOWEST_PORT = 10000
EPHEMERAL_RANGE = Path('/proc/sys/net/ipv4/ip_local_port_range')


def free_port(host: str = '127.0.0.1') -> int:
    """A TCP port nobody listens on right now, drawn at random below the kernel's ephemeral
    range: a port the kernel hands out itself (bind to port 0) is one it may give the next
    outgoing connection of any process before the caller's server binds it ("Address already
    in use"); a port below that range it never gives away. Port 0's choice where the range
    starts too low to draw from."""
    try:
        ephemeral = int(EPHEMERAL_RANGE.read_text().split()[0])
    except (OSError, ValueError, IndexError):
        ephemeral = 0
    draw = random.SystemRandom()
    for _ in range(100 if ephemeral > LOWEST_PORT + 1000 else 0):
        port = draw.randrange(LOWEST_PORT, ephemeral)
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            try:
                s.bind((host, port))
            except OSError:
                continue
            return port
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def _in_netns(cmd: Sequence[str], netns: Optional[str]) -> list:
    return (['ip', 'netns', 'exec', netns] if netns else []) + list(cmd)


class Process:
    """A command in its own process group, output to a log file; stop() ends the whole group."""

    def __init__(self, cmd: Sequence[str], env: dict, log: Path, netns: Optional[str] = None):
        self.cmd = _in_netns(cmd, netns)
        self.log_path = log
        log.parent.mkdir(parents=True, exist_ok=True)
        self._log = open(log, 'wb')
        self.proc = subprocess.Popen(self.cmd, env=env, stdout=self._log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=True)

    def output(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors='replace')

    def running(self) -> bool:
        return self.proc.poll() is None

    def wait(self, timeout: float) -> Optional[int]:
        """The exit code, or None if still running after timeout seconds."""
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def stop(self, grace: float = 10.0) -> None:
        """SIGINT to the group (roslaunch and roscore shut down their children on it; a rosbag
        recorder closes its bag), then SIGKILL to whatever of the group is left after ``grace``
        seconds. Waits for the whole group, not only its leader: ``rosbag record``'s wrapper exits
        at once while the recorder below it is still writing the bag's index."""
        if self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, signal.SIGINT)
        deadline = time.monotonic() + grace
        while _group_alive(self.proc.pid) and time.monotonic() < deadline:
            self.proc.poll()            # reap the leader so that only the rest of the group counts
            time.sleep(0.05)
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.proc.wait(5.0)
        self._log.close()


def _group_alive(pgid: int) -> bool:
    """Whether any process of the group is still there (zombies of others count until reaped)."""
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class Roscore(Process):
    """``roscore -p PORT`` with the given environment; ``wait_online`` polls its log."""

    def __init__(self, port: int, env: dict, log: Path, netns: Optional[str] = None):
        super().__init__(['roscore', '-p', str(port)], env, log, netns)
        self.port = port

    def wait_online(self, timeout: float = 20.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if 'started core service [/rosout]' in self.output():
                return
            if not self.running():
                break
            time.sleep(0.1)
        raise RuntimeError(f'roscore on port {self.port} did not come up:\n{self.output()[-2000:]}')


class RosLaunch(Process):
    """``roslaunch diffbot FILE arg:=value ...``."""

    def __init__(self, launch_file: str, args: dict, env: dict, log: Path,
                 netns: Optional[str] = None):
        self.launch_file = launch_file
        argv = [f'{k}:={_launch_value(v)}' for k, v in args.items()]
        super().__init__(['roslaunch', '--wait', 'diffbot', launch_file] + argv, env, log, netns)

    def died_nodes(self) -> list[str]:
        """Lines where roslaunch reports a node that died with a non-zero exit code."""
        return [line.strip() for line in self.output().splitlines()
                if 'process has died [pid' in line and 'exit code 0,' not in line]


def _launch_value(v) -> str:
    if isinstance(v, bool):
        return 'true' if v else 'false'
    return str(v)
