"""Offline replay: a bag's sensor messages fed through the estimators in stamp order, no ROS.

The bag is read in bag-time order, the order in which the recorder received the messages. Each
topic's own order is its publisher's, but how the topics interleave is the recorder's: a recorder
held up for a moment (a loaded machine, a stalled link) writes one topic's readings after newer
ones of another. ``TopicInterleave`` undoes that: it re-interleaves the sensor topics by stamp,
each kept in its own order, and the readings are then merged by their stamps exactly as the
estimator nodes merge them online (diffbot.estimation.ordering). So a bag recorded from a run
reproduces the run's estimates, whatever the recorder's timing (up to ``RECORDER_LAG``), as long
as the node itself was not held up for longer than ``reorder_wait`` (it counts what it dropped
then: 'order/out_of_order' in its diagnostics).

Two ways to do it, with the same result (test/test_replay_batch.py). Message by message through
the classes (``_replay_streamed``: TopicInterleave, OrderedInput, Pipeline), the reference and
what ``compiled=False`` runs. Or compiled (``_replay_compiled``, the default): the bag read into
tables (diffbot.bag_columns), the same feeding order computed over the whole bag at once
(diffbot.replay_order), and each pipeline fed in that order, by one numba kernel where it takes
the estimator (diffbot.estimation.ekf_batch: the EKF, dead reckoning), through its classes
otherwise. docs/performance.md has what each costs.

Writes into the output folder:
  estimates.csv   estimator,t,x,y,theta,var_x,var_y,var_theta (one row per estimate update;
                  t in seconds on the bag's clock, theta unwrapped)
  metrics.json    per estimator: estimation metrics against ground truth when the bag has it,
                  counts of estimates and rejected inputs (by reason, as the nodes count them;
                  'order/out_of_order': readings that came after newer ones had been fed)
  trajectory.png  the estimated paths, and the ground truth when present
"""
from __future__ import annotations

import csv
import itertools
import json
import math
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from diffbot.bag_columns import read_columns
from diffbot.bagio import ITEM_KINDS, BagError, BagReader, Topics
from diffbot.estimation import EstimationConfig, ekf_batch, load_estimation_config, make_pipeline
from diffbot.estimation.ordering import OUT_OF_ORDER, SENSOR_STREAMS, OrderedInput
from diffbot.estimation.imu_mount import ImuMount
from diffbot.kinematics import RobotGeometry
from diffbot.metrics import estimation_metrics
from diffbot.replay_order import feed_order
from diffbot.types import BodyTwist, Estimate, ImuSample, WheelAngles

ESTIMATES_HEADER = ['estimator', 't', 'x', 'y', 'theta', 'var_x', 'var_y', 'var_theta']
OUTPUT_FILES = ('estimates.csv', 'metrics.json', 'trajectory.png')

#: s of message time a sensor topic's readings may come in the bag behind a newer reading of
#: another topic and still be fed in stamp order. Seen here: 0.14 s (test_ros_graph at twice
#: real time on this 2-core machine with extra CPU load), where waiting only the nodes' 0.1 s
#: dropped 25-38 IMU readings the node had fused. Offline, waiting longer costs only memory.
RECORDER_LAG = 2.0


class TopicInterleave:
    """A bag's items with the recorder's interleaving of the sensor topics undone.

    Sensor readings go on in stamp order across the topics, each topic's readings in the order
    they came (a stamp going back within a topic is left to the ordering, which drops it as a
    node does). A reading waits until every sensor topic expected or seen has one waiting (the
    oldest of those goes), or until it is ``lag`` s of message time older than the newest stamp
    read: a topic silent that long is not waited for. Other items (a command, held by its
    arrival; the IMU's mount) go right after the sensor readings that came before them in the
    bag, so that where the recorder kept up they reach the ordering as in bag order.
    """

    def __init__(self, lag: float = RECORDER_LAG):
        self.lag = lag
        self._topics: dict[str, deque] = {}   # (stamp, place, kind, reading) by kind
        self._others: deque = deque()         # (place, kind, item, arrival)
        self._place = itertools.count()       # position in the bag
        self._newest = -math.inf              # s, the newest sensor stamp read

    def expect(self, kinds) -> None:
        """Wait for these sensor topics (those the bag has) from the start, not once one is read."""
        for kind in kinds:
            self._topics.setdefault(kind, deque())

    def push(self, kind: str, stamp: float, reading) -> list[tuple[str, object, Optional[float]]]:
        """Take a sensor reading stamped ``stamp`` (s); return the (kind, item, arrival) triples
        that can go on, in order (arrival: s, None for sensor readings)."""
        queue = self._topics.get(kind)
        if queue is None:
            queue = self._topics[kind] = deque()
        queue.append((stamp, next(self._place), kind, reading))
        if stamp > self._newest:
            self._newest = stamp
        return self._release(self._newest - self.lag)

    def keep_place(self, kind: str, item, arrival: float) -> list[tuple[str, object, Optional[float]]]:
        """Take an item that goes after the sensor readings before it; arrival: s, its bag time."""
        self._others.append((next(self._place), kind, item, arrival))
        return self._release(self._newest - self.lag)

    def flush(self) -> list[tuple[str, object, Optional[float]]]:
        """Everything still waiting, in the same order (end of the bag)."""
        return self._release(math.inf)

    def _release(self, older_than: float) -> list[tuple[str, object, Optional[float]]]:
        out = []
        queues, others = self._topics.values(), self._others
        while True:
            heads = [queue[0] for queue in queues if queue]
            if others:
                first_place = min([head[1] for head in heads], default=math.inf)
                while others and others[0][0] < first_place:
                    out.append(others.popleft()[1:])
            if not heads:
                return out
            stamp, _, kind, reading = min(heads)       # the oldest; on a tie, the first in the bag
            if len(heads) < len(queues) and stamp > older_than:     # wait for the silent topic
                return out
            self._topics[kind].popleft()
            out.append((kind, reading, None))


class OutputExists(Exception):
    """An output file exists and overwriting was not asked for."""


@dataclass
class EstimateTrack:
    """Every estimate one estimator made, as arrays; theta unwrapped. rows: (t, x, y, theta,
    var_x, var_y, var_theta) tuples, or an array of them (the compiled path's)."""
    name: str
    rows: list = field(default_factory=list)

    def add(self, e: Estimate) -> None:
        self.rows.append((e.stamp, e.x, e.y, e.theta, e.pose_cov[0, 0], e.pose_cov[1, 1], e.pose_cov[2, 2]))

    def array(self) -> np.ndarray:
        a = np.array(self.rows, dtype=float).reshape(-1, 7)
        if len(a):
            a[:, 3] = np.unwrap(a[:, 3])
        return a


@dataclass
class ReplayResult:
    tracks: dict
    truth: np.ndarray                 # (k, 4): t, x, y, theta
    metrics: dict
    error: Optional[str] = None       # the one-line error when the bag could not be read whole
    compiled: tuple = ()              # the estimators replayed by the compiled path


@dataclass
class _Replayed:
    """What one way of replaying produced: tracks and rejections by estimator, and the bag's."""
    tracks: dict
    rejections: dict
    truth: np.ndarray
    error: Optional[str]
    bag_rejected: dict
    kernel: tuple = ()                # the estimators the compiled kernel replayed


def run_replay(bag: str | Path, estimators: Sequence[str], topics: Topics = Topics(),
               geometry: Optional[RobotGeometry] = None, config: Optional[EstimationConfig] = None,
               mount: Optional[ImuMount] = None, mount_from_bag: bool = True,
               progress: bool = False, imu_frame: str = 'imu_link', compiled: bool = True) -> ReplayResult:
    """Replay ``bag`` through each named estimator; reading errors end the replay, not the process.

    mount: the IMU's mounting rotation; when None, /tf_static's base_link -> ``imu_frame``
    transform is used if the bag has one (and mount_from_bag), otherwise the configured mount.
    compiled: read the bag into tables and compute its feeding order compiled, then replay each
    estimator the kernel takes (estimation.ekf_batch.supports) compiled and the others through
    their classes, fed from the tables; False, or where the tables lack what an estimator needs
    (another base's odometry, the IMU's orientation): through the classes, message by message.
    Either way the estimates and counts are the same (test/test_replay_batch.py).
    """
    config = load_estimation_config() if config is None else config
    pipelines = {name: make_pipeline(name, geometry, config, mount=mount) for name in estimators}
    use_bag_mount = mount is None and mount_from_bag
    tabled = [name for name in estimators if compiled and topics.odometry is None and _fed_by_tables(pipelines[name])]
    parts = []
    if tabled:
        parts.append(_replay_compiled(bag, {n: pipelines[n] for n in tabled}, topics, config, use_bag_mount, imu_frame))
    rest = [name for name in estimators if name not in tabled]
    if rest:
        parts.append(_replay_streamed(bag, {n: pipelines[n] for n in rest}, topics, config, use_bag_mount,
                                      progress, imu_frame))
    bag_view = parts[-1]
    part_of = {name: part for part in parts for name in part.tracks}
    metrics = {}
    for name in estimators:
        a = part_of[name].tracks[name].array()
        m = {'estimates': int(len(a)), 'rejected': part_of[name].rejections[name]}
        if len(bag_view.truth) >= 2 and len(a):
            m.update(estimation_metrics(a[:, 0], a[:, 1:4], bag_view.truth[:, 0], bag_view.truth[:, 1:4]).as_dict())
        if len(a):
            m['final_pose'] = {'x': float(a[-1, 1]), 'y': float(a[-1, 2]), 'theta': float(a[-1, 3])}
        metrics[name] = m
    if bag_view.bag_rejected:
        metrics['bag_rejected'] = dict(bag_view.bag_rejected)
    tracks = {name: part_of[name].tracks[name] for name in estimators}
    return ReplayResult(tracks, bag_view.truth, metrics, bag_view.error, parts[0].kernel if tabled else ())


def _fed_by_tables(pipeline) -> bool:
    """Whether bag_columns' tables hold what the pipeline reads (its IMU table has no orientation)."""
    sensors = getattr(pipeline.estimator, 'sensors', None)
    return sensors is None or sensors.selections()['imu_orientation'] is None


def _sensor_topics(topics: Topics) -> dict:
    return {'wheels': topics.joint_states, 'imu': topics.imu, 'odometry': topics.odometry}


def _reading_error(bag, available: dict, message_count: int, topics: Topics, out_of_order: dict) -> Optional[str]:
    """What is wrong with a bag that was read to its end, as one line; None when nothing is."""
    needed = {k: v for k, v in (('wheel', topics.joint_states), ('odometry', topics.odometry)) if v}
    if message_count == 0 and not available:
        return f'{bag}: the bag is empty'
    if not any(t in available for t in needed.values()):
        return (f'{bag}: none of the needed topics ({", ".join(needed.values())}) is in the bag '
                f'(it has: {", ".join(sorted(available)) or "nothing"})')
    if out_of_order:
        kinds = ', '.join(f'{n} {k}' for k, n in sorted(out_of_order.items()))
        return (f'{bag}: messages out of order by their stamps ({kinds}); '
                f'the stamp ordering dropped them or the estimators rejected them '
                f'(counted in metrics.json)')
    return None


def _replay_compiled(bag, pipelines: dict, topics: Topics, config: EstimationConfig, use_bag_mount: bool,
                     imu_frame: str) -> _Replayed:
    """The bag as tables (bag_columns), its feeding order (replay_order.feed_order), and each
    pipeline fed in that order: compiled (estimation.ekf_batch) where the kernel takes it and does
    not stop, otherwise through its classes."""
    columns = read_columns(bag, topics, imu_frame=imu_frame)
    code = columns.code
    fed = np.flatnonzero((code != ITEM_KINDS.index('truth')) & (use_bag_mount | (code != ITEM_KINDS.index('mount'))))
    stamps = columns.stamps()
    expected = np.array([topic is not None and topic in columns.available for topic in _sensor_topics(topics).values()])
    order, dropped, _ = feed_order(code[fed], stamps[fed], expected, RECORDER_LAG, config.reorder_wait)
    mounts = ekf_batch.mount_rows(columns.tables['mount'])
    tracks, rejections, kernel = {}, {}, []
    for name, pipeline in pipelines.items():
        result = None
        if ekf_batch.supports(pipeline):
            result = ekf_batch.run(pipeline, fed[order], code, columns.row, columns.tables, mounts)
            kernel += [name] if result is not None else []
        if result is None:
            result = _feed_classes(pipeline, fed[order], columns)
        tracks[name] = EstimateTrack(name, result[0])
        rejections[name] = {**result[1], **({OUT_OF_ORDER: int(dropped)} if dropped else {})}
    out_of_order = {}
    for kind in SENSOR_STREAMS:
        s = stamps[code == ITEM_KINDS.index(kind)]
        late = int(np.count_nonzero(s[1:] < np.maximum.accumulate(s)[:-1])) if len(s) > 1 else 0
        if late:
            out_of_order[kind] = late
    error = columns.error or _reading_error(bag, columns.available, columns.message_count, topics, out_of_order)
    return _Replayed(tracks, rejections, columns.tables['truth'].copy(), error, columns.rejected, tuple(kernel))


def _feed_classes(pipeline, items: np.ndarray, columns) -> tuple[list, dict]:
    """The estimates and rejections of feeding the tables' ``items`` (in order) to the pipeline's
    classes, each row made into the core type BagReader would have made (an IMU's orientation
    aside, which the tables do not hold)."""
    kinds = [ITEM_KINDS[k] for k in columns.code[items].tolist()]
    rows = columns.row[items].tolist()
    tables = {kind: table.tolist() for kind, table in columns.tables.items()}
    imu = columns.tables['imu']
    rates, covs = imu[:, 1:4], imu[:, 4:13].reshape(-1, 3, 3)      # rows as views, no copies
    has_cov = (~np.isnan(imu[:, 4:13]).all(axis=1)).tolist()
    track = EstimateTrack(pipeline.name)
    for kind, r in zip(kinds, rows):
        if kind == 'imu':
            e = pipeline.imu(ImuSample(tables['imu'][r][0], rates[r], covs[r] if has_cov[r] else None))
        elif kind == 'wheels':
            e = pipeline.wheels(WheelAngles(*tables['wheels'][r]))
        elif kind == 'cmd_vel':
            pipeline.command(BodyTwist(*tables['cmd_vel'][r]))
            continue
        else:
            pipeline.mount = ImuMount.from_quaternion(tables['mount'][r])
            continue
        if e is not None:
            track.add(e)
    return track.rows, dict(pipeline.rejections)


def _replay_streamed(bag, pipelines: dict, topics: Topics, config: EstimationConfig, use_bag_mount: bool,
                     progress: bool, imu_frame: str) -> _Replayed:
    """The bag message by message through the classes: TopicInterleave, OrderedInput, Pipeline."""
    interleave = TopicInterleave()                                   # undo the recorder's timing
    feed = OrderedInput(pipelines.values(), config.reorder_wait)   # stamp order, as the nodes do
    tracks = {name: EstimateTrack(name) for name in pipelines}
    truth = []
    reader = BagReader(bag, topics, imu_frame=imu_frame)
    error = None
    sensor_topics = _sensor_topics(topics)
    bar = None
    last_stamp: dict = {}
    out_of_order: dict = {}

    def feed_ready(ready) -> None:
        """What the interleave let go: readings and commands to the ordering, a mount to the pipelines."""
        for kind, reading, arrival in ready:
            if kind == 'mount':
                for p in pipelines.values():
                    p.mount = ImuMount.from_quaternion(reading)
                continue
            for name, e in feed.push(kind, reading, arrival=arrival):
                tracks[name].add(e)

    try:
        items = iter(reader)
        for count, item in enumerate(items):
            if count == 0:                  # the reader has opened the bag: its topics are known
                interleave.expect(k for k, topic in sensor_topics.items() if topic in reader.available)
            if bar is None and progress:
                bar = _progress_bar(reader.message_count)
            if bar is not None:
                bar.update(1)
            kind, reading = item.kind, item.reading
            if kind == 'truth':
                truth.append((reading.stamp, reading.pose.x, reading.pose.y, reading.pose.theta))
                continue
            if kind == 'mount' and not use_bag_mount:
                continue
            if kind in SENSOR_STREAMS:
                if reading.stamp < last_stamp.get(kind, -math.inf):
                    out_of_order[kind] = out_of_order.get(kind, 0) + 1
                last_stamp[kind] = max(reading.stamp, last_stamp.get(kind, -math.inf))
                feed_ready(interleave.push(kind, reading.stamp, reading))
            else:                         # a command, held by its arrival, or the IMU's mount
                feed_ready(interleave.keep_place(kind, reading, item.bag_time))
        error = _reading_error(bag, reader.available, reader.message_count, topics, out_of_order)
    except BagError as exc:
        error = str(exc)
    finally:
        feed_ready(interleave.flush())
        for name, e in feed.flush():
            tracks[name].add(e)
        if bar is not None:
            bar.close()
    # the ordering's drops were fed to no estimator; counted under the nodes' key
    rejections = {name: {**p.rejections, **feed.rejections} for name, p in pipelines.items()}
    return _Replayed(tracks, rejections, np.array(truth, dtype=float).reshape(-1, 4), error, dict(reader.rejected))


def _progress_bar(total: int):
    if total < 20000:
        return None
    from tqdm import tqdm
    return tqdm(total=total, unit='msg', desc='replay', leave=False)


def check_outputs(out: Path, force: bool) -> None:
    """Raise OutputExists when an output is already there and force is not set."""
    existing = [f for f in OUTPUT_FILES if (out / f).exists()]
    if existing and not force:
        raise OutputExists(f'{out / existing[0]} exists; use --force to overwrite')


def write_outputs(result: ReplayResult, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    with open(out / 'estimates.csv', 'w', newline='') as f:
        w = csv.writer(f)
        w.writerow(ESTIMATES_HEADER)
        for name, track in result.tracks.items():
            for row in track.array():
                w.writerow([name] + [f'{v:.9g}' for v in row])
    with open(out / 'metrics.json', 'w') as f:
        json.dump(_finite(result.metrics), f, indent=2, sort_keys=True)
    from diffbot.plotting import plot_paths
    plot_paths(out / 'trajectory.png', {n: t.array()[:, 1:3] for n, t in result.tracks.items()},
               result.truth[:, 1:3] if len(result.truth) else None, title='Estimated paths')


def _finite(obj):
    """JSON has no NaN: write null for it."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj
