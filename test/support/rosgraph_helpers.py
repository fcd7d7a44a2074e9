"""pytest helpers for tests that run a real ROS graph: roscore, roslaunch, netns, Xvfb.

Everything started here runs in its own process group and is stopped (SIGINT, then SIGKILL) when
its context ends, also when the test fails. The test process itself never imports rospy: each
test gets its own master on a free port, and the graph's results come back through a bag that
``rosbag record`` wrote (read with diffbot.bagio, no ROS needed).

- ``ros_environment()``: the environment of ``scripts/setup.sh`` (sourced catkin workspace, venv
  first on PATH), computed once per session.
- ``free_port()``, ``Roscore``, ``RosLaunch``: a master and launch files, on this host or inside
  a network namespace.
- ``netns_pair()``: two network namespaces joined by a veth pair (addresses only inside them),
  deleted on exit together with every process left in them; ``two_hosts()`` adds the master in
  the laptop's and the environments of both sides.
- ``faketime()``: an environment whose processes see the wall clock shifted (libfaketime).
- ``Xvfb``: a virtual display on a free number.
- ``replay``, ``assert_online_equals_replay``: a bag through ``python -m diffbot replay``, and
  the estimates a node published held to its.
- ``scrub_drift``: the position error dead reckoning builds up on a path from tyre scrub.
"""
from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Optional

import numpy as np

from diffbot.ros.launcher import Process, Roscore, RosLaunch, free_port

REPO = Path(__file__).resolve().parents[2]

_ENV_CACHE: dict = {}


def ros_environment() -> dict:
    """os.environ after ``source scripts/setup.sh`` (which builds the workspace if needed)."""
    if not _ENV_CACHE:
        proc = subprocess.run(['bash', '-c', 'source scripts/setup.sh >&2 && env -0'], cwd=REPO,
                              capture_output=True, timeout=600)
        if proc.returncode != 0:
            raise RuntimeError('scripts/setup.sh failed:\n' + proc.stderr.decode(errors='replace')[-3000:])
        for item in proc.stdout.split(b'\0'):
            key, sep, value = item.decode(errors='replace').partition('=')
            if sep:
                _ENV_CACHE[key] = value
    return dict(_ENV_CACHE)


def graph_environment(port: int, ip: str, ros_home: Path, master_ip: Optional[str] = None) -> dict:
    """The ROS environment for a graph whose master listens on master_ip:port; this side's
    nodes advertise ``ip`` (ROS_IP). Logs go under ros_home."""
    env = ros_environment()
    ros_home.mkdir(parents=True, exist_ok=True)
    env.update(ROS_MASTER_URI=f'http://{master_ip or ip}:{port}', ROS_IP=ip,
               ROS_HOME=str(ros_home), ROS_LOG_DIR=str(ros_home / 'log'),
               PYTHONUNBUFFERED='1')
    env.pop('ROS_HOSTNAME', None)
    return env


@contextlib.contextmanager
def ros_graph(tmp: Path, port: Optional[int] = None) -> Iterator[dict]:
    """A roscore on a free port of 127.0.0.1; yields the environment for nodes of that graph."""
    port = port or free_port()
    env = graph_environment(port, '127.0.0.1', tmp / 'ros_home')
    core = Roscore(port, env, tmp / 'roscore.log')
    try:
        core.wait_online()
        yield env
    finally:
        core.stop()


def launch_and_wait(launch_file: str, args: dict, env: dict, log: Path, timeout: float,
                    netns: Optional[str] = None) -> RosLaunch:
    """Run a launch file until it ends by itself (exit_when_done) or timeout; always stopped.

    Raises AssertionError with the launch output when it did not end in time or a node died.
    """
    launch = RosLaunch(launch_file, args, env, log, netns)
    try:
        return wait_ended(launch, timeout)
    finally:
        launch.stop()


