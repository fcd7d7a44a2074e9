"""``python -m diffbot demo``: the paper's ROS graph in simulation, one run, and its report.

Starts a roscore on a free port, ``sim.launch`` (the simulated plant and the controller side:
both estimators, the trajectory, the controller; rviz with --rviz), drives the trajectory to its
end while ``rosbag record`` writes the plant's topics and both estimates, shuts everything down
(the controller ends the launch when the run is over), and reports from the bag:
  tracking    RMS and largest cross-track error of the true path, distance of the true end
              from the goal, the controller's end reason
  estimation  each estimator's position and heading RMSE against the truth, online (what the
              nodes published) and offline (the bag replayed through diffbot.replay)
Writes into --out: run.bag, report.json, demo.png (reference, true and estimated paths), the
launch log, and the offline replay's estimates.csv / metrics.json / trajectory.png in replay/.

The bag is all the report needs, so ``read_run`` and ``tracking_metrics`` serve the tests too.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from diffbot.bag.decode import decode_truth
from diffbot.control import CONTROLLERS
from diffbot.metrics import estimation_metrics
from diffbot.ros import frames
from diffbot.trajectory import Trajectory, load_trajectory
from diffbot.types import Pose2D

TOPIC_TRUTH = '/ground_truth/odom'
TOPIC_STATUS = '/robot_controller/status'
ONLINE_TOPICS = {'ekf': '/robot_pose_ekf', 'dead_reckoning': '/robot_pose_estimated',
                 'gyro_odometry': '/robot_pose_gyro_odometry'}     # the last when launched with it
OUTPUTS = ('run.bag', 'report.json', 'demo.png')


# ------------------------------------------------------------------------------ the bag of a run
@dataclass(frozen=True)
class RunLog:
    """What the bag of one run holds. truth: (k, 4) t, x, y, theta in odom. online: estimator
    name -> (k, 4) t, x, y, theta in odom, as its node published it. status: the controller's
    (bag time, status) changes."""
    truth: np.ndarray
    online: dict
    status: list

    @property
    def end_reason(self) -> str:
        """The controller's end reason ('goal_reached', ...), or '' if the run did not end."""
        done = [s for _, s in self.status if s.startswith('done: ')]
        return done[-1][len('done: '):] if done else ''


def read_run(bag: str | Path) -> RunLog:
    """Read the ground truth, the online estimates and the controller's status from a bag."""
    from rosbags.rosbag1 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    wanted = {TOPIC_TRUTH: 'truth', TOPIC_STATUS: 'status'}
    wanted.update({topic: name for name, topic in ONLINE_TOPICS.items()})
    rows: dict = {kind: [] for kind in wanted.values()}
    with Reader(Path(bag)) as reader:
        conns = [c for c in reader.connections if c.topic in wanted]
        for conn, t_ns, raw in reader.messages(connections=conns):
            msg = store.deserialize_ros1(raw, conn.msgtype)
            kind = wanted[conn.topic]
            if kind == 'status':
                rows[kind].append((t_ns * 1e-9, msg.data))
            else:
                rows[kind].append(decode_truth(msg))
    as_array = lambda r: np.array(r, dtype=float).reshape(-1, 4)
    return RunLog(as_array(rows['truth']),
                  {name: as_array(rows[name]) for name in ONLINE_TOPICS},
                  rows['status'])


def to_world(start: Pose2D, xyth: np.ndarray) -> np.ndarray:
    """(k, 4) rows t, x, y, theta in odom -> in world, odom's origin being the start pose."""
    out = np.array(xyth, dtype=float, copy=True)
    for row in out:
        p = frames.compose(start, Pose2D(row[1], row[2], row[3]))
        row[1:] = p.x, p.y, p.theta
    return out


# ------------------------------------------------------------------------------ tracking
@dataclass(frozen=True)
class TrackingMetrics:
    """Of the true path against the trajectory. rms_cross_track, max_cross_track: m, distance
    to the forward-only closest path point (positive left). goal_distance: m, from the true end
    pose to the trajectory's goal. duration: s from the first to the last truth sample.
    samples: truth samples used."""
    rms_cross_track: float
    max_cross_track: float
    goal_distance: float
    duration: float
    samples: int


