"""The closed-loop simulation (simulated seconds per CPU second) and ``python -m diffbot compare``."""
from __future__ import annotations

import os
import re
from dataclasses import replace
from pathlib import Path

import numpy as np

from diffbot.bench.figures import RESULTS, BenchSize, Figure, Ratio, cpu
from diffbot.closed_loop import STANDSTILL, run_closed_loop
from diffbot.compare import _run_one, load_compare_config
from diffbot.sim.scenario import load_scenario


def bench_closed_loop(size: BenchSize) -> tuple[list, list]:
    """Simulated seconds per CPU second of the paper scenario (lqr on the ekf, as ``sim``)."""
    scenario = load_scenario('paper')
    if size.sim_duration is not None:
        scenario = replace(scenario, duration=size.sim_duration)
    fig = Figure('Closed-loop simulation', 'paper scenario, lqr on ekf: simulated s per CPU s', 'x')
    for seed in range(1, size.sim_runs + 1):
        t0 = cpu()
        run = run_closed_loop(scenario, 'lqr', 'ekf', seed)
        fig.samples.append((STANDSTILL + float(run.rows[-1, 0])) / (cpu() - t0))
    return [fig], []


def bench_compare(size: BenchSize) -> tuple[list, list]:
    """The compare suite: its wall time as compare last recorded it, and an estimate from timing
    a sample of its runs here (CPU time per run x runs / cores)."""
    figures = []
    config = load_compare_config()
    jobs = [(s, c, e, 1) for s in config.scenarios for c in config.controllers for e in config.estimators]
    total = len(jobs) * config.seeds
    cores = os.cpu_count() or 1
    rng = np.random.default_rng(0)
    sample = [jobs[i] for i in rng.choice(len(jobs), size=min(size.compare_samples, len(jobs)), replace=False)]
    per_run = Figure('compare', 'one closed-loop run of the suite (sampled)', 's CPU',
                     note=', '.join('/'.join(map(str, j[:3])) for j in sample))
    for job in sample:
        t0 = cpu()
        _run_one(job)
        per_run.samples.append(cpu() - t0)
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
    if not path.exists():
        return None
    m = re.search(r'closed-loop runs in (\d+(?:\.\d+)?) s', path.read_text())
    return float(m.group(1)) / 60.0 if m else None