def wait_ended(launch: RosLaunch, timeout: float) -> RosLaunch:
    """Wait for a running launch to end by itself; AssertionError with its output when it did
    not end within ``timeout`` s or a node died."""
    name = launch.launch_file
    if launch.wait(timeout) is None:
        raise AssertionError(f'{name} did not finish within {timeout:.0f} s:\n'
                             f'{launch.output()[-4000:]}')
    died = launch.died_nodes()
    if died:
        raise AssertionError(f'{name}: ' + '\n'.join(died) + '\n' + launch.output()[-4000:])
    return launch


# ------------------------------------------------------------------------------- netns
def _ip(*args: str) -> None:
    subprocess.run(['ip', *args], check=True, capture_output=True, timeout=10)


def kill_in_netns(name: str) -> None:
    """SIGKILL every process left in network namespace ``name`` (ones the test started there)."""
    pids = subprocess.run(['ip', 'netns', 'pids', name], capture_output=True, text=True).stdout.split()
    for pid in pids:
        with contextlib.suppress(ProcessLookupError, ValueError):
            os.kill(int(pid), signal.SIGKILL)


def _delete_netns(name: str) -> None:
    kill_in_netns(name)
    subprocess.run(['ip', 'netns', 'delete', name], capture_output=True)


@contextlib.contextmanager
def veth(dev_a: str, dev_b: str) -> Iterator[None]:
    """A veth pair: a perfect link (the default ``link`` of ``netns_pair``)."""
    _ip('link', 'add', dev_a, 'type', 'veth', 'peer', 'name', dev_b)
    try:
        yield
    finally:
        subprocess.run(['ip', 'link', 'delete', dev_a], capture_output=True)   # if not moved yet


@contextlib.contextmanager
def netns_pair(subnet: str = '10.231.7', link=veth) -> Iterator[tuple[tuple[str, str], tuple[str, str]]]:
    """Two network namespaces (the robot and the laptop) joined by a link.

    link(dev_a, dev_b): a context manager that makes the two ends of the link as network
    devices of these names (in this namespace; they are moved into the new ones) and ends the
    link on exit: a veth pair by default, or link_emulator.wifi's emulated WiFi.
    Yields ((name_a, ip_a), (name_b, ip_b)) with addresses subnet.1/24 and subnet.2/24 that exist
    only inside the namespaces. Both namespaces (and every process still in them) are removed
    on exit, also on failure.
    """
    tag = f'{os.getpid() % 100000}'
    a, b = f'dbt{tag}a', f'dbt{tag}b'
    dev_a, dev_b = f'dbv{tag}a', f'dbv{tag}b'
    try:
        _ip('netns', 'add', a)
        _ip('netns', 'add', b)
        with link(dev_a, dev_b):
            _ip('link', 'set', dev_a, 'netns', a)
            _ip('link', 'set', dev_b, 'netns', b)
            for ns, dev, ip in ((a, dev_a, f'{subnet}.1'), (b, dev_b, f'{subnet}.2')):
                _ip('-n', ns, 'addr', 'add', f'{ip}/24', 'dev', dev)
                _ip('-n', ns, 'link', 'set', dev, 'up')
                _ip('-n', ns, 'link', 'set', 'lo', 'up')
            yield (a, f'{subnet}.1'), (b, f'{subnet}.2')
    finally:
        for ns in (a, b):
            _delete_netns(ns)


@dataclass(frozen=True)
class TwoHosts:
    """The robot's and the laptop's namespaces of ``two_hosts``: name, address and the ROS
    environment of each (ROS_IP its own address, ROS_MASTER_URI the laptop's master)."""
    robot_ns: str
    robot_ip: str
    robot_env: dict
    laptop_ns: str
    laptop_ip: str
    laptop_env: dict