def tracking_metrics(trajectory: Trajectory, truth_world: np.ndarray,
                     window: float = 0.25) -> TrackingMetrics:
    """Cross-track errors of true poses (rows t, x, y, theta in world) along ``trajectory``."""
    if len(truth_world) == 0:
        nan = math.nan
        return TrackingMetrics(nan, nan, nan, nan, 0)
    s, cross = 0.0, []
    for _, x, y, th in truth_world:
        # Forward-only closest point (as ProgressTracker), the search start kept a hair short of
        # the path's end: closest_s finds no segment when its window starts exactly there.
        s = trajectory.closest_s(x, y, min(s, trajectory.length - 1e-6), s + window)
        cross.append(trajectory.sample(s).error_of(x, y, th).cross)
    cross = np.array(cross)
    goal = trajectory.goal
    end = truth_world[-1]
    return TrackingMetrics(float(np.sqrt(np.mean(cross ** 2))), float(np.max(np.abs(cross))),
                           float(math.hypot(end[1] - goal.x, end[2] - goal.y)),
                           float(end[0] - truth_world[0, 0]), int(len(cross)))


def online_estimation(run: RunLog) -> dict:
    """Each online estimate's accuracy against the truth (diffbot.metrics), as dicts."""
    out = {}
    for name, est in run.online.items():
        if len(est) and len(run.truth) >= 2:
            out[name] = estimation_metrics(est[:, 0], est[:, 1:4], run.truth[:, 0],
                                           run.truth[:, 1:4]).as_dict()
    return out


# ------------------------------------------------------------------------------ the command
def add_parsers(sub) -> None:
    p = sub.add_parser('demo', help='run the ROS graph in simulation and report (needs ROS)',
                       description='Start roscore, sim.launch (simulated plant, estimators, '
                                   'trajectory, controller) and rosbag record; drive the trajectory '
                                   'to its end; report tracking and estimation from the bag.')
    p.add_argument('--estimator', default='ekf', choices=['dead_reckoning', 'ekf'],
                   help='the estimate the controller drives on (default: ekf)')
    p.add_argument('--controller', default='lqr', choices=list(CONTROLLERS))
    p.add_argument('--trajectory', default='paper', help='config/trajectories NAME or a YAML path')
    p.add_argument('--scenario', default='paper', help='config/scenarios NAME: the simulated robot')
    p.add_argument('--seed', type=int, default=-1, help="simulator seed (default: the scenario's)")
    p.add_argument('--real-time-factor', type=float, default=1.0,
                   help='simulated seconds per wall second (default 1: real time)')
    p.add_argument('--rviz', action='store_true', help='show rviz (needs a display)')
    p.add_argument('--out', default='out/demo', help='output folder (default: out/demo)')
    p.add_argument('--force', action='store_true', help='overwrite existing outputs')
    p.add_argument('--timeout', type=float, default=None,
                   help='wall seconds before the run is stopped (default: from the trajectory)')
    p.set_defaults(func=run)


def _error(message: str) -> int:
    print(f'diffbot demo: error: {message}', file=sys.stderr)
    return 2


def _check_ros(env: dict) -> Optional[str]:
    if shutil.which('roslaunch', path=env.get('PATH')) is None:
        return 'roslaunch not found: source scripts/setup.sh first (it installs ROS and builds the workspace)'
    found = subprocess.run(['rospack', 'find', 'diffbot'], env=env, capture_output=True, text=True)
    if found.returncode != 0:
        return 'the diffbot package is not on ROS_PACKAGE_PATH: source scripts/setup.sh first'
    return None


def run(args) -> int:
    from diffbot.ros.launcher import Roscore, RosLaunch, free_port

    if args.real_time_factor <= 0 or not math.isfinite(args.real_time_factor):
        return _error('--real-time-factor must be a positive number')
    try:
        trajectory = load_trajectory(args.trajectory)
    except ValueError as exc:
        return _error(str(exc))
    out = Path(args.out).resolve()
    existing = [name for name in OUTPUTS if (out / name).exists()]
    if existing and not args.force:
        return _error(f'{out / existing[0]} exists; use --force to overwrite')
    if args.rviz and not os.environ.get('DISPLAY'):
        return _error('--rviz needs a display (DISPLAY is not set)')
    env = dict(os.environ)
    problem = _check_ros(env)
    if problem:
        return _error(problem)
    out.mkdir(parents=True, exist_ok=True)
    bag = out / 'run.bag'
    bag.unlink(missing_ok=True)
    port = free_port()
    env.update(ROS_MASTER_URI=f'http://127.0.0.1:{port}', ROS_IP='127.0.0.1',
               ROS_HOME=str(out / 'ros'), ROS_LOG_DIR=str(out / 'ros' / 'log'), PYTHONUNBUFFERED='1')
    env.pop('ROS_HOSTNAME', None)
    timeout = args.timeout or (3.0 * trajectory.duration / args.real_time_factor + 90.0)
    launch_args = {'estimator': args.estimator, 'controller': args.controller,
                   'trajectory': args.trajectory, 'scenario': args.scenario, 'seed': args.seed,
                   'real_time_factor': args.real_time_factor, 'rviz': args.rviz, 'record': True,
                   'bag': bag, 'exit_when_done': True}
    print(f'diffbot demo: roscore on port {port}; sim.launch with {args.controller} on the '
          f'{args.estimator} estimate, trajectory {args.trajectory!r} '
          f'({trajectory.length:.2f} m, about {trajectory.duration:.0f} s), '
          f'{args.real_time_factor:g}x real time; log: {out / "launch.log"}', flush=True)
    core = Roscore(port, env, out / 'roscore.log')
    launch = None
    started = time.monotonic()
    try:
        core.wait_online()
        launch = RosLaunch('sim.launch', launch_args, env, out / 'launch.log')
        code = launch.wait(timeout)
        if code is None:
            print(f'diffbot demo: the run did not end within {timeout:.0f} s; stopping it',
                  file=sys.stderr)
    except KeyboardInterrupt:
        print('diffbot demo: interrupted; shutting the graph down', file=sys.stderr)
    finally:
        if launch is not None:
            launch.stop()
        core.stop()
    died = launch.died_nodes() if launch is not None else []
    if not bag.exists():
        return _error(f'no bag was written ({"; ".join(died) or "see " + str(out / "launch.log")})')
    print(f'diffbot demo: graph shut down after {time.monotonic() - started:.0f} s; report from {bag}')
    return _report(bag, trajectory, out, died)


def _report(bag: Path, trajectory: Trajectory, out: Path, died: list) -> int:
    from diffbot.plotting import plot_paths
    from diffbot.replay import run_replay, write_outputs

    run_log = read_run(bag)
    start = trajectory.start_pose()
    truth_world = to_world(start, run_log.truth)
    tracking = tracking_metrics(trajectory, truth_world)
    replay = run_replay(bag, list(ONLINE_TOPICS))
    write_outputs(replay, out / 'replay')
    offline = {name: {k: v for k, v in m.items() if k in ('position_rmse', 'heading_rmse',
                                                          'final_position_error')}
               for name, m in replay.metrics.items() if name in ONLINE_TOPICS}
    report = {'end_reason': run_log.end_reason or 'did not end', 'tracking': asdict(tracking),
              'estimation_online': online_estimation(run_log), 'estimation_offline': offline,
              'nodes_died': died}
    (out / 'report.json').write_text(json.dumps(_finite(report), indent=2, sort_keys=True))
    samples = trajectory.sampled(0.01)
    plot_paths(out / 'demo.png',
               {f'{name} (online)': to_world(start, est)[:, 1:3]
                for name, est in run_log.online.items()},
               truth_world[:, 1:3], title=f'diffbot demo: {run_log.end_reason or "did not end"}',
               reference=np.column_stack([samples.x, samples.y]))
    _print_report(report)
    print(f'wrote {out / "report.json"}, {out / "demo.png"}, {out / "replay"}/')
    return 0 if run_log.end_reason == 'goal_reached' and not died else 1


def _print_report(report: dict) -> None:
    t = report['tracking']
    print(f'\nend: {report["end_reason"]}')
    print(f'tracking (ground truth): RMS cross-track {_cm(t["rms_cross_track"])}, largest '
          f'{_cm(t["max_cross_track"])}, end {_cm(t["goal_distance"])} from the goal, '
          f'{t["duration"]:.1f} s')
    print(f'{"estimator":<16}{"":<9}{"pos RMSE":>10}{"hdg RMSE":>11}{"final err":>11}')
    for kind in ('online', 'offline'):
        for name, m in report[f'estimation_{kind}'].items():
            print(f'{name:<16}{kind:<9}{_cm(m.get("position_rmse")):>10}'
                  f'{_rad(m.get("heading_rmse")):>11}{_cm(m.get("final_position_error")):>11}')
    for line in report['nodes_died']:
        print(f'node died: {line}')


def _cm(v) -> str:
    return '-' if v is None or not math.isfinite(v) else f'{100 * v:.2f} cm'


def _rad(v) -> str:
    return '-' if v is None or not math.isfinite(v) else f'{v:.4f} rad'


def _finite(obj):
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_finite(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj
