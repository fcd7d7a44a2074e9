#!/usr/bin/env python3
"""Re-record the bags of bags/ from a running ROS graph, with the real ``rosbag record``.

    source scripts/setup.sh && python scripts/record_bags.py [SCENARIO ...] [--out DIR]

For each scenario (default: every bag of bags/, RECORDED), on its own master:
  1. ``roscore -p PORT`` on a free port of 127.0.0.1;
  2. ``plant.launch sim:=true scenario:=NAME``: the simulated plant on /clock (use_sim_time),
     REAL_TIME_FACTOR simulated seconds per wall second (2 open loop, 1 closed loop); it holds
     its clock until a /cmd_vel publisher connects, so nothing is published before the graph is
     complete;
  3. ``rosbag record --lz4`` of exactly the plant's topics (PLANT_TOPICS, and /tf_static, where
     robot_state_publisher puts base_link -> imu_link from the URDF), started once the plant's
     publishers are registered, and waited on until it is connected to each of them;
  4. the command source: for an open-loop scenario the scenario's command script
     (nodes/command_script, which ends by itself at the scenario's duration); for a
     closed-loop one ``controller.launch`` with lqr on the EKF (``exit_when_done``: it ends once
     the trajectory is done);
  5. when the command source has ended: SIGINT to the recorder (it closes and indexes the bag),
     then the plant and the master.
Each bag is checked before it replaces the one in --out: every topic present, at most
MAX_BAG_BYTES, and a sound run: cmd_vel never silent for the plant's command timeout (so the
command guard never stopped the wheels), ground truth for an open-loop script's whole duration,
and a closed-loop run that reached its goal.

Needs the ROS environment (scripts/setup.sh). Logs go to a temporary folder, kept and named on
failure (or always with --keep-logs). Exit code 0 when every bag was recorded and passed.
"""
from __future__ import annotations

import argparse
import contextlib
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import xmlrpc.client
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'src'))

from diffbot.bag import read_bag  # noqa: E402
from diffbot.estimation.records import COMMAND, KINDS  # noqa: E402
from diffbot.config import from_mapping, load_yaml  # noqa: E402
from diffbot.ros.launcher import Process, Roscore, RosLaunch, free_port  # noqa: E402
from diffbot.safety import CommandGuardConfig  # noqa: E402
from diffbot.sim.scenario import Scenario, load_scenario  # noqa: E402

#: The bags of bags/: five open-loop scenarios and two closed-loop runs (lqr on the EKF).
RECORDED = ('out_and_back', 'slip', 'gyro_bias', 'imu_dropout', 'kidnap', 'paper', 'straight')
#: What the plant publishes (the bag contract of diffbot.bag.contract, plus the ground truth).
PLANT_TOPICS = ('/joint_states', '/imu/data', '/cmd_vel', '/ground_truth/odom')
STATIC_TOPICS = ('/tf_static',)
MAX_BAG_BYTES = 2_000_000
#: Simulated s per wall s, open loop and closed loop. The plant's command guard stops the wheels
#: after 0.5 s of simulated time without a command, which at a factor k is 0.5 / k s of wall time.
#: The command script is light: at 2x its commands were never more than 0.08 s apart on a loaded
#: 2-core machine. The controller side (two estimators, the trajectory, the LQR) is not: at 2x it
#: was once silent for 0.68 s of simulated time, so closed-loop runs go in real time.
REAL_TIME_FACTOR = {False: 2.0, True: 1.0}
STARTUP_TIMEOUT = 60.0         # wall s for the master, the launch files and the recorder to come up
STOP_GRACE = 15.0              # wall s for the recorder to close its bag after SIGINT
RECORDER = '/record'


class RecordingError(Exception):
    """A recording failed or its bag does not pass the checks. One sentence."""


@dataclass(frozen=True)
class Recording:
    """A recorded bag: its path, size (bytes), simulated duration (s) and message counts."""
    scenario: str
    bag: Path
    size: int
    duration: float
    counts: dict


# ----------------------------------------------------------------------------- the graph
def ros_env(port: int, ros_home: Path) -> dict:
    env = dict(os.environ)
    env.update(ROS_MASTER_URI=f'http://127.0.0.1:{port}', ROS_IP='127.0.0.1',
               ROS_HOME=str(ros_home), ROS_LOG_DIR=str(ros_home / 'log'), PYTHONUNBUFFERED='1')
    env.pop('ROS_HOSTNAME', None)
    return env


def check_ros_environment() -> None:
    if shutil.which('roslaunch') is None or shutil.which('rosbag') is None:
        raise RecordingError('roslaunch/rosbag not found: source scripts/setup.sh first')
    if subprocess.run(['rospack', 'find', 'diffbot'], capture_output=True).returncode != 0:
        raise RecordingError('the diffbot package is not on ROS_PACKAGE_PATH: source scripts/setup.sh first')


def node_executable(name: str) -> str:
    """The diffbot node NAME as roslaunch finds it (the devel space's relay, which runs the venv's
    Python); rosrun would also list the copies under the workspace's symlinked source."""
    import roslib.packages
    found = roslib.packages.find_node('diffbot', name)
    if not found:
        raise RecordingError(f'no diffbot node {name!r}: source scripts/setup.sh (it builds the workspace)')
    return found[0]


def stop_recorder(recorder: Process, grace: float) -> None:
    """SIGINT to the recorder's process group, as Ctrl-C in its terminal, then wait until the
    whole group is gone: the ``rosbag record`` wrapper exits at once, while the recorder it
    started is still compressing its last chunk and writing the index."""
    pgid = recorder.proc.pid
    with contextlib.suppress(ProcessLookupError):
        os.killpg(pgid, signal.SIGINT)
    deadline = time.monotonic() + grace
    while time.monotonic() < deadline:
        recorder.proc.poll()                       # reap the wrapper
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.05)
    raise RecordingError(f'rosbag record did not end within {grace:g} s of SIGINT')


def wait_for(condition, timeout: float, what: str, *watched: Process) -> None:
    """Poll condition() until true; RecordingError after timeout or when a watched process ends."""
    deadline = time.monotonic() + timeout
    while not condition():
        for p in watched:
            if not p.running():
                raise RecordingError(f'{" ".join(p.cmd[:4])} ended while waiting for {what}:\n'
                                     f'{p.output()[-3000:]}')
        if time.monotonic() > deadline:
            raise RecordingError(f'timed out after {timeout:.0f} s waiting for {what}')
        time.sleep(0.1)


class Graph:
    """Read-only questions to the master and the recorder, over XML-RPC (no rospy)."""

    def __init__(self, master_uri: str):
        import rosgraph
        self.master = rosgraph.Master('/record_bags', master_uri=master_uri)

    def published(self) -> set:
        """Topics with at least one registered publisher."""
        try:
            pubs, _, _ = self.master.getSystemState()
        except Exception:      # the master is still starting
            return set()
        return {topic for topic, nodes in pubs if nodes}

    def recorder_inbound(self) -> set:
        """Topics on which the recorder has a connection to a publisher."""
        try:
            uri = self.master.lookupNode(RECORDER)
            code, _, info = xmlrpc.client.ServerProxy(uri).getBusInfo('/record_bags')
        except Exception:      # not registered yet
            return set()
        return {row[4] for row in info if code == 1 and len(row) > 4 and row[2] == 'i'}


# ----------------------------------------------------------------------------- one recording
def plant_config() -> tuple[float, float]:
    """(command guard timeout, clock_start), s of simulated and ROS time, from config/ros.yaml."""
    plant = load_yaml(REPO / 'config' / 'ros.yaml').get('plant', {})
    guard = from_mapping(CommandGuardConfig, plant.get('command_guard', {}), 'plant.command_guard')
    return guard.command_timeout, float(plant.get('clock_start', 1.0))


def record(scenario: Scenario, bag: Path, work: Path, rtf: Optional[float] = None) -> Recording:
    """Record ``scenario`` into ``bag`` (written in ``work``, then moved); logs in ``work``.
    rtf: simulated s per wall s (default REAL_TIME_FACTOR for the scenario's kind)."""
    rtf = REAL_TIME_FACTOR[scenario.closed_loop] if rtf is None else rtf
    work.mkdir(parents=True, exist_ok=True)
    port = free_port()
    env = ros_env(port, work / 'ros_home')
    raw = work / f'{scenario.name}.bag'
    raw.unlink(missing_ok=True)
    topics = PLANT_TOPICS + STATIC_TOPICS
    plant_args = {'sim': True, 'scenario': scenario.name, 'real_time_factor': rtf,
                  'trajectory': scenario.trajectory or 'paper',
                  'initial_pose': 'trajectory' if scenario.closed_loop else 'scenario'}
    run_timeout = STARTUP_TIMEOUT + 3.0 * scenario.duration / rtf
    processes: list[Process] = []
    core = Roscore(port, env, work / 'roscore.log')
    try:
        core.wait_online()
        graph = Graph(env['ROS_MASTER_URI'])
        plant = RosLaunch('plant.launch', plant_args, env, work / 'plant.log')
        processes.append(plant)
        sensors = set(topics) - {'/cmd_vel'}
        wait_for(lambda: sensors <= graph.published(), STARTUP_TIMEOUT,
                 f'the plant to advertise {", ".join(sorted(sensors))}', plant)
        recorder = Process(['rosbag', 'record', '--lz4', '-O', str(raw), f'__name:={RECORDER.lstrip("/")}',
                            *topics], env, work / 'record.log')
        processes.append(recorder)
        wait_for(lambda: sensors <= graph.recorder_inbound(), STARTUP_TIMEOUT,
                 'rosbag record to connect to the plant', recorder, plant)
        if scenario.closed_loop:
            source = RosLaunch('controller.launch', {
                'sim': True, 'trajectory': scenario.trajectory, 'estimator': 'ekf', 'ekf': 'ekf',
                'controller': 'lqr', 'exit_when_done': True}, env, work / 'controller.log')
        else:
            source = Process([node_executable('command_script'), f'_scenario:={scenario.name}',
                              '_wait_for_subscribers:=2'], env, work / 'command_script.log')
        processes.append(source)
        code = source.wait(run_timeout)
        if code is None:
            raise RecordingError(f'{scenario.name}: the command source did not end within '
                                 f'{run_timeout:.0f} s (log: {source.log_path})')
        died = source.died_nodes() if isinstance(source, RosLaunch) else []
        if code != 0 or died:
            raise RecordingError(f'{scenario.name}: the command source failed (exit code {code}) '
                                 f'{"; ".join(died)}:\n{source.output()[-3000:]}')
        if scenario.closed_loop:
            ends = re.findall(r'controller done: (\w+)', source.output())
            if ends[-1:] != ['goal_reached']:
                raise RecordingError(f'{scenario.name}: the controller did not reach the goal '
                                     f'({ends[-1] if ends else "no end reported"}; log: {source.log_path})')
        stop_recorder(recorder, STOP_GRACE)
        if not raw.exists():
            raise RecordingError(f'{scenario.name}: rosbag record left no closed bag '
                                 f'({raw.name}.active: {raw.with_suffix(".bag.active").exists()}):\n'
                                 f'{recorder.output()[-2000:]}')
    finally:
        for p in reversed(processes):
            p.stop()
        core.stop()
    recording = check_bag(scenario, raw, topics)
    bag.parent.mkdir(parents=True, exist_ok=True)
    shutil.move(str(raw), bag)
    return Recording(recording.scenario, bag, recording.size, recording.duration, recording.counts)


def check_bag(scenario: Scenario, bag: Path, topics) -> Recording:
    """Every topic present, size within MAX_BAG_BYTES, and a sound run; RecordingError if not."""
    size = bag.stat().st_size
    if size > MAX_BAG_BYTES:
        raise RecordingError(f'{bag}: {size} bytes, more than {MAX_BAG_BYTES}')
    data = read_bag(bag)
    kinds = data.readings['kind']
    counts = {KINDS[k]: int(n) for k, n in zip(*np.unique(kinds, return_counts=True))}
    if len(data.truth):
        counts['truth'] = len(data.truth)
    cmd_times = data.bag_time[kinds == COMMAND].tolist()
    truth_times = data.truth[:, 0].tolist()
    missing = [t for t in topics if t not in data.available]
    if missing:
        raise RecordingError(f'{bag}: no messages on {", ".join(missing)} '
                             f'(it has {", ".join(sorted(data.available))})')
    limit, clock_start = plant_config()
    gaps = [b - a for a, b in zip(cmd_times, cmd_times[1:])]
    if len(cmd_times) < 2 or max(gaps) >= limit:
        raise RecordingError(f'{bag}: /cmd_vel was silent for {max(gaps, default=math.inf):.2f} s, '
                             f'at least the command timeout {limit:g} s: the plant stopped the wheels')
    duration = truth_times[-1] - truth_times[0] if truth_times else 0.0
    # open loop: the whole script (a closed-loop run ends at the goal, checked from its log)
    if not scenario.closed_loop and (not truth_times or truth_times[-1] - clock_start < scenario.duration):
        raise RecordingError(f'{bag}: ground truth covers {duration:.1f} s of a {scenario.duration:g} s '
                             f'scenario')
    return Recording(scenario.name, bag, size, duration, counts)


# ----------------------------------------------------------------------------- command line
def main(argv: Optional[list] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('scenarios', nargs='*', default=list(RECORDED),
                        help=f'config/scenarios names (default: {" ".join(RECORDED)})')
    parser.add_argument('--out', default=str(REPO / 'bags'), help='folder of the bags (default: bags/)')
    parser.add_argument('--real-time-factor', type=float, default=None,
                        help=f'simulated s per wall s (default {REAL_TIME_FACTOR[False]:g} open loop, '
                             f'{REAL_TIME_FACTOR[True]:g} closed loop)')
    parser.add_argument('--keep-logs', action='store_true', help='keep the logs of passed recordings')
    args = parser.parse_args(argv)
    if args.real_time_factor is not None and not (args.real_time_factor > 0.0
                                                  and math.isfinite(args.real_time_factor)):
        parser.error('--real-time-factor must be a positive number')
    try:
        check_ros_environment()
        scenarios = [load_scenario(name) for name in args.scenarios]
    except (RecordingError, ValueError) as exc:
        print(f'record_bags: error: {exc}', file=sys.stderr)
        return 2
    out = Path(args.out).resolve()
    logs = Path(tempfile.mkdtemp(prefix='diffbot-record-'))
    failed = []
    for scenario in scenarios:
        started = time.monotonic()
        try:
            r = record(scenario, out / f'{scenario.name}.bag', logs / scenario.name, args.real_time_factor)
        except RecordingError as exc:
            failed.append(scenario.name)
            print(f'record_bags: {scenario.name}: FAILED: {exc}', file=sys.stderr)
            continue
        counts = ', '.join(f'{k} {n}' for k, n in sorted(r.counts.items()))
        print(f'{r.bag}: {r.size / 1e6:.2f} MB, {r.duration:.1f} s simulated in '
              f'{time.monotonic() - started:.0f} s wall; {counts}', flush=True)
    if failed or args.keep_logs:
        print(f'record_bags: logs in {logs}', file=sys.stderr)
    else:
        shutil.rmtree(logs, ignore_errors=True)
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
