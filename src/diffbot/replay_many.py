"""Many bags replayed at once (``python -m diffbot replay-many``): one task per bag, on this
machine's cores or on a dask cluster (diffbot.distributed), each bag's outputs in its own folder as
``replay`` writes them, and a summary of them all.

The output folder OUT, for bags found under the folder BASE they share:
  OUT/NAME/estimates.csv, metrics.json, trajectory.png   NAME: the bag's path under BASE without
                  '.bag' (as diffbot.replay.write_outputs writes them)
  OUT/summary.csv SUMMARY_HEADER, then a 'rejected:REASON' column (a count) for each reason of
                  rejection any bag has; one row per bag and estimator, or one row with an empty
                  estimator for a bag that gave no estimates at all
  OUT/summary.md  the same as a table, and the failed bags with their errors

A task replays its bag where the client found it (an absolute path: on a cluster every worker
must see the bags at that path, e.g. on a shared filesystem) with diffbot.replay.run_replay and
writes its outputs with write_outputs into a scratch folder of its worker; the files go back to
the client, which puts them in OUT. A bag has failed when its replay reports an error (unreadable,
truncated, without the needed topics: ReplayResult.error) or its task failed twice; either way it
is a row with its error, and the other bags go on.
"""
from __future__ import annotations

import csv
import glob
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

from rosbags.rosbag1 import Reader, ReaderError

from diffbot.bag import Topics
from diffbot.distributed import TaskFailure
from diffbot.estimation import EstimationConfig
from diffbot.estimation.mount import ImuMount
from diffbot.kinematics import RobotGeometry
from diffbot.replay import OUTPUT_FILES, OutputExists, check_outputs, run_replay, write_outputs

SUMMARY_HEADER = ['bag', 'duration', 'estimator', 'status', 'estimates', 'position_rmse', 'heading_rmse',
                  'final_position_error', 'rejected', 'error']
SUMMARY_FILES = ('summary.csv', 'summary.md')
REJECTED_PREFIX = 'rejected:'


@dataclass(frozen=True)
class ReplaySettings:
    """How every bag is replayed: the arguments of diffbot.replay.run_replay besides the bag.
    mount: None to take it from each bag's /tf_static or the configuration."""
    estimators: tuple
    topics: Topics
    geometry: RobotGeometry
    config: EstimationConfig
    mount: Optional[ImuMount] = None
    imu_frame: str = 'imu_link'


@dataclass(frozen=True)
class BagReplay:
    """What one bag's task gives back. metrics: ReplayResult.metrics; error: ReplayResult.error;
    duration: s of bag time from the first message to the last (None: the bag's index could not
    be read); files: {name: contents} of the outputs, none when nothing could be read."""
    metrics: dict
    error: Optional[str]
    duration: Optional[float]
    files: dict


def find_bags(source: str) -> list[Path]:
    """Every *.bag under the folder ``source``, or the files the glob pattern ``source`` matches
    ('**' goes into subfolders); absolute paths, sorted."""
    if os.path.isdir(source):
        paths = Path(source).rglob('*.bag')
    else:
        paths = (Path(p) for p in glob.glob(source, recursive=True))
    return sorted(p.resolve() for p in paths if p.is_file())


def bag_names(bags: Sequence[Path]) -> list[str]:
    """Each bag's path under the folder they all share ('robot1/monday.bag')."""
    if not bags:
        return []
    base = Path(os.path.commonpath([b.parent for b in bags]))
    return [b.relative_to(base).as_posix() for b in bags]


def output_folder(out: Path, name: str) -> Path:
    """The folder of a bag's outputs: its name without '.bag', under ``out``."""
    return out / (name[:-4] if name.endswith('.bag') else name)


def check_free(out: Path, names: Sequence[str], force: bool) -> None:
    """Raise diffbot.replay.OutputExists when an output of these bags, or a summary, is already
    in ``out`` and force is not set."""
    for name in names:
        check_outputs(output_folder(out, name), force)
    existing = [f for f in SUMMARY_FILES if (out / f).exists()]
    if existing and not force:
        raise OutputExists(f'{out / existing[0]} exists; use --force to overwrite')


def bag_duration(bag: Path) -> Optional[float]:
    """s from the bag's first message to its last, from its index; None when that cannot be read."""
    try:
        with Reader(bag) as reader:
            return reader.duration * 1e-9 if reader.message_count else 0.0
    except (ReaderError, OSError, ValueError, KeyError, AssertionError, EOFError):
        return None


def replay_bag(bag: Path, settings: ReplaySettings) -> BagReplay:
    """One bag's task: its replay, its outputs' files (written as ``replay`` writes them, when
    anything could be read) and its duration."""
    result = run_replay(bag, settings.estimators, settings.topics, settings.geometry, settings.config,
                        settings.mount, imu_frame=settings.imu_frame)
    files = {}
    if result.error is None or any(len(t.rows) for t in result.tracks.values()):
        with tempfile.TemporaryDirectory(prefix='diffbot-replay-') as scratch:
            write_outputs(result, Path(scratch))
            files = {name: (Path(scratch) / name).read_bytes() for name in OUTPUT_FILES}
    return BagReplay(result.metrics, result.error, bag_duration(bag), files)


