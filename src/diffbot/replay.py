"""Offline replay: a bag's sensor messages fed through the estimators in stamp order, no ROS.

The bag is read in bag-time order, the order in which the recorder received the messages
(diffbot.bag). Each topic's own order is its publisher's, but how the topics interleave is the
recorder's: a recorder held up for a moment writes one topic's readings after newer ones of
another. The replay first undoes that (estimation.ordering.recorder_interleave, up to
``RECORDER_LAG``), then feeds each estimator through the stamp order the estimator nodes use
online (estimation.ordering), so a bag recorded from a run reproduces the run's estimates, as
long as the node itself was not held up for longer than ``reorder_wait`` (it counts what it
dropped then: 'order/out_of_order').

Writes into the output folder:
  estimates.csv   estimator,t,x,y,theta,var_x,var_y,var_theta (one row per estimate update;
                  t in seconds on the bag's clock, theta unwrapped)
  metrics.json    per estimator: estimation metrics against ground truth when the bag has it,
                  counts of estimates and rejected inputs (by reason, as the nodes count them);
                  'gyro_check': the gyro's turns against the wheels' (estimation.gyro_check)
                  when an estimator fuses the gyro
  trajectory.png  the estimated paths, and the ground truth when present
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from diffbot.bag import BagData, Topics, read_bag
from diffbot.bag.contract import BASE_FRAME, SENSORS
from diffbot.estimation import SENSORS_USED, EstimationConfig, Pipeline, load_estimation_config
from diffbot.estimation.gyro_check import GyroVerdict, GyroWheelCheck
from diffbot.estimation.mount import ImuMount
from diffbot.estimation.ordering import recorder_interleave
from diffbot.estimation.records import IMU, MOUNT, ODOMETRY, SENSOR_KINDS, WHEELS
from diffbot.kinematics import RobotGeometry
from diffbot.metrics import estimation_metrics
from diffbot.plotting import plot_paths

ESTIMATES_HEADER = ['estimator', 't', 'x', 'y', 'theta', 'var_x', 'var_y', 'var_theta']
OUTPUT_FILES = ('estimates.csv', 'metrics.json', 'trajectory.png')

#: s of message time a sensor topic's readings may come in the bag behind a newer reading of
#: another topic and still be fed in stamp order. Seen here: 0.14 s (test_ros_graph at twice
#: real time on this 2-core machine with extra CPU load), where waiting only the nodes' 0.1 s
#: dropped 25-38 IMU readings the node had fused. Offline, waiting longer costs only memory.
RECORDER_LAG = 2.0
#: Points of a path drawn in trajectory.png at the most (a path is thinned evenly beyond that).
PLOTTED_POINTS = 5000


class OutputExists(Exception):
    """An output file exists and overwriting was not asked for."""


@dataclass
class EstimateTrack:
    """Every estimate one estimator made (rows: records.ESTIMATE)."""
    name: str
    rows: np.ndarray

    def array(self) -> np.ndarray:
        """(k, 7): t, x, y, theta (unwrapped), var_x, var_y, var_theta."""
        r = self.rows
        a = np.column_stack([r['stamp'], r['x'], r['y'], r['theta'], r['pose_cov'][:, 0, 0],
                             r['pose_cov'][:, 1, 1], r['pose_cov'][:, 2, 2]]).reshape(-1, 7)
        if len(a):
            a[:, 3] = np.unwrap(a[:, 3])
        return a


@dataclass
class ReplayResult:
    tracks: dict                      # estimator -> EstimateTrack
    truth: np.ndarray                 # (k, 4): t, x, y, theta
    metrics: dict
    error: Optional[str] = None       # the one-line error when the bag could not be read whole
    warning: Optional[str] = None     # readings dropped or rejected, summed up in one line
    imu_mount: str = ''               # which IMU mount the estimators used, and where it came from
    gyro_check: Optional[GyroVerdict] = None   # the gyro against the wheels, when an estimator fuses the gyro


def run_replay(bag: str | Path, estimators: Sequence[str], topics: Topics = Topics(),
               geometry: Optional[RobotGeometry] = None, config: Optional[EstimationConfig] = None,
               mount: Optional[ImuMount] = None, mount_from_bag: bool = True,
               imu_frame: str = 'imu_link', progress: bool = False) -> ReplayResult:
    """Replay ``bag`` through each named estimator; reading errors end the replay, not the process.

    mount: the IMU's mounting rotation; when None: none if the IMU's messages are in base_link,
    else /tf_static's base_link -> ``imu_frame`` transform if the bag has one (and
    mount_from_bag), else the configured mount. ReplayResult.imu_mount says which.
    progress: a progress bar on stderr while a large bag is read.
    """
    config = load_estimation_config() if config is None else config
    pipelines = {name: Pipeline(name, geometry, config, mount=mount, ordered=True) for name in estimators}
    data = read_bag(bag, topics, imu_frame=imu_frame, progress=progress)
    in_base = mount is None and (data.imu_frame_id or '').lstrip('/') == BASE_FRAME
    if in_base:
        for pipeline in pipelines.values():
            pipeline.mount = ImuMount()
    use_bag_mount = mount is None and mount_from_bag and not in_base
    order = feeding_order(data, topics, use_bag_mount=use_bag_mount)
    tracks, metrics = {}, {}
    for name, pipeline in pipelines.items():
        rows = np.concatenate([pipeline.feed(data.readings, order), pipeline.flush()])
        tracks[name] = EstimateTrack(name, rows)
        a = tracks[name].array()
        m = {'estimates': int(len(a)), 'rejected': dict(pipeline.rejections)}
        if len(data.truth) >= 2 and len(a):
            m.update(estimation_metrics(a[:, 0], a[:, 1:4], data.truth[:, 0], data.truth[:, 1:4]).as_dict())
        if len(a):
            m['final_pose'] = {'x': float(a[-1, 1]), 'y': float(a[-1, 2]), 'theta': float(a[-1, 3])}
        metrics[name] = m
    if data.rejected:
        metrics['bag_rejected'] = dict(data.rejected)
    verdict = _gyro_check(data, pipelines, config)
    if verdict is not None:
        metrics['gyro_check'] = {**verdict.as_dict(), 'message': verdict.message}
    return ReplayResult(tracks, data.truth, metrics, data.error or _reading_error(bag, data, topics),
                        _dropped(data, metrics), _mount_used(data, mount, in_base, use_bag_mount, config, imu_frame),
                        verdict)


def _gyro_check(data: BagData, pipelines: dict, config: EstimationConfig) -> Optional[GyroVerdict]:
    """The gyro's turns against the wheels' over the bag, through the mount the estimators used;
    None when no estimator fuses the gyro or the bag lacks the IMU or the wheels."""
    users = [p for name, p in pipelines.items() if 'imu' in SENSORS_USED[name]]
    kinds = data.readings['kind']
    if not users or not np.any(kinds == IMU) or not np.any((kinds == WHEELS) | (kinds == ODOMETRY)):
        return None
    check = GyroWheelCheck(users[0].geometry, users[0].mount, config.gyro_check, fix="--imu-mount '{mount}'")
    check.add(data.readings)
    return check.verdict()


def feeding_order(data: BagData, topics: Topics, use_bag_mount: bool) -> np.ndarray:
    """The positions of the bag's readings in the order the estimators take them: the
    recorder's interleaving of the sensor topics undone (estimation.ordering.
    recorder_interleave); the bag's mounts left out unless ``use_bag_mount``."""
    kinds, stamps = data.readings['kind'], data.readings['stamp']
    taken = np.flatnonzero(kinds != MOUNT) if not use_bag_mount else np.arange(len(kinds))
    expected = np.array([topics.sensor_topic(kind) in data.available for kind in SENSOR_KINDS])
    return taken[recorder_interleave(kinds[taken], stamps[taken], expected, RECORDER_LAG)]


