"""The robot side's part of ``python -m diffbot bench`` (issue 20): what the Raspberry Pi's
executables, nodes/plant_hw and nodes/imu, hold in memory and how long they take to start
(section 'Robot side'). Targets: at most ``RSS_TARGET`` MB resident after their imports and while
running, and their first message within ``START_TARGET`` s of the process's start.

No rospy here, as in diffbot.ros.bench_graph (whose Graph and /proc readers this uses).

After imports. A fresh interpreter imports the node's module as its executable does
(nodes/plant_hw: ``from diffbot.ros.plant_hw_node import main``) and reports its VmRSS, the
import's wall time and which of ``HEAVY`` it holds (none of them belongs on the Pi). A process
importing rospy alone is measured the same way, for comparison.

Running, on a roscore of its own with params.launch's parameters and /use_sim_time false,
against emulated devices:
- nodes/plant_hw, the executable itself, on gpiozero's mock pins (its own GPIOZERO_PIN_FACTORY:
  the DRV8835 driven into nothing) and the kernel encoder backend on a file that the bench
  rewrites at ``WHEEL_RATE`` with the counts of both wheels rolling at ``SPEED``
  (diffbot.drivers.emulated.KernelEncoderDevice), while ``rostopic pub`` sends that speed on
  /cmd_vel at 20 Hz: the wheel-speed loops, the command guard, the stall and encoder watch,
  /joint_states at 100 Hz and /diagnostics all run.
- nodes/imu's node on an emulated BNO055 of a robot standing still
  (diffbot.ros.emulated_imu_node: the real node and Adafruit driver over an in-process emulated
  bus; there is no I2C bus here for the executable itself), /imu/data at 100 Hz.
Start-up: from just before the process is spawned to the stamp of the first message on its topic
that a subscriber waiting for it (diffbot.ros.first_message_probe) receives. The stamp is when the
encoders or the chip were read, just before the message was published; a message published
before the subscriber had connected is not seen, so the figure can be late by the connection's
set-up (a few ms). The IMU's includes the BNO055's reset (0.65 s) and the gyro-bias calibration
standing still (config/hardware.yaml imu.bias: 200 samples at 200 Hz, 1 s). Each node is
started ``starts`` times; the last time both stay up, each with a subscriber, for the window, over
which their VmRSS and CPU share are sampled every bench_graph.INTERVAL s.
"""
from __future__ import annotations

import json
import re
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

from diffbot import config as cfg
from diffbot.bench.figures import Figure, Ratio
from diffbot.drivers.config import EncoderLayout, load_hardware_config
from diffbot.drivers.emulated import KernelEncoderDevice
from diffbot.kinematics import RobotGeometry
from diffbot.ros.bench_graph import CALLER, REPO, Graph, graph, ros_environment, sample_nodes

RSS_TARGET = 80.0           # MB resident, each Pi executable (issue 20)
START_TARGET = 2.0          # s from the process's start to its first message
HEAVY = ('numba', 'scipy', 'rosbags', 'matplotlib')   # modules the Pi's executables must not import
SPEED = 0.1                 # m/s of both emulated wheels, and the /cmd_vel sent
WHEEL_RATE = 200.0          # Hz at which the emulated encoder device is rewritten
FIRST_MESSAGE_TIMEOUT = 30.0   # s for a node's first message (a loaded machine)


@dataclass(frozen=True)
class Executable:
    """A Pi executable: its label, the module it imports, its ROS name, its first message's topic."""
    label: str
    module: str
    node: str
    topic: str


PLANT = Executable('nodes/plant_hw', 'diffbot.ros.plant_hw_node', '/plant', '/joint_states')
IMU = Executable('nodes/imu', 'diffbot.ros.imu_node', '/imu', '/imu/data')
EXECUTABLES = (PLANT, IMU)

#: Run by a fresh interpreter: import one module, print what that cost as JSON.
IMPORT_PROBE = '''
import json, sys, time
t = time.perf_counter()
import {module}
seconds = time.perf_counter() - t
rss = next(int(line.split()[1]) * 1024 for line in open('/proc/self/status') if line.startswith('VmRSS:'))
print(json.dumps({{'rss': rss, 'seconds': seconds, 'heavy': [m for m in {heavy!r} if m in sys.modules]}}))
'''


# --------------------------------------------------------------------------- after imports
@dataclass(frozen=True)
class ImportFootprint:
    """One fresh interpreter after importing a module: rss, bytes (VmRSS); seconds, the import's
    wall time; heavy, which of HEAVY it holds."""
    rss: int
    seconds: float
    heavy: tuple


def import_footprint(module: str) -> ImportFootprint:
    """What importing ``module`` costs a fresh interpreter of the ROS environment."""
    proc = subprocess.run([sys.executable, '-c', IMPORT_PROBE.format(module=module, heavy=HEAVY)],
                          env=ros_environment(), capture_output=True, text=True, timeout=120)
    if proc.returncode != 0:
        raise RuntimeError(f'importing {module} failed:\n{proc.stderr[-3000:]}')
    data = json.loads(proc.stdout.strip().splitlines()[-1])
    return ImportFootprint(data['rss'], data['seconds'], tuple(data['heavy']))


def heavy_extensions(pid: int) -> tuple:
    """Which of HEAVY have an extension module mapped into process ``pid`` (/proc/PID/maps):
    numba, scipy and matplotlib load some as soon as they are imported."""
    maps = Path(f'/proc/{pid}/maps').read_text()
    return tuple(name for name in HEAVY if re.search(rf'/site-packages/{name}/\S+\.so', maps))


# --------------------------------------------------------------------------- the devices
class EmulatedWheels:
    """The kernel encoder driver's device, emulated: a file holding the counts of both wheels
    rolling forward at ``speed`` (m/s), rewritten at WHEEL_RATE from a thread until ``close``."""

    def __init__(self, path: Path, geometry: RobotGeometry, layout: EncoderLayout, speed: float = SPEED):
        self.device = KernelEncoderDevice(path, layout)
        self._counts_per_second = speed / geometry.metres_per_count
        self._signs = (geometry.left_encoder_sign, geometry.right_encoder_sign)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='emulated-wheels', daemon=True)
        self._thread.start()

    def _run(self) -> None:
        t0 = time.monotonic()
        while not self._stop.wait(1.0 / WHEEL_RATE):
            counts = int(self._counts_per_second * (time.monotonic() - t0))
            self.device.write(self._signs[0] * counts, self._signs[1] * counts)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(1.0)
        self.device.close()


def hardware_file(folder: Path, encoder_device: Path) -> Path:
    """config/hardware.yaml with the encoders on ``encoder_device`` (kernel backend) and the
    BNO055's calibration file in ``folder``, written into ``folder``."""
    hardware = cfg.load_yaml(cfg.CONFIG_DIR / 'hardware.yaml')
    hardware['encoders']['backend'] = 'kernel'
    hardware['encoders']['kernel']['device'] = str(encoder_device)
    hardware['imu']['bno055']['calibration_file'] = str(folder / 'bno055_calibration.json')
    path = folder / 'hardware.yaml'
    path.write_text(yaml.safe_dump(hardware))
    return path


# --------------------------------------------------------------------------- the nodes
def node_command(exe: Executable, hardware: Path, folder: Path) -> list:
    """The command that runs ``exe`` against the emulated devices (see the module docstring)."""
    name = f'__name:={exe.node.lstrip("/")}'
    if exe is PLANT:
        return [sys.executable, str(REPO / 'nodes' / 'plant_hw'), name,
                f'_hardware_config:={hardware}', '_encoders:=kernel']
    return [sys.executable, '-m', 'diffbot.ros.emulated_imu_node', name,
            f'_hardware_config:={hardware}', '_imu:=bno055', f'_calibration_dir:={folder}']


def subscribed(g: Graph, topic: str) -> bool:
    """Whether the master lists a subscriber of ``topic``."""
    _, _, (_, subscribers, _) = g.master.getSystemState(CALLER)
    return any(name == topic and nodes for name, nodes in subscribers)


FIRST = re.compile(r'^stamp (\d+) (\d+)$', re.M)


def start_node(g: Graph, exe: Executable, command: list, log: str):
    """Start ``exe`` with a subscriber waiting for its first message
    (diffbot.ros.first_message_probe); (the node's Process, its start-up in s: from just before
    it was spawned to its first message's stamp)."""
    probe = g.start([sys.executable, '-m', 'diffbot.ros.first_message_probe', exe.topic,
                     str(FIRST_MESSAGE_TIMEOUT)], f'{log}_first.log')
    deadline = time.monotonic() + FIRST_MESSAGE_TIMEOUT
    while not subscribed(g, exe.topic):
        if time.monotonic() > deadline or not probe.running():
            raise RuntimeError(f'the probe of {exe.topic} did not subscribe (log {probe.log_path})')
        time.sleep(0.05)
    started = time.time_ns()
    node = g.start(command, f'{log}.log')
    if probe.wait(FIRST_MESSAGE_TIMEOUT + 10.0) != 0 or not FIRST.search(probe.output()):
        raise RuntimeError(f'{exe.label} published no {exe.topic} within {FIRST_MESSAGE_TIMEOUT:g} s '
                           f'(log {node.log_path}):\n{node.output()[-3000:]}')
    stamp, _ = FIRST.search(probe.output()).groups()
    return node, (int(stamp) - started) * 1e-9


# --------------------------------------------------------------------------- the section
def _import_figures(starts: int) -> tuple[list, list]:
    bare = Figure('Robot side', 'a process importing rospy alone: RSS', 'MB',
                  note='for comparison: what every rospy node holds')
    figures, ratios = [bare], []
    for _ in range(starts):
        bare.samples.append(import_footprint('rospy').rss / 1e6)
    for exe in EXECUTABLES:
        runs = [import_footprint(exe.module) for _ in range(starts)]
        heavy = sorted({m for r in runs for m in r.heavy})
        rss = [r.rss / 1e6 for r in runs]
        figures += [Figure('Robot side', f'{exe.label}: RSS after its imports', 'MB', rss,
                           note=f'import {exe.module} in a fresh interpreter; of {", ".join(HEAVY)} '
                                f'it imports {", ".join(heavy) or "none"}; target <= {RSS_TARGET:g} MB'),
                    Figure('Robot side', f'{exe.label}: import time', 's', [r.seconds for r in runs],
                           note='wall time of the import statement')]
        ratios.append(Ratio(f'{RSS_TARGET:g} MB / {exe.label} RSS after its imports',
                            [RSS_TARGET / v for v in rss], target=1.0))
    return figures, ratios


@dataclass
class Running:
    """One Pi executable measured running: start_up, s per start; usage, its NodeUsage over the
    window (bench_graph: CPU % per interval, RSS MB per sample, mean CPU %); rate, Hz of its
    topic over the window; loaded, which of HEAVY have extension modules mapped into it."""
    start_up: list
    usage: object
    rate: float
    loaded: tuple


def measure_running(starts: int, duration: float) -> tuple[dict, float]:
    """Both Pi executables against the emulated devices (see the module docstring): each started
    ``starts`` times, then both measured running over ``duration`` s of wall time; ({Executable:
    Running}, the window's length in s)."""
    start_up = {exe: [] for exe in EXECUTABLES}
    with graph('robot') as g:
        g.master.setParam(CALLER, '/use_sim_time', False)
        params = g.start(['roslaunch', 'diffbot', 'params.launch'], 'params.log')   # loads, ends
        if params.wait(60.0) != 0:
            raise RuntimeError(f'params.launch failed (log {params.log_path}):\n{params.output()[-3000:]}')
        geometry = cfg.load(RobotGeometry, cfg.CONFIG_DIR / 'robot.yaml')
        hardware = hardware_file(g.folder, g.folder / 'encoders')
        layout = load_hardware_config(hardware, geometry).encoders.kernel.layout
        wheels = EmulatedWheels(g.folder / 'encoders', geometry, layout)
        try:
            g.env.update(GPIOZERO_PIN_FACTORY='mock', GPIOZERO_MOCK_PIN_CLASS='mockpwmpin')
            g.start(['rostopic', 'pub', '-r', '20', '/cmd_vel', 'geometry_msgs/Twist',
                     f'{{linear: {{x: {SPEED}}}}}'], 'cmd_vel.log')
            for k in range(starts):
                nodes = []
                for exe in EXECUTABLES:
                    node, seconds = start_node(g, exe, node_command(exe, hardware, g.folder),
                                               f'{exe.node.lstrip("/")}_{k}')
                    nodes.append(node)
                    start_up[exe].append(seconds)
                if k < starts - 1:
                    for node in nodes:
                        node.stop()
            for exe in EXECUTABLES:               # a subscriber each, as the estimators are
                g.start(['rostopic', 'echo', '-p', f'{exe.topic}/header/seq'], f'{exe.node[1:]}_echo.log')
            usage, rates, elapsed = sample_nodes(
                g, duration, nodes=tuple(exe.node for exe in EXECUTABLES),
                rates=tuple((exe.node, exe.topic, 100.0) for exe in EXECUTABLES))
            loaded = {exe: heavy_extensions(g.pid(exe.node)) for exe in EXECUTABLES}
            for exe, node in zip(EXECUTABLES, nodes):
                if not node.running():
                    raise RuntimeError(f'{exe.label} ended while measured (log {node.log_path}):\n'
                                       f'{node.output()[-3000:]}')
        finally:
            wheels.close()
    return {exe: Running(start_up[exe], usage[exe.node], rates[exe.node, exe.topic], loaded[exe])
            for exe in EXECUTABLES}, elapsed


def bench_robot_side(starts: int, duration: float) -> tuple[list, list]:
    """Section 'Robot side': each Pi executable's memory after its imports (``starts`` fresh
    interpreters), its start-up (``starts`` starts) and its memory and CPU share over
    ``duration`` s of wall time running; see the module docstring."""
    figures, ratios = _import_figures(starts)
    running, elapsed = measure_running(starts, duration)
    for exe, r in running.items():
        u = r.usage
        figures += [
            Figure('Robot side', f'{exe.label}: start-up', 's', r.start_up,
                   note=f'process start -> first {exe.topic} stamp; {len(r.start_up)} starts; '
                        f'target <= {START_TARGET:g} s'
                        + ('; includes the BNO055 reset (0.65 s) and 1 s of gyro-bias calibration '
                           'standing still' if exe is IMU else '')),
            Figure('Robot side', f'{exe.label}: RSS running', 'MB', u.rss,
                   note=f'{elapsed:.0f} s, max {max(u.rss):.1f} MB; extension modules of '
                        f'{", ".join(HEAVY)} loaded: {", ".join(r.loaded) or "none"}; '
                        f'target <= {RSS_TARGET:g} MB'),
            Figure('Robot side', f'{exe.label}: CPU running', '% of one core', u.cpu,
                   note=f'mean over the window {u.mean:.2f} %; {exe.topic} at {r.rate:.0f} Hz')]
        ratios += [Ratio(f'{START_TARGET:g} s / {exe.label} start-up',
                         [START_TARGET / s for s in r.start_up], target=1.0),
                   Ratio(f'{RSS_TARGET:g} MB / {exe.label} RSS running (its largest sample)',
                         [RSS_TARGET / max(u.rss)], target=1.0)]
    return figures, ratios
