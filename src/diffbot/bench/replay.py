"""The offline replay of a generated bag (diffbot.bench.bag): reading it, the replay's core, and
``python -m diffbot replay`` end to end as a user runs it (a subprocess: start-up, reading,
estimating and writing the outputs, on the wall clock), against rosbags' generic deserialiser."""
from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rosbags.rosbag1 import Reader
from rosbags.typesys import Stores, get_typestore

from diffbot.bag import read_bag
from diffbot.bench.bag import bench_bag
from diffbot.bench.figures import BenchSize, Figure, Ratio, cpu
from diffbot.estimation import ESTIMATORS
from diffbot.replay import run_replay

#: x real time, rosbags' generic read + deserialise of the 30-minute bag as issue 9 measured it on
#: this kind of machine; its 300x target is this many times that rate. This machine's speed moves
#: by a third within minutes, so the ratio measured in one run is the steadier judge.
ISSUE_GENERIC_RATE = 190.0
#: The replay's target, times real time.
TARGET = 300.0


def read_generic(path: Path) -> int:
    """Read and deserialise every message of the bag with rosbags' generic deserialiser."""
    store = get_typestore(Stores.ROS1_NOETIC)
    n = 0
    with Reader(path) as reader:
        for conn, _, raw in reader.messages():
            store.deserialize_ros1(raw, conn.msgtype)
            n += 1
    return n


def replay_command(path: Path, out: Path, estimator: str) -> float:
    """s of wall time of ``python -m diffbot replay BAG --estimator ESTIMATOR --out OUT`` in a
    new process, its outputs written; RuntimeError when it fails."""
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, '-m', 'diffbot', 'replay', str(path), '--estimator', estimator,
                           '--out', str(out), '--force', '--no-progress'], capture_output=True, text=True)
    elapsed = time.perf_counter() - t0
    if done.returncode != 0:
        raise RuntimeError(f'diffbot replay failed: {done.stderr.strip().splitlines()[-1:]}')
    return elapsed


def bench_replay(size: BenchSize, folder: Path) -> tuple[list, list]:
    """Messages per second and times real time: reading alone (rosbags' generic path, diffbot's
    reader), the replay's core through the EKF and through every estimator (CPU time), and the
    command end to end (wall time)."""
    path = bench_bag(size.replay_duration, folder)
    duration = size.replay_duration
    note_bag = f'{duration:g} s bag: IMU 250 Hz, encoders 100 Hz, commands 20 Hz'
    rate = {k: Figure('Offline replay', name, 'messages/s', note=note_bag) for k, name in (
        ('generic', 'read + deserialise, rosbags generic'), ('reader', 'read + decode, diffbot.bag.read_bag'),
        ('ekf', 'replay core, --estimator ekf'), ('all', 'replay core, --estimator all (the CLI default)'),
        ('command', 'python -m diffbot replay --estimator ekf, end to end (wall time)'))}
    real = {k: Figure('Offline replay', f'{rate[k].name}: times real time', 'x') for k in rate}
    ratios = [Ratio('replay ekf / generic read-only rate', target=0.5),
              Ratio('replay all / generic read-only rate', target=0.5),
              Ratio(f'replay ekf (core): times real time / {TARGET:g}', target=1.0),
              Ratio(f'replay all (core): times real time / {TARGET:g}', target=1.0),
              Ratio(f'python -m diffbot replay end to end: times real time / {TARGET:g}', target=1.0),
              Ratio(f'replay ekf / generic read-only rate, against {TARGET:g}x where the generic path reads '
                    f'{ISSUE_GENERIC_RATE:g}x (the issue\'s measurement)', target=TARGET / ISSUE_GENERIC_RATE)]
    out = Path(tempfile.mkdtemp(prefix='diffbot_bench_replay_'))
    jobs = {'generic': lambda: read_generic(path), 'reader': lambda: read_bag(path),
            'ekf': lambda: _replayed(run_replay(path, ['ekf'])),
            'all': lambda: _replayed(run_replay(path, list(ESTIMATORS)))}
    messages = read_bag(path).message_count
    for _ in range(size.replay_runs):
        per_s = {}
        for k, job in jobs.items():
            t0 = cpu()
            job()
            per_s[k] = messages / (cpu() - t0)
        per_s['command'] = messages / replay_command(path, out, 'ekf')
        for k, v in per_s.items():
            rate[k].samples.append(v)
            real[k].samples.append(duration * v / messages)
        ratios[0].samples.append(per_s['ekf'] / per_s['generic'])
        ratios[1].samples.append(per_s['all'] / per_s['generic'])
        ratios[2].samples.append(duration * per_s['ekf'] / messages / TARGET)
        ratios[3].samples.append(duration * per_s['all'] / messages / TARGET)
        ratios[4].samples.append(duration * per_s['command'] / messages / TARGET)
        ratios[5].samples.append(per_s['ekf'] / per_s['generic'])
    return [f for k in rate for f in (rate[k], real[k])], ratios


def _replayed(result) -> int:
    if result.error:
        raise RuntimeError(result.error)
    return sum(len(t.rows) for t in result.tracks.values())