def summary_rows(name: str, outcome, estimators: Sequence[str]) -> list[dict]:
    """The summary's rows of one bag: outcome is its BagReplay, or the TaskFailure of its task.

    The rejections of each estimator's row are its own (by reason, as in metrics.json) and the
    bag's (messages no estimator could be given: 'bag_rejected'); 'rejected' is their sum.
    """
    if isinstance(outcome, TaskFailure):
        return [{'bag': name, 'estimator': '', 'status': 'failed', 'error': outcome.error}]
    status = 'ok' if outcome.error is None else 'failed'
    common = {'bag': name, 'duration': outcome.duration, 'status': status, 'error': outcome.error or ''}
    bag_rejected = outcome.metrics.get('bag_rejected', {})
    rows = []
    for estimator in estimators:
        m = outcome.metrics[estimator]
        rejected = {**m['rejected'], **bag_rejected}
        rows.append({**common, 'estimator': estimator, 'estimates': m['estimates'],
                     'position_rmse': m.get('position_rmse'), 'heading_rmse': m.get('heading_rmse'),
                     'final_position_error': m.get('final_position_error'), 'rejected': sum(rejected.values()),
                     **{REJECTED_PREFIX + reason: n for reason, n in rejected.items()}})
    if outcome.error is not None and not any(row['estimates'] for row in rows):
        rows = [{**common, 'estimator': '', 'rejected': sum(bag_rejected.values()),
                 **{REJECTED_PREFIX + reason: n for reason, n in bag_rejected.items()}}]
    return rows


def replay_many(bags: Sequence[Path], names: Sequence[str], out: Path, settings: ReplaySettings, runner,
                progress=None) -> list[dict]:
    """Replay every bag as a task of ``runner`` (diffbot.distributed), write each bag's outputs
    into its folder of ``out`` as it completes, and return the summary's rows in the bags' order.
    progress(done, total) is called as each bag completes."""
    rows_of: dict = {}
    for done, (i, outcome) in enumerate(runner.completed(replay_bag, list(bags), settings), 1):
        if not isinstance(outcome, TaskFailure) and outcome.files:
            folder = output_folder(out, names[i])
            folder.mkdir(parents=True, exist_ok=True)
            for file, data in outcome.files.items():
                (folder / file).write_bytes(data)
        rows_of[i] = summary_rows(names[i], outcome, settings.estimators)
        if progress is not None:
            progress(done, len(bags))
    return [row for i in range(len(bags)) for row in rows_of[i]]


def failed_bags(rows: Sequence[dict]) -> dict:
    """{bag: error} of every failed bag."""
    return {row['bag']: row['error'] for row in rows if row['status'] == 'failed'}


def _cell(value) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ''
    return f'{value:.9g}' if isinstance(value, float) else str(value)


def write_summary(rows: Sequence[dict], out: Path, elapsed: float, where: str) -> str:
    """summary.csv and summary.md in ``out``; returns summary.md's text. where: what replayed the
    bags ('2 processes', ...)."""
    reasons = sorted({key for row in rows for key in row if key.startswith(REJECTED_PREFIX)})
    out.mkdir(parents=True, exist_ok=True)
    with open(out / 'summary.csv', 'w', newline='') as f:
        writer = csv.writer(f)
        writer.writerow(SUMMARY_HEADER + reasons)
        for row in rows:
            writer.writerow([_cell(row.get(key)) for key in SUMMARY_HEADER + reasons])
    bags = list(dict.fromkeys(row['bag'] for row in rows))
    failed = failed_bags(rows)
    lines = ['# Replay of many bags', '',
             f'Generated by `python -m diffbot replay-many`: {len(bags)} bags ({len(failed)} failed) in '
             f'{elapsed:.0f} s on {where}. RMSE against the bag\'s ground truth, where it has one.', '',
             '| bag | duration s | estimator | estimates | position RMSE m | heading RMSE rad | '
             'final error m | rejected | status |', '|---|---|---|---|---|---|---|---|---|']
    for row in rows:
        duration = row.get('duration')
        lines.append(f'| {row["bag"]} | {"-" if duration is None else f"{duration:.1f}"} | {row["estimator"] or "-"} | '
                     f'{row.get("estimates", 0)} | {_fixed(row.get("position_rmse"))} | '
                     f'{_fixed(row.get("heading_rmse"))} | {_fixed(row.get("final_position_error"))} | '
                     f'{row.get("rejected", 0)} | {row["status"]} |')
    if failed:
        lines += ['', '## Failed bags', '', '| bag | error |', '|---|---|']
        lines += [f'| {bag} | {error.replace("|", "/")} |' for bag, error in failed.items()]
    text = '\n'.join(lines) + '\n'
    (out / 'summary.md').write_text(text)
    return text


def _fixed(value) -> str:
    return '-' if value is None or not math.isfinite(value) else f'{value:.4f}'
