"""Every controller on every estimator over a scenario suite and many seeds, in parallel: on this
machine's cores or on a dask cluster (diffbot.distributed), each closed-loop run one task.

The paper claims LQR with the EKF tracks "significantly" better than PID with dead reckoning; this
measures it. Results: docs/results/compare.md (mean +- std of each metric per cell) and plots.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Sequence

import numpy as np

from diffbot import config as cfg
from diffbot.distributed import LocalPool, TaskFailure

METRICS = ('rms_cross_track', 'max_cross_track', 'final_distance_to_goal', 'completion_time',
           'control_effort', 'estimation_rmse')
FAILED = 'failed'     # the end reason of a run that failed on each of its tries


@dataclass(frozen=True)
class CompareConfig:
    """config/compare.yaml: the suite."""
    scenarios: tuple = ('paper',)
    controllers: tuple = ('lqr', 'lqr_paper', 'pid', 'pure_pursuit')
    estimators: tuple = ('ekf', 'dead_reckoning', 'truth')
    seeds: int = 20

    def __post_init__(self):
        if self.seeds < 1:
            raise ValueError('seeds must be at least 1')


def load_compare_config(path=None) -> CompareConfig:
    path = cfg.CONFIG_DIR / 'compare.yaml' if path is None else path
    return cfg.from_mapping(CompareConfig, cfg.load_yaml(path), 'compare')


@lru_cache(maxsize=None)
def _scenario(name: str):
    from diffbot.sim.scenario import load_scenario
    return load_scenario(name)


@lru_cache(maxsize=None)
def _trajectory(name: str):
    """The trajectory scenario ``name`` drives, built once per process (runs only read it)."""
    from diffbot.closed_loop import scenario_trajectory
    return scenario_trajectory(_scenario(name))


@lru_cache(maxsize=None)
def _configs():
    """The control and estimation configurations, read once per process (both are frozen)."""
    from diffbot.control import load_control_config
    from diffbot.estimation import load_estimation_config
    return load_control_config(), load_estimation_config()


@dataclass(frozen=True)
class SuiteInputs:
    """What the runs of a suite read. scenarios: by name, (Scenario, its Trajectory);
    control, estimation: the ControlConfig and EstimationConfig every run uses."""
    scenarios: dict
    control: object
    estimation: object


def suite_inputs(config: CompareConfig) -> SuiteInputs:
    """The suite's scenarios, trajectories and configurations, from the files (config/)."""
    control, estimation = _configs()
    return SuiteInputs({s: (_scenario(s), _trajectory(s)) for s in config.scenarios}, control, estimation)


def run_job(job, inputs: SuiteInputs) -> tuple[dict, str]:
    """One closed-loop run of the suite, job = (scenario, controller, estimator, seed): its METRICS
    and why it ended."""
    from diffbot.closed_loop import run_closed_loop
    scenario, controller, estimator, seed = job
    spec, trajectory = inputs.scenarios[scenario]
    result = run_closed_loop(spec, controller, estimator, seed=seed, control_config=inputs.control,
                             estimation_config=inputs.estimation, trajectory=trajectory)
    return {k: result.metrics[k] for k in METRICS}, result.reason


def suite_jobs(config: CompareConfig) -> list[tuple[str, str, str, int]]:
    """Every (scenario, controller, estimator, seed) of the suite, the longest runs first.

    A run lasts about as long as its trajectory takes to drive, so ordering the scenarios by
    that duration puts the short runs last, where they fill the cores evenly until the end.
    """
    duration = {s: _trajectory(s).duration for s in config.scenarios}
    scenarios = sorted(config.scenarios, key=lambda s: -duration[s])
    return [(s, c, e, seed) for s in scenarios for c in config.controllers
            for e in config.estimators for seed in range(1, config.seeds + 1)]


def run_suite(config: CompareConfig, workers: int | None = None, progress=None, runner=None) -> dict:
    """{(scenario, controller, estimator): [metrics dict per seed, in seed order]}, each with the
    run's end reason; a run that failed (diffbot.distributed.TaskFailure) has NaN metrics,
    reason FAILED and its 'error'.

    The runs go one at a time to ``runner`` (diffbot.distributed; default: a LocalPool of
    ``workers`` processes, every core by default), each process taking the next run as soon as
    it is done with one; ``progress(done, total)`` is called as each run completes. What every
    run reads (SuiteInputs) is sent once to each process. The kernels are loaded before a local
    pool starts, so forked processes begin with them.
    """
    from diffbot.estimation.pipeline import compile_all
    from diffbot.sim import plant
    jobs = suite_jobs(config)
    inputs = suite_inputs(config)
    plant.compile_all()
    compile_all()
    runner = LocalPool(workers) if runner is None else runner
    by_seed: dict = {}
    for done, (i, outcome) in enumerate(runner.completed(run_job, jobs, inputs), 1):
        if isinstance(outcome, TaskFailure):
            by_seed[jobs[i]] = {**dict.fromkeys(METRICS, math.nan), 'reason': FAILED, 'error': outcome.error}
        else:
            metrics, reason = outcome
            by_seed[jobs[i]] = {**metrics, 'reason': reason}
        if progress is not None:
            progress(done, len(jobs))
    results: dict = {}
    for job in sorted(by_seed, key=lambda j: j[3]):
        results.setdefault(job[:3], []).append(by_seed[job])
    return results


def failed_runs(results: dict) -> list[tuple[tuple, int, str]]:
    """((scenario, controller, estimator), seed, error) of every run that failed."""
    return [(cell, seed, run['error']) for cell, runs in results.items()
            for seed, run in enumerate(runs, 1) if run['reason'] == FAILED]


def _stats(runs: Sequence[dict], key: str) -> tuple[float, float]:
    values = np.array([r[key] for r in runs], dtype=float)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return math.nan, math.nan
    return float(values.mean()), float(values.std())


def targets(results: dict, scenario: str = 'paper') -> list[tuple[str, float, float, bool]]:
    """The issue's targets on one scenario: (statement, measured ratio, bound, met)."""
    def rms(c, e):
        runs = results.get((scenario, c, e))
        return _stats(runs, 'rms_cross_track')[0] if runs else math.nan
    ours = rms('lqr', 'ekf')
    rows = [('lqr+ekf within 1.2x of lqr+truth (the floor set by estimation)', ours / rms('lqr', 'truth'), 1.2),
            ('lqr+ekf at most 1/2 of pid+dead_reckoning (the paper\'s baseline)', ours / rms('pid', 'dead_reckoning'), 0.5),
            ('lqr+ekf at most 1/2 of lqr_paper+ekf', ours / rms('lqr_paper', 'ekf'), 0.5),
            ('lqr+ekf below pid+ekf (the controller alone)', ours / rms('pid', 'ekf'), 1.0)]
    return [(text, ratio, bound, bool(ratio <= bound)) for text, ratio, bound in rows]


def write_report(results: dict, config: CompareConfig, out_md: Path, elapsed: float, where: str) -> str:
    """Markdown: a table per scenario (rows controllers, columns estimators), targets, the failed
    runs with their errors, figures. where: what ran the runs ('2 processes', ...)."""
    lines = ['# Controller x estimator comparison', '',
             f'Generated by `python -m diffbot compare`: {len(config.scenarios)} scenarios x '
             f'{len(config.controllers)} controllers x {len(config.estimators)} estimators x '
             f'{config.seeds} seeds = {sum(len(v) for v in results.values())} closed-loop runs in '
             f'{elapsed:.0f} s on {where}. Each cell: mean +- std over the seeds. '
             'Cross-track error is that of the true pose (ground truth), in cm.', '']
    lines += ['## Targets (paper scenario)', '', '| target | measured ratio | bound | met |', '|---|---|---|---|']
    for text, ratio, bound, met in targets(results):
        lines.append(f'| {text} | {ratio:.2f} | {bound:g} | {"yes" if met else "no"} |')
    for scenario in config.scenarios:
        lines += ['', f'## {scenario}', '', 'RMS cross-track error, cm (final distance to goal, cm)', '',
                  '| controller | ' + ' | '.join(config.estimators) + ' |',
                  '|---|' + '---|' * len(config.estimators)]
        for c in config.controllers:
            cells = []
            for e in config.estimators:
                runs = results.get((scenario, c, e), [])
                m, s = _stats(runs, 'rms_cross_track')
                f, _ = _stats(runs, 'final_distance_to_goal')
                failed = sum(r['reason'] == FAILED for r in runs)
                away = sum(r['reason'] not in ('goal_reached', FAILED) for r in runs)
                note = (f', {away}/{len(runs)} not at goal' if away else '') + (f', {failed} failed' if failed else '')
                cells.append(f'{m * 100:.2f} +- {s * 100:.2f} ({f * 100:.1f}{note})')
            lines.append(f'| {c} | ' + ' | '.join(cells) + ' |')
    failures = failed_runs(results)
    if failures:
        lines += ['', '## Failed runs', '', f'{len(failures)} runs failed twice (tried, then retried once); '
                  'the cells above are over the other seeds.', '',
                  '| scenario | controller | estimator | seed | error |', '|---|---|---|---|---|']
        lines += [f'| {s} | {c} | {e} | {seed} | {error.replace("|", "/")} |' for (s, c, e), seed, error in failures]
    text = '\n'.join(lines) + '\n'
    out_md.parent.mkdir(parents=True, exist_ok=True)
    out_md.write_text(text)
    return text


def plot_results(results: dict, config: CompareConfig, path: Path) -> None:
    """Grouped bars: RMS cross-track per controller and estimator, one panel per scenario."""
    from diffbot.plotting import figure
    n = len(config.scenarios)
    cols = min(n, 4)
    rows = math.ceil(n / cols)
    fig = figure(figsize=(4 * cols, 3.2 * rows))
    axes = fig.subplots(rows, cols, squeeze=False)
    width = 0.8 / len(config.estimators)
    x = np.arange(len(config.controllers))
    for ax, scenario in zip(axes.flat, config.scenarios):
        for i, e in enumerate(config.estimators):
            stats = [_stats(results.get((scenario, c, e), []), 'rms_cross_track') for c in config.controllers]
            ax.bar(x + i * width, [m * 100 for m, _ in stats], width, yerr=[s * 100 for _, s in stats], label=e)
        ax.set_xticks(x + width * (len(config.estimators) - 1) / 2)
        ax.set_xticklabels(config.controllers, rotation=20, fontsize=8)
        ax.set_yscale('log')
        ax.set_title(scenario)
        ax.set_ylabel('RMS cross-track (cm)')
        ax.grid(True, axis='y', alpha=0.3)
    for ax in list(axes.flat)[n:]:
        ax.axis('off')
    axes.flat[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
