"""What running tasks on a dask cluster costs against the local process pool (no tests here).

    .venv/bin/python test/support/measure_distributed.py [--seeds N] [--rounds K]

Starts two clusters as processes on this machine (dask_processes.py): a scheduler with two
workers, and one with one worker. Then, after a round that warms every runner up (imports, numba
kernels from the cache), K rounds in which the four runners (a LocalPool of 2 and of 1 processes,
the two clusters) take turns, each timing:
  - 400 empty tasks (fn returns its item): the cost of a task beyond its work, per task;
  - a small compare suite (straight and paper, pid and lqr, dead_reckoning and ekf, N seeds);
  - replay-many over bags/.
Prints a markdown table of the best and the median of the K rounds (wall time; the machine is
shared, so the best is the figure least disturbed by others) and the load average before and
after. docs/results/distributed.md has a run of it.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path
from statistics import median

from dask_processes import DaskProcesses

from diffbot.bag import Topics
from diffbot.compare import CompareConfig, run_suite
from diffbot.distributed import DaskCluster, LocalPool
from diffbot.estimation import ESTIMATORS, load_estimation_config, load_geometry
from diffbot.replay_many import ReplaySettings, bag_names, find_bags, replay_many

ROOT = Path(__file__).resolve().parents[2]
EMPTY_TASKS = 400


def _same(item, shared):
    return item


def _timed(fn) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seeds', type=int, default=5)
    parser.add_argument('--rounds', type=int, default=5)
    args = parser.parse_args()
    suite = CompareConfig(scenarios=('straight', 'paper'), controllers=('pid', 'lqr'),
                          estimators=('dead_reckoning', 'ekf'), seeds=args.seeds)
    runs = len(suite.scenarios) * len(suite.controllers) * len(suite.estimators) * suite.seeds
    bags = find_bags(str(ROOT / 'bags'))
    settings = ReplaySettings(tuple(ESTIMATORS), Topics(), load_geometry(), load_estimation_config())
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix='diffbot-measure-') as tmp:
        tmp = Path(tmp)
        two, one = DaskProcesses(tmp / 'two'), DaskProcesses(tmp / 'one')
        try:
            two.start(('w1', 'w2'))
            one.start(('w1',))
            with DaskCluster(two.address) as cluster2, DaskCluster(one.address) as cluster1:
                runners = {'local pool, 2 processes': LocalPool(2), 'local pool, 1 process': LocalPool(1),
                           'dask, 2 workers': cluster2, 'dask, 1 worker': cluster1}
                tasks = {
                    'empty': lambda r: list(r.completed(_same, list(range(EMPTY_TASKS)), None)),
                    'compare': lambda r: run_suite(suite, runner=r),
                    'replay': lambda r: replay_many(bags, bag_names(bags), tmp / 'out', settings, r)}
                for runner in runners.values():
                    for task in tasks.values():
                        task(runner)                       # warm up
                times = {(label, name): [] for label in runners for name in tasks}
                for k in range(args.rounds):
                    for label, runner in runners.items():
                        for name, task in tasks.items():
                            times[label, name].append(_timed(lambda: task(runner)))
                    print(f'round {k + 1}: ' + ', '.join(f'{key}: {v[-1]:.2f}' for key, v in times.items()),
                          file=sys.stderr)
        finally:
            two.stop()
            one.stop()
    load_after = os.getloadavg()
    print(f'| runner | empty task, ms per task | compare, {runs} runs, s | replay-many, {len(bags)} bags, s |')
    print('|---|---|---|---|')
    for label in runners:
        empty, compare, replay = (times[label, name] for name in tasks)
        print(f'| {label} | {min(empty) / EMPTY_TASKS * 1e3:.2f} ({median(empty) / EMPTY_TASKS * 1e3:.2f}) | '
              f'{min(compare):.1f} ({median(compare):.1f}) | {min(replay):.1f} ({median(replay):.1f}) |')
    print(f'\nbest (median) of {args.rounds} rounds; load average (1, 5, 15 min) before '
          f'{", ".join(f"{x:.1f}" for x in load_before)}, after {", ".join(f"{x:.1f}" for x in load_after)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