def fed_readings(data: BagData, topics: Topics, use_bag_mount: bool) -> np.ndarray:
    """The bag's readings in the order the estimators take them (``feeding_order``)."""
    return data.readings[feeding_order(data, topics, use_bag_mount)]


def _reading_error(bag, data: BagData, topics: Topics) -> Optional[str]:
    """What is wrong with a bag that was read to its end, as one line; None when nothing is."""
    needed = [topics.sensor_topic(s.kind) for s in SENSORS if s.kind != 'imu' and topics.sensor_topic(s.kind)]
    if data.message_count == 0 and not data.available:
        return f'{bag}: the bag is empty'
    if not any(t in data.available for t in needed):
        return (f'{bag}: none of the needed topics ({", ".join(needed)}) is in the bag '
                f'(it has: {", ".join(sorted(data.available)) or "nothing"})')
    return None


def _mount_used(data: BagData, mount: Optional[ImuMount], in_base: bool, use_bag_mount: bool,
                config: EstimationConfig, imu_frame: str) -> str:
    """Which IMU mount the estimators used and where it came from, as one line."""
    if data.imu_frame_id is None:
        return 'none needed (no IMU messages)'
    if mount is not None:
        return f'{_angles(mount)}, as given'
    if in_base:
        return f"none: the IMU's messages are in {BASE_FRAME}"
    if use_bag_mount and np.any(data.readings['kind'] == MOUNT):
        return f"from the bag's /tf_static {BASE_FRAME} -> {imu_frame}"
    m = config.imu_mount
    return (f'yaw {m.yaw:.4g} pitch {m.pitch:.4g} roll {m.roll:.4g} rad from config/estimation.yaml '
            f"(the IMU's messages are in {data.imu_frame_id or 'no frame'}; no {BASE_FRAME} -> {imu_frame} in /tf_static)")


def _angles(mount: ImuMount) -> str:
    m = mount.config
    return f'yaw {m.yaw:.4g} pitch {m.pitch:.4g} roll {m.roll:.4g} rad'


def _dropped(data: BagData, metrics: dict) -> Optional[str]:
    """One line on what the estimators rejected (by reason, as counted in metrics.json), the
    messages out of order by their stamps in the bag (per sensor), and the messages the reading
    refused; None when nothing was lost."""
    parts = []
    for code, kind in enumerate(SENSOR_KINDS):
        s = data.readings['stamp'][data.readings['kind'] == code]
        late = int(np.count_nonzero(s[1:] < np.maximum.accumulate(s)[:-1])) if len(s) > 1 else 0
        if late:
            parts.append(f'{late} {kind} messages out of order by their stamps')
    for name, m in metrics.items():
        if m.get('rejected') and name != 'bag_rejected':
            counts = ', '.join(f'{n} {reason}' for reason, n in sorted(m['rejected'].items()))
            parts.append(f'{name} rejected {sum(m["rejected"].values())} ({counts})')
    if data.rejected:
        parts.append(f'{sum(data.rejected.values())} messages not read '
                     f'({", ".join(f"{n} {r}" for r, n in sorted(data.rejected.items()))})')
    return '; '.join(parts) + ' (counted in metrics.json)' if parts else None


def check_outputs(out: Path, force: bool) -> None:
    """Raise OutputExists when an output is already there and force is not set."""
    existing = [f for f in OUTPUT_FILES if (out / f).exists()]
    if existing and not force:
        raise OutputExists(f'{out / existing[0]} exists; use --force to overwrite')


def write_outputs(result: ReplayResult, out: Path, draw=plot_paths) -> None:
    """estimates.csv, metrics.json and trajectory.png in ``out``; ``draw`` draws the plot
    (``plot_paths``'s signature: a ``PathPlotter``'s draws it beside the rest)."""
    out.mkdir(parents=True, exist_ok=True)
    draw(out / 'trajectory.png', {n: _thinned(t.array()[:, 1:3]) for n, t in result.tracks.items()},
         _thinned(result.truth[:, 1:3]) if len(result.truth) else None, title='Estimated paths')
    with open(out / 'estimates.csv', 'w', newline='') as f:
        f.write(','.join(ESTIMATES_HEADER) + '\r\n')
        for name, track in result.tracks.items():
            f.write(csv_rows(name, track.array()))
    with open(out / 'metrics.json', 'w') as f:
        json.dump(_finite(result.metrics), f, indent=2, sort_keys=True)


def csv_rows(name: str, a: np.ndarray) -> str:
    """Rows of estimates.csv for one estimator's (k, 7) array: each value as '%.9g'."""
    if not len(a):
        return ''
    row = name + ',%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g\r\n'
    return (row * len(a)) % tuple(a.ravel().tolist())


def _thinned(xy: np.ndarray) -> np.ndarray:
    """At most PLOTTED_POINTS of a path, evenly spaced, its last point kept."""
    if len(xy) <= PLOTTED_POINTS:
        return xy
    keep = np.unique(np.r_[np.linspace(0, len(xy) - 1, PLOTTED_POINTS).astype(int), len(xy) - 1])
    return xy[keep]


def _finite(obj):
    """JSON has no NaN: write null for it."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj
