"""``python -m diffbot bench``: what each part of the stack costs here, as figures (issue 9).

Each figure is the median and the 99th percentile over repeated runs; each comparison is a ratio
measured in the same run (the runs alternate between the things compared, so a busy machine
slows both). Times are CPU time of the benchmarking process (``time.thread_time``), not wall
time: this machine is shared, and CPU time is what a Raspberry Pi core would have to spend;
``compare`` runs on several processes and is timed on the wall clock.

Figures: the EKF step (predict + encoder update + gyro update) of diffbot's EKF, of the same
model written densely as the original code computes a filter (``ekf_dense``), of the paper's
filter itself (``ekf_paper``) and of filterpy's ExtendedKalmanFilter on diffbot's model; a
control step of ``lqr`` and ``lqr_paper``; offline replay of a generated bag (IMU 250 Hz,
encoders 100 Hz, commands 20 Hz) beside merely reading it with rosbags' generic deserialiser;
the closed-loop simulation of the ``paper`` scenario; ``python -m diffbot compare``; and, from
one run of the ROS graph at the paper's rates on the wall clock (``diffbot.ros.bench_graph``),
each node's CPU share and memory and the latencies from a sensor's stamp to the estimate and
from an estimate's stamp to the command; and the robot side's executables (nodes/plant_hw,
nodes/imu) against emulated devices: their memory after imports and running, and their start-up
(``diffbot.ros.bench_robot``).
"""
from __future__ import annotations

import math
import os
import platform
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from diffbot.bagio import BagWriter
from diffbot.kinematics import RobotGeometry, wheels_from_body
from diffbot.types import BodyTwist, Estimate, ImuSample, WheelAngles

RESULTS = Path('docs') / 'results'      # as compare: relative to where it is run (the repo)


# --------------------------------------------------------------------------- the generated bag
@dataclass(frozen=True)
class BenchBagConfig:
    """duration: s. imu_rate, encoder_rate, command_rate: Hz. lag: s, the wheel-speed loop's time
    constant. gyro_bias: rad/s. gyro_noise: rad/s, standard deviation per sample. seed: of the
    commands and the gyro noise. t0: s, the first stamp."""
    duration: float = 1800.0
    imu_rate: float = 250.0
    encoder_rate: float = 100.0
    command_rate: float = 20.0
    lag: float = 0.1
    gyro_bias: float = 0.016
    gyro_noise: float = 0.002
    seed: int = 7
    t0: float = 1000.0


def _commands(config: BenchBagConfig, geometry: RobotGeometry, rng) -> tuple[np.ndarray, np.ndarray]:
    """Segment start times (s from t0) and (k, 2) wheel-speed targets (v_right, v_left), m/s."""
    starts, targets, t = [], [], 0.0
    while t < config.duration:
        v = rng.uniform(0.0, 0.3)
        omega = rng.uniform(-1.5, 1.5) if rng.random() < 0.7 else 0.0
        starts.append(t)
        targets.append(wheels_from_body(v, omega, geometry.track_width))
        t += rng.uniform(2.0, 5.0)
    return np.array(starts), np.array(targets)


def _wheels_at(times: np.ndarray, starts: np.ndarray, targets: np.ndarray, lag: float):
    """Wheel speeds (k, 2) and distances (k, 2) at ``times`` (s from t0), in closed form:
    v = u + (v0 - u) exp(-s / lag) and its integral, s the time into the segment."""
    v0 = np.zeros_like(targets)
    d0 = np.zeros_like(targets)
    for k in range(1, len(starts)):               # speeds and distances at each segment start
        span = starts[k] - starts[k - 1]
        decay = math.exp(-span / lag)
        u, v = targets[k - 1], v0[k - 1]
        v0[k] = u + (v - u) * decay
        d0[k] = d0[k - 1] + u * span + (v - u) * lag * (1.0 - decay)
    k = np.searchsorted(starts, times, side='right') - 1
    s = (times - starts[k])[:, None]
    decay = np.exp(-s / lag)
    u, v = targets[k], v0[k]
    return u + (v - u) * decay, d0[k] + u * s + (v - u) * lag * (1.0 - decay)


def write_bench_bag(path: str | Path, config: BenchBagConfig = BenchBagConfig(),
                    geometry: RobotGeometry = RobotGeometry()) -> int:
    """Write the bag; returns the number of messages."""
    rng = np.random.default_rng(config.seed)
    starts, targets = _commands(config, geometry, rng)
    t_imu = np.arange(0.0, config.duration, 1.0 / config.imu_rate)
    t_enc = np.arange(0.0, config.duration, 1.0 / config.encoder_rate)
    t_cmd = np.arange(0.0, config.duration, 1.0 / config.command_rate)
    speeds, _ = _wheels_at(t_imu, starts, targets, config.lag)
    rate = (speeds[:, 0] - speeds[:, 1]) / geometry.track_width
    gyro_z = -(rate + config.gyro_bias + config.gyro_noise * rng.standard_normal(len(t_imu)))  # upside down
    _, dist = _wheels_at(t_enc, starts, targets, config.lag)
    count = 2.0 * math.pi / geometry.counts_per_wheel_rev
    angles = np.floor(dist / geometry.wheel_radius / count) * count        # (right, left), whole counts
    segment = np.searchsorted(starts, t_cmd, side='right') - 1
    v_cmd = 0.5 * (targets[segment, 0] + targets[segment, 1])
    w_cmd = (targets[segment, 0] - targets[segment, 1]) / geometry.track_width
    events = np.concatenate([t_imu, t_enc, t_cmd])
    kinds = np.concatenate([np.zeros(len(t_imu), int), np.ones(len(t_enc), int), np.full(len(t_cmd), 2)])
    index = np.concatenate([np.arange(len(t_imu)), np.arange(len(t_enc)), np.arange(len(t_cmd))])
    order = np.lexsort((kinds, events))
    gyro_cov = np.diag([config.gyro_noise ** 2] * 3)
    with BagWriter(path) as bag:
        for e in order.tolist():
            kind, i = kinds[e], index[e]
            stamp = config.t0 + float(events[e])
            if kind == 0:
                bag.imu(stamp + 0.002, ImuSample(stamp, np.array([0.0, 0.0, gyro_z[i]]), gyro_cov,
                                                 linear_acceleration=np.array([0.0, 0.0, -9.81])))
            elif kind == 1:
                bag.wheels(stamp + 0.002, WheelAngles(stamp, float(angles[i, 1]), float(angles[i, 0])))
            else:
                bag.cmd_vel(stamp, BodyTwist(stamp, float(v_cmd[i]), float(w_cmd[i])))
    return len(order)


# --------------------------------------------------------------------------- figures
@dataclass(frozen=True)
class BenchSize:
    """How much each benchmark does. runs: repetitions of each figure. ekf_steps: filter steps
    per run. controller_steps: control steps per run. replay_duration: s of generated bag.
    sim_duration: s of the paper scenario (None: the scenario's own). compare_samples: closed-loop
    runs of the compare suite timed to estimate the whole suite. ros_duration: s of wall time
    the ROS nodes are measured over; latency_duration: s of wall time of latencies.
    robot_starts: starts (and fresh imports) of each robot-side executable; robot_duration: s
    of wall time they are measured over running."""
    runs: int
    ekf_steps: int
    controller_steps: int
    replay_duration: float
    replay_runs: int
    sim_runs: int
    sim_duration: float | None
    compare_samples: int
    ros_duration: float
    latency_duration: float
    robot_starts: int = 5
    robot_duration: float = 30.0


FULL = BenchSize(runs=15, ekf_steps=400, controller_steps=100, replay_duration=1800.0, replay_runs=3,
                 sim_runs=3, sim_duration=None, compare_samples=8, ros_duration=60.0,
                 latency_duration=60.0)
QUICK = BenchSize(runs=3, ekf_steps=30, controller_steps=5, replay_duration=4.0, replay_runs=1,
                  sim_runs=1, sim_duration=2.0, compare_samples=1, ros_duration=3.0,
                  latency_duration=3.0, robot_starts=1, robot_duration=3.0)


@dataclass
class Figure:
    """One measured quantity: samples (one per run, or per step), its unit, a note."""
    section: str
    name: str
    unit: str
    samples: list = field(default_factory=list)
    note: str = ''

    @property
    def median(self) -> float:
        return float(np.median(self.samples)) if self.samples else math.nan

    @property
    def p99(self) -> float:
        return float(np.percentile(self.samples, 99)) if self.samples else math.nan


@dataclass
class Ratio:
    """A comparison measured run by run: the median of the per-run ratios, and its target."""
    name: str
    samples: list = field(default_factory=list)
    target: float = math.nan          # the ratio must be at least this (NaN: no target)

    @property
    def median(self) -> float:
        return float(np.median(self.samples)) if self.samples else math.nan

    @property
    def met(self) -> str:
        return '-' if math.isnan(self.target) else ('yes' if self.median >= self.target else 'no')


def _cpu() -> float:
    return time.thread_time()


# --------------------------------------------------------------------------- EKF step
def _drive_measurements(steps: int, dt: float = 0.01):
    """Encoder and gyro measurements of a robot on a slow S-curve, every dt seconds."""
    from diffbot.estimation.measurement import Measurement
    geometry = RobotGeometry()
    enc, gyro, cmds = [], [], []
    rng = np.random.default_rng(3)
    for k in range(steps + 1):
        t = 10.0 + k * dt
        v, omega = 0.2, 0.8 * math.sin(0.5 * t)
        v_r, v_l = wheels_from_body(v, omega, geometry.track_width)
        enc.append(Measurement(t, 'encoders', ('v_right', 'v_left'),
                               [v_r + 0.005 * rng.standard_normal(), v_l + 0.005 * rng.standard_normal()],
                               [[1e-4, 0.0], [0.0, 1e-4]]))
        gyro.append(Measurement(t, 'gyro', ('yaw_rate',), [omega + 0.016 + 0.002 * rng.standard_normal()],
                                [[4e-4]]))
        cmds.append(BodyTwist(t, v, omega))
    return enc, gyro, cmds


class _FilterpyEkf:
    """filterpy's ExtendedKalmanFilter on diffbot's model: F, Q and the predicted state from
    ``Ekf.transition``, H from ``Ekf.observation_row`` (filterpy has no gate)."""

    def __init__(self, model):
        from filterpy.kalman import ExtendedKalmanFilter
        self.model = model
        kf = ExtendedKalmanFilter(dim_x=model.n, dim_z=2)
        kf.x = model.x.reshape(-1, 1).copy()
        kf.P = model.P.copy()
        kf.predict_x = self._predict_x
        self.kf, self.t, self._next = kf, None, None
        self._H = {}

    def _predict_x(self, u=0):
        self.kf.x = self._next

    def step(self, t: float, enc, gyro) -> None:
        kf = self.kf
        if self.t is not None and t > self.t:
            x_new, kf.F, kf.Q = self.model.transition(kf.x.ravel(), t - self.t)
            self._next = x_new.reshape(-1, 1)
            kf.predict()
        self.t = t
        for m in (enc, gyro):
            H = self._H.get(m.quantities)
            if H is None:
                H = self._H[m.quantities] = np.array([self.model.observation_row(q) for q in m.quantities])
            kf.dim_z = len(m.quantities)
            kf.update(m.z.reshape(-1, 1), lambda x, H=H: H, lambda x, H=H: H @ x, R=m.R)


def bench_ekf(size: BenchSize) -> tuple[list, list]:
    """us per predict + encoder update + gyro update, for each implementation, run by run."""
    from diffbot.estimation.ekf import Ekf
    from diffbot.estimation.ekf_dense import DenseEkf
    from diffbot.estimation.ekf_paper import PaperEkf, PaperEkfConfig
    from diffbot.estimation.pipeline import load_estimation_config, load_geometry
    config, geometry = load_estimation_config(), load_geometry()
    enc, gyro, cmds = _drive_measurements(size.ekf_steps)
    paper_period = 0.01                    # one paper step per measurement pair, like the others

    def run_filter(filt, predict=True):
        """predict: predict to each stamp first; the paper's filter predicts in its own fixed-period
        loop inside update (eqs 8-12), so it is only updated."""
        filt.set_command(cmds[0])
        filt.update(enc[0])
        filt.update(gyro[0])
        times = []
        for e, g, c in zip(enc[1:], gyro[1:], cmds[1:]):
            filt.set_command(c)
            t0 = _cpu()
            if predict:
                filt.predict(e.stamp)
            filt.update(e)
            filt.update(g)
            times.append(_cpu() - t0)
        return times

    def run_filterpy():
        model = Ekf(geometry, config.ekf)
        model.set_command(cmds[0])
        fp = _FilterpyEkf(model)
        fp.step(enc[0].stamp, enc[0], gyro[0])
        times = []
        for e, g, c in zip(enc[1:], gyro[1:], cmds[1:]):
            model.set_command(c)
            t0 = _cpu()
            fp.step(e.stamp, e, g)
            times.append(_cpu() - t0)
        return times

    names = {'ekf': lambda: run_filter(Ekf(geometry, config.ekf)),
             'ekf_dense': lambda: run_filter(DenseEkf(geometry, config.ekf)),
             'ekf_paper': lambda: run_filter(PaperEkf(geometry, replace(PaperEkfConfig(), period=paper_period)),
                                             predict=False),
             'filterpy': run_filterpy}
    notes = {'ekf': "diffbot's EKF (6 states, Joseph form, gating)",
             'ekf_dense': 'the same model written densely as the original code (np.linalg.inv per update)',
             'ekf_paper': "the paper's filter as its code ran it (5 states, eqs 8-12, inv per update), its step compiled (ekf_paper.paper_step)",
             'filterpy': "filterpy's ExtendedKalmanFilter on diffbot's model (no gate)"}
    figures = {n: Figure('EKF step', f'{n}: predict + encoder update + gyro update', 'us', note=notes[n])
               for n in names}
    ratios = [Ratio('ekf_dense / ekf (the same model, dense)', target=3.0),
              Ratio('ekf_paper / ekf (the paper\'s filter)'), Ratio('filterpy / ekf')]
    for _ in range(size.runs):
        medians = {}
        for n, run in names.items():
            times = [1e6 * t for t in run()]
            figures[n].samples.extend(times)
            medians[n] = float(np.median(times))
        for r, n in zip(ratios, ('ekf_dense', 'ekf_paper', 'filterpy')):
            r.samples.append(medians[n] / medians['ekf'])
    return list(figures.values()), ratios


# --------------------------------------------------------------------------- controller step
def bench_controllers(size: BenchSize) -> tuple[list, list]:
    """us per control step of lqr and lqr_paper, the estimate riding along the paper's path."""
    from diffbot.control import load_control_config, make_controller
    from diffbot.trajectory import load_trajectory
    config = load_control_config()
    trajectory = load_trajectory('paper')
    period = config.common.period
    estimates = []
    for k in range(size.controller_steps):
        t = k * period
        ref = trajectory.sample_at_time(t)
        estimates.append((t, Estimate(t, ref.x - 0.02 * math.sin(ref.theta), ref.y + 0.02 * math.cos(ref.theta),
                                      ref.theta + 0.05, ref.v, 0.0)))
    figures = {n: Figure('Controller step', f'{n}: one control step', 'us') for n in ('lqr', 'lqr_paper')}
    figures['lqr'].note = 'gains cached (gain-scheduled LQR on the error dynamics)'
    figures['lqr_paper'].note = 'the eq 17 Riccati iteration (150 passes) every step, as the paper'
    ratio = Ratio('lqr_paper / lqr', target=50.0)
    for _ in range(size.runs):
        medians = {}
        for n in figures:
            ctrl = make_controller(n, config)
            ctrl.reset(trajectory)
            times = []
            for t, e in estimates:
                t0 = _cpu()
                ctrl.step(e, t)
                times.append(1e6 * (_cpu() - t0))
            figures[n].samples.extend(times)
            medians[n] = float(np.median(times))
        ratio.samples.append(medians['lqr_paper'] / medians['lqr'])
    return list(figures.values()), [ratio]


# --------------------------------------------------------------------------- offline replay
def bench_bag(duration: float, folder: Path) -> Path:
    """The generated bag of ``duration`` seconds, written once into ``folder`` and reused."""
    config = BenchBagConfig(duration=duration)
    path = folder / f'bench_{duration:g}s_seed{config.seed}.bag'
    if not path.exists():
        tmp = path.with_suffix('.tmp')
        write_bench_bag(tmp, config)
        tmp.rename(path)
    return path


def read_generic(path: Path) -> int:
    """Read and deserialise every message of the bag with rosbags' generic deserialiser."""
    from rosbags.rosbag1 import Reader
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS1_NOETIC)
    n = 0
    with Reader(path) as reader:
        for conn, _, raw in reader.messages():
            store.deserialize_ros1(raw, conn.msgtype)
            n += 1
    return n


#: x real time, rosbags' generic read + deserialise of the 30-minute bag as issue 9 measured it on
#: this kind of machine; its 300x target is this many times that rate. This machine's speed moves
#: by a third within minutes, so the ratio measured in one run is the steadier judge.
ISSUE_GENERIC_RATE = 190.0


def bench_replay(size: BenchSize, folder: Path) -> tuple[list, list]:
    """Messages per second: reading alone (rosbags' generic path, diffbot's reader) and replay
    through the EKF and through every estimator (the CLI's default), and times real time."""
    from diffbot.bagio import BagReader
    from diffbot.replay import run_replay
    path = bench_bag(size.replay_duration, folder)
    duration = size.replay_duration
    note_bag = f'{duration:g} s bag: IMU 250 Hz, encoders 100 Hz, commands 20 Hz'
    rate = {k: Figure('Offline replay', name, 'messages/s', note=note_bag) for k, name in (
        ('generic', 'read + deserialise, rosbags generic'), ('reader', 'read + decode, diffbot.bagio.BagReader'),
        ('ekf', 'replay, --estimator ekf'), ('all', 'replay, --estimator all (the CLI default)'))}
    real = {k: Figure('Offline replay', f'{rate[k].name}: times real time', 'x') for k in rate}
    ratios = [Ratio('replay ekf / generic read-only rate', target=0.5),
              Ratio('replay all / generic read-only rate', target=0.5),
              Ratio('replay ekf: times real time / 300', target=1.0),
              Ratio('replay all: times real time / 300', target=1.0),
              Ratio(f'replay ekf / generic read-only rate, against 300x where the generic path reads '
                    f'{ISSUE_GENERIC_RATE:g}x (the issue\'s measurement)', target=300.0 / ISSUE_GENERIC_RATE)]
    jobs = {'generic': lambda: read_generic(path), 'reader': lambda: sum(1 for _ in BagReader(path)),
            'ekf': lambda: _replayed(run_replay(path, ['ekf'])),
            'all': lambda: _replayed(run_replay(path, ['ekf', 'dead_reckoning', 'ekf_paper']))}
    messages = sum(1 for _ in BagReader(path))
    for _ in range(size.replay_runs):
        per_s = {}
        for k, job in jobs.items():
            t0 = _cpu()
            job()
            elapsed = _cpu() - t0
            per_s[k] = messages / elapsed
            rate[k].samples.append(per_s[k])
            real[k].samples.append(duration / elapsed)
        ratios[0].samples.append(per_s['ekf'] / per_s['generic'])
        ratios[1].samples.append(per_s['all'] / per_s['generic'])
        ratios[2].samples.append(duration * per_s['ekf'] / messages / 300.0)
        ratios[3].samples.append(duration * per_s['all'] / messages / 300.0)
        ratios[4].samples.append(per_s['ekf'] / per_s['generic'])
    return [f for k in rate for f in (rate[k], real[k])], ratios


def _replayed(result) -> int:
    if result.error:
        raise RuntimeError(result.error)
    return sum(len(t.rows) for t in result.tracks.values())


# --------------------------------------------------------------------------- closed loop, compare
def bench_closed_loop(size: BenchSize) -> tuple[list, list]:
    """Simulated seconds per CPU second of the paper scenario (lqr on the ekf, as ``sim``)."""
    from diffbot.closed_loop import STANDSTILL, run_closed_loop
    from diffbot.sim.scenario import load_scenario
    scenario = load_scenario('paper')
    if size.sim_duration is not None:
        scenario = replace(scenario, duration=size.sim_duration)
    fig = Figure('Closed-loop simulation', 'paper scenario, lqr on ekf: simulated s per CPU s', 'x')
    for seed in range(1, size.sim_runs + 1):
        t0 = _cpu()
        run = run_closed_loop(scenario, 'lqr', 'ekf', seed)
        fig.samples.append((STANDSTILL + float(run.rows[-1, 0])) / (_cpu() - t0))
    return [fig], []


def bench_compare(size: BenchSize) -> tuple[list, list]:
    """The compare suite: its wall time as compare last recorded it, and an estimate from timing
    a sample of its runs here (CPU time per run x runs / cores)."""
    figures = []
    try:
        from diffbot.compare import _run_one, load_compare_config
    except ImportError:
        return [Figure('compare', 'python -m diffbot compare: measured by running compare', 's',
                       note='diffbot.compare is not there yet')], []
    config = load_compare_config()
    jobs = [(s, c, e, 1) for s in config.scenarios for c in config.controllers for e in config.estimators]
    total = len(jobs) * config.seeds
    cores = os.cpu_count() or 1
    rng = np.random.default_rng(0)
    sample = [jobs[i] for i in rng.choice(len(jobs), size=min(size.compare_samples, len(jobs)), replace=False)]
    per_run = Figure('compare', 'one closed-loop run of the suite (sampled)', 's CPU',
                     note=', '.join('/'.join(map(str, j[:3])) for j in sample))
    for job in sample:
        t0 = _cpu()
        _run_one(job)
        per_run.samples.append(_cpu() - t0)
    estimate = Figure('compare', f'whole suite, estimated: {total} runs on {cores} processes', 'min',
                      [s * total / cores / 60.0 for s in per_run.samples],
                      note='run time x runs / cores; target <= 10 min')
    figures += [per_run, estimate]
    recorded = _recorded_compare_minutes(RESULTS / 'compare.md')
    figures.append(Figure('compare', 'whole suite, as compare.md records its own run', 'min',
                          [recorded] if recorded is not None else [],
                          note='measured by running python -m diffbot compare' if recorded is not None
                          else 'not yet run: measured by running python -m diffbot compare'))
    return figures, [Ratio('10 min / estimated suite time', [10.0 / estimate.median], target=1.0)]


def _recorded_compare_minutes(path: Path):
    import re
    if not path.exists():
        return None
    m = re.search(r'closed-loop runs in (\d+(?:\.\d+)?) s', path.read_text())
    return float(m.group(1)) / 60.0 if m else None


# --------------------------------------------------------------------------- the ROS graph
def bench_ros_graph(size: BenchSize) -> tuple[list, list]:
    """Sections 'ROS nodes' (CPU share and RSS of each node of the running simulation) and
    'Latency' (sensor stamp -> estimate -> /cmd_vel over loopback), from one run of the graph
    (diffbot.ros.bench_graph)."""
    from diffbot.ros.bench_graph import bench_ros_graph as measure
    return measure(size.ros_duration, size.latency_duration)


def bench_robot_side(size: BenchSize) -> tuple[list, list]:
    """Section 'Robot side': memory after imports and running, and start-up, of the Raspberry
    Pi's executables nodes/plant_hw and nodes/imu against emulated devices
    (diffbot.ros.bench_robot)."""
    from diffbot.ros.bench_robot import bench_robot_side as measure
    return measure(size.robot_starts, size.robot_duration)


# --------------------------------------------------------------------------- report
SECTIONS = (bench_ekf, bench_controllers, bench_replay, bench_closed_loop, bench_compare,
            bench_ros_graph, bench_robot_side)


def run_bench(size: BenchSize = FULL, folder: Path | None = None, progress=None) -> tuple[list, list, dict]:
    """Every figure and comparison, and the sections that could not be measured (name -> why:
    a ROS graph that did not drive, a bag that could not be read); the others are measured all
    the same. folder: where the generated bag is kept."""
    folder = Path(tempfile.gettempdir()) / 'diffbot_bench' if folder is None else Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    figures, ratios, failed = [], [], {}
    for section in SECTIONS:
        name = section.__name__.removeprefix('bench_')
        if progress is not None:
            progress(name)
        try:
            f, r = section(size, folder) if section is bench_replay else section(size)
        except RuntimeError as exc:
            failed[name] = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            continue
        figures += f
        ratios += r
    return figures, ratios, failed


def report(figures: list, ratios: list, size: BenchSize, quick: bool, failed: dict | None = None) -> str:
    """The Markdown of docs/results/bench.md; ``failed``: run_bench's sections not measured."""
    lines = ['# Benchmark', '',
             f'Generated by `python -m diffbot bench{" --quick" if quick else ""}` on {time.strftime("%Y-%m-%d %H:%M")}: '
             f'{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, '
             f'numpy {np.__version__}, OPENBLAS_CORETYPE={os.environ.get("OPENBLAS_CORETYPE", "(unset)")}.',
             'Times are CPU time of the benchmarking process (the machine is shared); medians and 99th '
             f'percentiles over {size.runs} runs (per step where a step is timed). '
             + ('Quick mode: tiny sizes, figures not meaningful.' if quick else ''), '']
    section = None
    for f in figures:
        if f.section != section:
            section = f.section
            lines += ['', f'## {section}', '', '| figure | median | p99 | unit | note |', '|---|---|---|---|---|']
        lines.append(f'| {f.name} | {_fmt(f.median)} | {_fmt(f.p99)} | {f.unit} | {f.note} |')
    lines += ['', '## Comparisons (ratios measured in the same run)', '',
              '| comparison | median ratio | target | met |', '|---|---|---|---|']
    for r in ratios:
        target = '-' if math.isnan(r.target) else f'>= {r.target:g}'
        lines.append(f'| {r.name} | {_fmt(r.median)} | {target} | {r.met} |')
    if failed:
        lines += ['', '## Not measured in this run', '', '| part | why |', '|---|---|']
        lines += [f'| {name} | {why} |' for name, why in failed.items()]
    return '\n'.join(lines) + '\n'


def _fmt(v: float) -> str:
    if v is None or not math.isfinite(v):
        return '-'
    return f'{v:.3g}' if abs(v) < 1000 else f'{v:,.0f}'