@contextlib.contextmanager
def two_hosts(tmp: Path, subnet: str, port: int = 11311, link=veth) -> Iterator[TwoHosts]:
    """``netns_pair(subnet, link)`` with a roscore on ``port`` in the laptop's namespace (inside
    fresh namespaces every port is free); logs under ``tmp``. Everything is stopped and removed
    on exit."""
    with netns_pair(subnet, link) as ((robot_ns, robot_ip), (laptop_ns, laptop_ip)):
        laptop_env = graph_environment(port, laptop_ip, tmp / 'laptop')
        robot_env = graph_environment(port, robot_ip, tmp / 'robot', master_ip=laptop_ip)
        core = Roscore(port, laptop_env, tmp / 'roscore.log', netns=laptop_ns)
        try:
            core.wait_online()
            yield TwoHosts(robot_ns, robot_ip, robot_env, laptop_ns, laptop_ip, laptop_env)
        finally:
            core.stop()


def own_cpu(process: Process, niceness: int = -5) -> Process:
    """Run ``process`` (and what it starts from now on: roslaunch's nodes) ahead of this machine's
    other work: the robot's side of a wall-clock test stands for a machine of its own, whose
    simulated plant must keep real time (one that falls behind stalls the simulated robot while
    the controller's reference goes on) however busy the shared machine is."""
    os.setpriority(os.PRIO_PROCESS, process.proc.pid, niceness)
    return process


# ------------------------------------------------------------------------------- clocks
FAKETIME_LIBS = sorted(Path('/usr/lib').glob('*/faketime/libfaketime.so.1'))


def faketime(env: dict, offset: float) -> dict:
    """``env`` for processes whose clock is ``offset`` s ahead of the true one (negative:
    behind): Debian's libfaketime preloaded with FAKETIME="+offset" and NO_FAKE_STAT (the
    settings measured to work with rospy and roslaunch; the monotonic clock stays faked too, as
    Python's time.sleep needs).

    The faked monotonic clock reads like the wall clock, and Python's timed waits
    (Event.wait(t), Thread.join(t), Lock.acquire(timeout=t)) take their deadline from it but
    wait on the true one (sem_clockwait, which the library does not intercept): they wait until
    woken. Nodes run, but rospy's shutdown joins its threads that way and never ends; stop such
    a launch with a short grace and ``kill_in_netns`` what is left."""
    if not FAKETIME_LIBS:
        raise RuntimeError('libfaketime.so.1 not found: install Debian\'s faketime package '
                           '(scripts/setup.sh does)')
    return {**env, 'LD_PRELOAD': str(FAKETIME_LIBS[0]), 'FAKETIME': f'{offset:+g}', 'NO_FAKE_STAT': '1'}


# ------------------------------------------------------------------------------- Xvfb
@contextlib.contextmanager
def xvfb(tmp: Path, size: str = '1280x800x24') -> Iterator[str]:
    """An Xvfb server on a free display number; yields the DISPLAY value."""
    for n in range(90, 190):
        if not (Path(f'/tmp/.X{n}-lock').exists() or Path(f'/tmp/.X11-unix/X{n}').exists()):
            break
    else:
        raise RuntimeError('no free X display number in 90-189')
    server = Process(['Xvfb', f':{n}', '-screen', '0', size, '-nolisten', 'tcp'], dict(os.environ),
                     tmp / 'xvfb.log')
    try:
        deadline = time.monotonic() + 10.0
        while not Path(f'/tmp/.X11-unix/X{n}').exists():
            if time.monotonic() > deadline or not server.running():
                raise RuntimeError(f'Xvfb :{n} did not start:\n{server.output()}')
            time.sleep(0.05)
        yield f':{n}'
    finally:
        server.stop()


# ------------------------------------------------------------------------------- online and offline
@dataclass(frozen=True)
class Replayed:
    """``python -m diffbot replay``'s estimates of one estimator: (k, 3) t, x, y; what it rejected."""
    estimates: np.ndarray
    rejected: dict


def replay(bag: Path, out: Path, estimator: str) -> Replayed:
    """``python -m diffbot replay BAG --estimator ESTIMATOR --out OUT``, as a user runs it."""
    proc = subprocess.run([sys.executable, '-m', 'diffbot', 'replay', str(bag), '--estimator', estimator,
                           '--out', str(out), '--no-progress'], cwd=REPO, capture_output=True,
                          text=True, timeout=120, env={**ros_environment(), 'PYTHONPATH': str(REPO / 'src')})
    assert proc.returncode == 0, proc.stderr
    rejected = json.loads((out / 'metrics.json').read_text())[estimator]['rejected']
    with open(out / 'estimates.csv') as f:
        rows = [r for r in csv.DictReader(f) if r['estimator'] == estimator]
    return Replayed(np.array([[float(r['t']), float(r['x']), float(r['y'])] for r in rows]), rejected)


def node_summary(log, estimator: str) -> str:
    """What an estimator node said it accepted and rejected at shutdown (its ordering's drops
    as 'order/out_of_order', and the stamp of the first), from a launch's log (a path or its
    text)."""
    text = log.read_text(errors='replace') if isinstance(log, Path) else log
    said = [line.split(']: ', 1)[-1] for line in text.splitlines() if f'{estimator}: accepted' in line]
    return said[-1] if said else f'no summary of the {estimator} node in the log'


def first_dropped(summary: str) -> float:
    """The stamp (s) of the first reading a node's summary says it dropped out of order; inf
    when it dropped none."""
    match = re.search(r'first reading dropped out of order stamped ([0-9.]+) s', summary)
    return float(match.group(1)) if match else math.inf


def assert_online_equals_replay(online: np.ndarray, replayed: Replayed, node_said: str,
                                tolerance: float = 1e-3) -> None:
    """Every estimate a node published (online: (k, >= 3) t, x, y, ...) has an estimate of the
    replay at its stamp, and they agree within ``tolerance`` m up to the first reading the node
    dropped out of order (``node_said``: its summary; the replay feeds every reading, so after
    that the node's estimates differ, each still having an offline twin). The replay must have
    dropped nothing itself."""
    assert 'order/out_of_order' not in replayed.rejected, (
        f'the replay dropped readings that came in the bag after newer ones of another topic '
        f'(the recorder fell behind by more than the replay waits): {replayed.rejected}; online: {node_said}')
    offline = replayed.estimates
    assert len(online) > 100
    dropped_from = first_dropped(node_said)
    gaps, unmatched = [], []
    for t, x, y in online[:, :3]:
        same = np.flatnonzero(np.abs(offline[:, 0] - t) < 1e-6)
        if not same.size:
            unmatched.append(t)
        elif t < dropped_from:
            gaps.append(np.min(np.hypot(offline[same, 1] - x, offline[same, 2] - y)))
    assert not unmatched and max(gaps, default=0.0) < tolerance, (
        f'{len(unmatched)} of {len(online)} online estimates have no offline estimate at their '
        f'stamp (first at {unmatched[:1]} s); largest distance between matched ones '
        f'{1000 * max(gaps, default=float("nan")):.3f} mm (compared up to {dropped_from} s); '
        f'offline rejected {replayed.rejected or "nothing"}; online: {node_said}')


# ------------------------------------------------------------------------------- physics bounds
def track_factor(scenario: str = 'paper') -> float:
    """The simulated tyres' effective over geometric track width (traction.effective_track_factor)."""
    from diffbot.sim.scenario import load_scenario
    return load_scenario(scenario).sim.traction.effective_track_factor


def scrub_drift(trajectory, factor: float, step: float = 0.01) -> np.ndarray:
    """Position error (m) along ``trajectory``, every ``step`` m, of a robot whose heading
    estimate over-counts every turn by 1 - 1/factor (tyre scrub: the robot turns as if its track
    were ``factor`` times wider than the encoders assume): at arc length s, the integral up to s
    of the heading error reached so far (each metre driven that many rad off)."""
    samples = trajectory.sampled(step)
    turned = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(np.unwrap(samples.theta))))])
    heading_error = (1.0 - 1.0 / factor) * turned
    return np.concatenate([[0.0], np.cumsum(heading_error[:-1] * np.diff(samples.s))])
