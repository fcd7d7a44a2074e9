"""The ROS graph's part of ``python -m diffbot bench`` (issue 9): what each node costs while the
simulated robot drives (section 'ROS nodes'), and how long a reading takes to become an estimate
and an estimate a command (section 'Latency').

No rospy here: the graph runs as processes (a roscore on a free port, roslaunch), is watched
through /proc and the nodes' XML-RPC interfaces, and the latencies come back in a file that the
probe node (diffbot.ros.latency_probe) writes. Everything is stopped when the measurement ends,
also when it fails; the logs of a failed run are kept and named.

The graph: the nodes of ``sim.launch``, started as plant.launch (the simulated plant) and
controller.launch (both estimators, the trajectory, lqr on the EKF; no rviz), on the wall clock
at real time, as on the robot: the plant's stamps are the wall clock at its start plus the
simulated time, paced at 1x (use_sim_time false). The rates are the paper's and the
configuration's: IMU 250 Hz and encoders 100 Hz (config/sim.yaml), estimates published at 50 Hz
of message time (config/ros.yaml ``estimator.publish_rate``), control at 20 Hz
(config/control.yaml); the publishers' own message counts (XML-RPC getBusStats) over the window
give the rates the graph really ran at. The path is a figure eight
(config/trajectories/figure8.yaml) scaled up until one lap outlasts both windows: the paper's
path takes 14 s. One run serves both sections: its start-up is most of the time.

Why not simulated time: under use_sim_time every node's timers advance in the plant's 10 ms
/clock steps, and the controller's step fires in the same plant step as the sensor readings it
cannot have used yet, so its phase to the estimates is the simulation's, not the robot's; and
stamps in simulated time cannot be compared with receipt times without converting through
/clock. On the wall clock, stamps and receipts are one clock of one machine. (What /clock costs
each node: docs/performance.md.)

ROS nodes. Once the controller drives (its saved ``~progress`` is past the start) and SETTLE s
more, each node's CPU time (utime + stime of /proc/PID/stat, all its threads) and resident
memory (VmRSS of /proc/PID/status) are sampled every ``INTERVAL`` s for the window; the share of
one core is CPU seconds per wall second. (The CPU time is the one /proc/PID/stat counts in
10 ms ticks, read in ns: ``cpu_seconds``.) No probe is connected meanwhile.

Latency. Then the probe subscribes to the sensors, both estimates, /cmd_vel and
/robot_controller/cmd_vel_stamped and notes when each message arrives. An estimate's stamp is the
stamp of the newest reading it fused (diffbot.ros.estimator_node feeds the readings in stamp
order and the estimate each yields carries its stamp), so each estimate belongs to the sensor
message of that stamp; each command belongs to the estimate whose stamp its cmd_vel_stamped
copy carries, and to its /cmd_vel twin (the same twist, published just before). What is
measured is the receipt at the probe, one loopback hop after publication, like any subscriber's.
"""
from __future__ import annotations

import contextlib
import functools
import math
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
import xmlrpc.client
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np
import yaml

from diffbot.bench.figures import Figure, Ratio
from diffbot.ros.launcher import Process, Roscore, RosLaunch, free_port
from diffbot.trajectory import TRAJECTORY_DIR, load_trajectory

REPO = Path(__file__).resolve().parents[3]
CALLER = '/diffbot_bench'
INTERVAL = 1.0                 # s of wall time between samples of /proc
SETTLE = 1.0                   # s after the controller starts driving before anything counts
START_TIMEOUT = 120.0          # s for a graph to start driving (LQR gain tables, a loaded machine)
MATCH_TOLERANCE = 1000         # ns; stamps pass through float seconds and back (rounding)
TWIN_WINDOW = 50_000_000       # ns; a /cmd_vel this close to a stamped command, same twist: its twin

#: The measured nodes: label, ROS name. The first four are the controller side (rviz is not run).
NODES = (('dead reckoning estimator', '/robot_state_estimate/dead_reckoning'),
         ('EKF estimator', '/robot_state_estimate/ekf'),
         ('trajectory', '/trajectory'),
         ('controller lqr_DR (lqr)', '/robot_controller/lqr_DR'),
         ('simulated plant', '/plant'))
CONTROLLER_SIDE = tuple(name for _, name in NODES[:4])
EKF_NODE = '/robot_state_estimate/ekf'
#: Rates checked: publisher node, topic, the paper's rate (Hz). (/robot_pose_estimated has no
#: subscriber while the controller drives on the EKF and rviz is off: rospy sends nothing.)
RATES = (('/plant', '/imu/data', 250.0), ('/plant', '/joint_states', 100.0),
         (EKF_NODE, '/robot_pose_ekf', 50.0), ('/robot_controller/lqr_DR', '/cmd_vel', 20.0))
EKF_TARGET = 5.0               # % of one core, the EKF node
CONTROLLER_SIDE_TARGET = 15.0  # % of one core, all controller-side nodes together
STAMPED_TOPIC = '/robot_controller/cmd_vel_stamped'


# --------------------------------------------------------------------------- the graph
@functools.lru_cache(maxsize=1)
def _ros_environment() -> tuple:
    env = dict(os.environ)
    if shutil.which('roslaunch', path=env.get('PATH')) and subprocess.run(
            ['rospack', 'find', 'diffbot'], env=env, capture_output=True).returncode == 0:
        return tuple(env.items())
    setup = REPO / 'scripts' / 'setup.sh'
    if not setup.exists():
        raise RuntimeError('ROS is not set up: source scripts/setup.sh first')
    proc = subprocess.run(['bash', '-c', f'source {shlex.quote(str(setup))} >&2 && env -0'], cwd=REPO,
                          capture_output=True, timeout=900)
    if proc.returncode != 0:
        raise RuntimeError('scripts/setup.sh failed:\n' + proc.stderr.decode(errors='replace')[-3000:])
    items = (item.decode(errors='replace').partition('=') for item in proc.stdout.split(b'\0'))
    return tuple((key, value) for key, sep, value in items if sep)


def ros_environment() -> dict:
    """This environment if ROS and the diffbot package are found in it, else the one
    ``scripts/setup.sh`` makes (it builds the catkin workspace if needed); found once."""
    return dict(_ros_environment())


def bench_trajectory(folder: Path, drive_time: float) -> Path:
    """A figure eight scaled by the smallest whole factor whose lap takes at least
    ``drive_time`` s, written into ``folder``."""
    base = yaml.safe_load((TRAJECTORY_DIR / 'figure8.yaml').read_text())
    for scale in range(1, 100):
        path = folder / f'bench_figure8_x{scale}.yaml'
        config = dict(base, waypoints=[[scale * x, scale * y] for x, y in base['waypoints']],
                      description=f'config/trajectories/figure8.yaml scaled {scale}x (the bench)')
        path.write_text(yaml.safe_dump(config))
        if load_trajectory(path).duration >= drive_time:
            return path
    raise ValueError(f'no figure eight lasts {drive_time:g} s')


class Graph:
    """A roscore on a free port of 127.0.0.1 and the processes started against it."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.port = free_port()
        self.env = ros_environment()
        self.env.update(ROS_MASTER_URI=f'http://127.0.0.1:{self.port}', ROS_IP='127.0.0.1',
                        ROS_HOME=str(folder / 'ros'), ROS_LOG_DIR=str(folder / 'ros' / 'log'),
                        PYTHONUNBUFFERED='1')
        self.env.pop('ROS_HOSTNAME', None)
        self.master = xmlrpc.client.ServerProxy(self.env['ROS_MASTER_URI'])
        self.processes: list[Process] = []
        self.core = Roscore(self.port, self.env, folder / 'roscore.log')

    def launch(self, launch_file: str, args: dict, log: str) -> RosLaunch:
        launch = RosLaunch(launch_file, args, self.env, self.folder / log)
        self.processes.append(launch)
        return launch

    def start(self, cmd: list, log: str) -> Process:
        process = Process(cmd, self.env, self.folder / log)
        self.processes.append(process)
        return process

    def check_alive(self) -> None:
        """RuntimeError naming the log if a launch ended or one of its nodes died."""
        for p in self.processes:
            if not isinstance(p, RosLaunch):
                continue
            died = p.died_nodes()
            if died or not p.running():
                raise RuntimeError(f'{" ".join(p.cmd[:4])} ended or a node died '
                                   f'(log {p.log_path}):\n' + '\n'.join(died) + '\n' + p.output()[-3000:])

    def param(self, name: str):
        code, _, value = self.master.getParam(CALLER, name)
        return value if code == 1 else None

    def node_api(self, node: str) -> xmlrpc.client.ServerProxy:
        code, message, uri = self.master.lookupNode(CALLER, node)
        if code != 1:
            raise RuntimeError(f'{node}: {message}')
        return xmlrpc.client.ServerProxy(uri)

    def pid(self, node: str) -> int:
        code, message, pid = self.node_api(node).getPid(CALLER)
        if code != 1:
            raise RuntimeError(f'{node}: {message}')
        return int(pid)

    def wait_driving(self, timeout: float = START_TIMEOUT) -> None:
        """Until the controller's saved progress (``~progress``, saved twice a second) is past
        the start of the path."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.check_alive()
            progress = self.param('/robot_controller/lqr_DR/progress')
            if isinstance(progress, dict) and progress.get('s', 0.0) > 0.0:
                return
            time.sleep(0.2)
        raise RuntimeError(f'the controller did not start driving within {timeout:g} s '
                           f'(logs in {self.folder})')

    def run_over(self) -> str:
        """The controller's end reason if the run ended meanwhile, else ''."""
        progress = self.param('/robot_controller/lqr_DR/progress')
        return progress.get('done', '') if isinstance(progress, dict) else ''

    def stop(self) -> None:
        for p in reversed(self.processes):
            p.stop()
        self.core.stop()


@contextlib.contextmanager
def graph(prefix: str) -> Iterator[Graph]:
    """A Graph in a fresh folder under the temp folder; the folder is removed after a
    measurement that succeeded, kept (for its logs) after one that failed."""
    folder = Path(tempfile.mkdtemp(prefix=f'diffbot_bench_{prefix}_'))
    g = Graph(folder)
    try:
        g.core.wait_online()
        yield g
    except BaseException:
        g.stop()
        print(f'diffbot bench: the {prefix} graph failed; its logs are in {folder}', file=sys.stderr)
        raise
    g.stop()
    shutil.rmtree(folder, ignore_errors=True)


# --------------------------------------------------------------------------- /proc
def cpu_seconds(pid: int) -> float:
    """CPU time of the process, all its threads (those ended included), s: utime + stime of
    /proc/PID/stat, which counts it in 10 ms clock ticks (a node using 1 % gets one a second),
    read instead in ns from the process's CPU-time clock (clock_getcpuclockid(3): the clock id
    of process PID is ~PID << 3 | CPUCLOCK_SCHED, 2)."""
    return time.clock_gettime_ns(~pid << 3 | 2) * 1e-9


def rss_bytes(pid: int) -> int:
    """VmRSS of the process, bytes."""
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) * 1024
    raise RuntimeError(f'/proc/{pid}/status has no VmRSS')


def messages_sent(api: xmlrpc.client.ServerProxy, topic: str) -> dict:
    """Messages the node's publisher of ``topic`` has sent, per connection id (getBusStats)."""
    code, message, (publications, _, _) = api.getBusStats(CALLER)
    if code != 1:
        raise RuntimeError(message)
    for name, _, connections in publications:
        if name == topic:
            return {c[0]: c[2] for c in connections}
    return {}


@dataclass
class NodeUsage:
    """One node over the window: cpu, % of one core per interval; rss, MB at each sample;
    mean, % of one core over the whole window."""
    name: str
    cpu: list
    rss: list
    mean: float


def sample_nodes(g: Graph, duration: float, interval: float = INTERVAL):
    """Usage of each node of NODES and the rates of RATES over ``duration`` s of wall time,
    sampled every ``interval`` s."""
    pids = {name: g.pid(name) for _, name in NODES}
    apis = {node: g.node_api(node) for node, _, _ in RATES}
    sent0 = {(node, topic): messages_sent(apis[node], topic) for node, topic, _ in RATES}
    usage = {name: NodeUsage(name, [], [], math.nan) for name in pids}
    wall0 = previous_wall = time.monotonic()
    cpu0 = {name: cpu_seconds(pid) for name, pid in pids.items()}
    previous = dict(cpu0)
    while previous_wall - wall0 < duration - 1e-6:
        time.sleep(max(0.0, previous_wall + interval - time.monotonic()))
        wall = time.monotonic()
        for name, pid in pids.items():
            cpu = cpu_seconds(pid)
            usage[name].cpu.append(100.0 * (cpu - previous[name]) / (wall - previous_wall))
            usage[name].rss.append(rss_bytes(pid) / 1e6)
            previous[name] = cpu
        previous_wall = wall
    elapsed = previous_wall - wall0
    for name in pids:
        usage[name].mean = 100.0 * (previous[name] - cpu0[name]) / elapsed
    rates = {}
    for node, topic, _ in RATES:
        after = messages_sent(apis[node], topic)
        counts = [n - sent0[node, topic].get(c, 0) for c, n in after.items()]
        rates[node, topic] = max(counts, default=0) / elapsed
    g.check_alive()
    return usage, rates, elapsed


def _node_figures(usage: dict, rates: dict, elapsed: float) -> tuple[list, list]:
    note = f'{elapsed:.0f} s, samples every {INTERVAL:g} s'
    figures = []
    for label, name in NODES:
        u = usage[name]
        figures.append(Figure('ROS nodes', f'{label}: CPU', '% of one core', u.cpu,
                              note=f'{name}; mean over the window {u.mean:.2f} %; {note}'))
        figures.append(Figure('ROS nodes', f'{label}: RSS', 'MB', u.rss, note=name))
    side = [usage[name] for name in CONTROLLER_SIDE]
    side_mean = sum(u.mean for u in side)
    figures.append(Figure('ROS nodes', 'controller side together: CPU', '% of one core',
                          [sum(v) for v in zip(*(u.cpu for u in side))],
                          note=f'both estimators, trajectory, lqr_DR (no rviz); mean over the '
                               f'window {side_mean:.2f} %'))
    figures.append(Figure('ROS nodes', 'controller side together: RSS', 'MB',
                          [sum(v) for v in zip(*(u.rss for u in side))],
                          note='the sum (shared libraries counted in each)'))
    for node, topic, paper in RATES:
        figures.append(Figure('ROS nodes', f'rate of {topic}', 'Hz', [rates[node, topic]],
                              note=f'sent by {node} over the window (its own count); the paper: '
                                   f'{paper:g} Hz'))
    ratios = [Ratio(f'{EKF_TARGET:g} % of one core / EKF node CPU', [EKF_TARGET / usage[EKF_NODE].mean],
                    target=1.0),
              Ratio(f'{CONTROLLER_SIDE_TARGET:g} % of one core / controller-side nodes CPU',
                    [CONTROLLER_SIDE_TARGET / side_mean], target=1.0)]
    return figures, ratios


# --------------------------------------------------------------------------- latency
@dataclass(frozen=True)
class Latencies:
    """ns, one entry per message attributed, received inside the window.

    delivery: sensor topic -> stamp to receipt of its messages (the simulated plant's delivery).
    from_stamp: estimator -> the estimate's stamp (its newest reading's) to its receipt.
    from_receipt: estimator -> the receipt of the sensor message of the estimate's stamp to the
    estimate's receipt. command_from_stamp: the stamp of the estimate a command was computed
    from to the receipt of the command's /cmd_vel. command_from_receipt: that estimate's
    receipt to the /cmd_vel's. unmatched: messages that could not be attributed, by what
    was missing."""
    delivery: dict
    from_stamp: dict
    from_receipt: dict
    command_from_stamp: np.ndarray
    command_from_receipt: np.ndarray
    unmatched: dict


def match(stamps: np.ndarray, candidates: np.ndarray, tolerance: int = MATCH_TOLERANCE) -> np.ndarray:
    """For each stamp, the index of the nearest of ``candidates`` (sorted) if it is within
    ``tolerance``, else -1. Stamps in ns."""
    if len(candidates) == 0:
        return np.full(len(stamps), -1)
    right = np.clip(np.searchsorted(candidates, stamps), 0, len(candidates) - 1)
    left = np.maximum(right - 1, 0)
    nearest = np.where(np.abs(candidates[left] - stamps) < np.abs(candidates[right] - stamps), left, right)
    return np.where(np.abs(candidates[nearest] - stamps) <= tolerance, nearest, -1)


def twins(received: np.ndarray, twist: np.ndarray, cmd_received: np.ndarray,
          cmd_twist: np.ndarray, window: int = TWIN_WINDOW) -> np.ndarray:
    """For each stamped command (receipt ns, twist (v, omega)), the index of the /cmd_vel of the
    same twist received nearest to it within ``window`` ns, or -1."""
    out = np.full(len(received), -1)
    for i, (t, (v, w)) in enumerate(zip(received, twist)):
        near = np.flatnonzero((np.abs(cmd_received - t) <= window) & (cmd_twist[:, 0] == v)
                              & (cmd_twist[:, 1] == w))
        if len(near):
            out[i] = near[np.argmin(np.abs(cmd_received[near] - t))]
    return out


def latencies(records: dict, start: int, end: int) -> Latencies:
    """Attribute the probe's records (diffbot.ros.latency_probe's arrays) and measure the
    messages received in [start, end] (ns of the probe's clock)."""
    def by_stamp(rows):
        return rows[np.argsort(rows[:, 0], kind='stable')]

    def inside(received):
        return (received >= start) & (received <= end)

    sensors = {name: by_stamp(records[name]) for name in ('joint_states', 'imu')}
    delivery = {name: (rows[:, 1] - rows[:, 0])[inside(rows[:, 1])] for name, rows in sensors.items()}
    from_stamp, from_receipt, unmatched = {}, {}, {}
    for name in ('ekf', 'dead_reckoning'):
        rows = records[name][inside(records[name][:, 1])]
        reading = np.full(len(rows), -1)          # receipt of the sensor message, ns
        for sensor in ('joint_states', 'imu'):    # on a tie the encoders' (fed first: ordering)
            todo = reading < 0
            k = match(rows[todo, 0], sensors[sensor][:, 0])
            reading[np.flatnonzero(todo)[k >= 0]] = sensors[sensor][k[k >= 0], 1]
        unmatched[f'{name}: no sensor message of its stamp'] = int(np.sum(reading < 0))
        from_stamp[name] = rows[:, 1] - rows[:, 0]
        from_receipt[name] = rows[reading >= 0, 1] - reading[reading >= 0]
    keep = inside(records['cmd_vel_stamped'][:, 1])
    commands, twist = records['cmd_vel_stamped'][keep], records['cmd_vel_stamped_twist'][keep]
    twin = twins(commands[:, 1], twist, records['cmd_vel'], records['cmd_vel_twist'])
    estimates = by_stamp(records['ekf'])
    k = match(commands[:, 0], estimates[:, 0])
    unmatched['command: no EKF estimate of its stamp'] = int(np.sum(k < 0))
    unmatched['command: no /cmd_vel twin'] = int(np.sum(twin < 0))
    both = (k >= 0) & (twin >= 0)
    return Latencies(delivery, from_stamp, from_receipt,
                     records['cmd_vel'][twin[twin >= 0]] - commands[twin >= 0, 0],
                     records['cmd_vel'][twin[both]] - estimates[k[both], 1], unmatched)


def read_probe(path: Path) -> dict:
    with np.load(path) as data:
        return {name: data[name] for name in data.files}


def record_latencies(g: Graph, duration: float) -> Latencies:
    """Start the probe on the running graph; the latencies of ``duration`` s from SETTLE s after
    the first command it receives."""
    out = g.folder / 'probe.npz'
    probe = g.start([sys.executable, '-m', 'diffbot.ros.latency_probe', str(out),
                     str(SETTLE + duration + 0.5), STAMPED_TOPIC], 'probe.log')
    deadline = time.monotonic() + START_TIMEOUT + SETTLE + duration
    while probe.running() and time.monotonic() < deadline:
        g.check_alive()
        time.sleep(0.2)
    if probe.wait(1.0) != 0 or not out.exists():
        raise RuntimeError(f'the latency probe did not finish in time or failed (log '
                           f'{probe.log_path}):\n{probe.output()[-3000:]}')
    records = read_probe(out)
    start = int(records['cmd_vel_stamped'][0, 1] + SETTLE * 1e9)
    return latencies(records, start, start + int(duration * 1e9))


def _latency_figures(lat: Latencies, duration: float) -> list:
    """Every figure runs from a stamp to a receipt, which the probe's own scheduling can only
    lengthen. How much of it came after the probe had the message the stamp belongs to
    (receipt to receipt: the estimator's or the controller's share, one hop) is in the notes:
    that difference can come out negative, when the plant's or the estimator's writer thread
    to the probe runs later than the one to the node measured."""
    def ms(ns: np.ndarray) -> list:
        return (ns * 1e-6).tolist()

    where = f'{duration:g} s over loopback'
    figures = [Figure('Latency', f'{topic}: sensor stamp -> received', 'ms', ms(lat.delivery[s]),
                      note='the simulated plant: its modelled latency and jitter (config/sim.yaml) '
                           f'and its 10 ms steps, one hop; {where}')
               for s, topic in (('joint_states', '/joint_states'), ('imu', '/imu/data'))]
    for name, label in (('ekf', 'EKF'), ('dead_reckoning', 'dead reckoning')):
        unmatched = lat.unmatched[f'{name}: no sensor message of its stamp']
        figures.append(Figure(
            'Latency', f'{label}: sensor stamp -> estimate received', 'ms', ms(lat.from_stamp[name]),
            note=f'the estimate\'s stamp is its newest reading\'s; after that sensor message\'s '
                 f'receipt: {_p50_p99(ms(lat.from_receipt[name]))} ms (the ordering\'s wait for '
                 f'the other sensor, the update, one hop); {unmatched} of '
                 f'{len(lat.from_stamp[name])} unattributed'))
    figures.append(Figure(
        'Latency', 'EKF estimate stamp -> /cmd_vel received', 'ms', ms(lat.command_from_stamp),
        note=f'lqr on the EKF: the whole chain from the sensor reading; after the estimate\'s '
             f'receipt: {_p50_p99(ms(lat.command_from_receipt))} ms (the wait for the 20 Hz step, '
             f'the step, one hop); by /robot_controller/cmd_vel_stamped; '
             f'{lat.unmatched["command: no EKF estimate of its stamp"]} of {len(lat.command_from_stamp)} '
             f'commands without their estimate, {lat.unmatched["command: no /cmd_vel twin"]} without '
             f'their /cmd_vel'))
    return figures


def plant_pace(g: Graph) -> dict:
    """The simulated plant's ``~pace``: how often it fell behind and how far (s), in all so far."""
    pace = g.param('/plant/pace')
    return pace if isinstance(pace, dict) else {'resets': 0, 'behind': 0.0}


def _pace_figure(before: dict, after: dict) -> Figure:
    """How much wall time the plant lost to a busy machine in the run: its sensors were silent
    that long (its stamps then skip ahead to the present: ros/plant_sim_node.py)."""
    during = after['resets'] - before['resets']
    return Figure('Latency', 'simulated plant: behind its pace', 's', [after['behind']],
                  note=f'fell behind {after["resets"]} times in the run, {during} of them during the '
                       f'latency window ({after["behind"] - before["behind"]:.3f} s); its sensors were '
                       f'silent that long, then stamped the present again')


def _p50_p99(values: list) -> str:
    if not values:
        return '-'
    return f'p50 {np.median(values):.3g}, p99 {np.percentile(values, 99):.3g}'


# --------------------------------------------------------------------------- both sections
def start_graph(g: Graph, trajectory: Path) -> None:
    """sim.launch's nodes on the wall clock: the simulated plant at 1x, both estimators, the
    trajectory, lqr on the EKF with cmd_vel_stamped; no rviz."""
    g.launch('plant.launch', {'sim': True, 'use_sim_time': False, 'trajectory': trajectory,
                              'real_time_factor': 1.0}, 'plant.log')
    g.launch('controller.launch', {'trajectory': trajectory, 'estimator': 'ekf', 'controller': 'lqr',
                                   'rviz': False, 'cmd_vel_stamped': True}, 'controller.log')


def bench_ros_graph(nodes_duration: float, latency_duration: float) -> tuple[list, list]:
    """Sections 'ROS nodes' (``nodes_duration`` s of wall time) and 'Latency'
    (``latency_duration`` s after it), from one run of the graph."""
    with graph('ros') as g:
        probe_start = 10.0                       # s, about, for the probe to start and settle
        path = bench_trajectory(g.folder, 2 * SETTLE + nodes_duration + probe_start
                                + latency_duration + 15.0)
        start_graph(g, path)
        g.wait_driving()
        time.sleep(SETTLE)
        usage, rates, elapsed = sample_nodes(g, nodes_duration)
        pace_before = plant_pace(g)
        lat = record_latencies(g, latency_duration)
        pace = _pace_figure(pace_before, plant_pace(g))
        over = g.run_over()
        if over:
            raise RuntimeError(f'the run ended ({over}) before the measurement did: the path is '
                               f'too short')
    figures, ratios = _node_figures(usage, rates, elapsed)
    return figures + _latency_figures(lat, latency_duration) + [pace], ratios
