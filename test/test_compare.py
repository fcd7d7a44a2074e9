"""compare's scheduling: every run of the suite exactly once, the long ones first, and results that
do not depend on which process ran what or in which order."""
import math

from diffbot.closed_loop import run_closed_loop, scenario_trajectory
from diffbot.compare import METRICS, CompareConfig, _run_one, run_suite, suite_jobs
from diffbot.sim.scenario import load_scenario


def _same(a: dict, b: dict) -> bool:
    """Equal metrics, bit for bit, NaN equal to NaN."""
    return a.keys() == b.keys() and all(
        a[k] == b[k] or (isinstance(a[k], float) and math.isnan(a[k]) and math.isnan(b[k])) for k in a)


def test_suite_jobs_hold_every_run_once_with_the_longest_scenarios_first():
    config = CompareConfig(scenarios=('straight', 'figure8', 'paper'), controllers=('lqr', 'pid'),
                           estimators=('ekf', 'truth'), seeds=3)
    jobs = suite_jobs(config)
    assert sorted(jobs) == sorted((s, c, e, seed) for s in config.scenarios for c in config.controllers
                                  for e in config.estimators for seed in (1, 2, 3))
    duration = {s: scenario_trajectory(load_scenario(s)).duration for s in config.scenarios}
    durations = [duration[job[0]] for job in jobs]
    assert durations == sorted(durations, reverse=True)
    assert len(set(durations)) == 3          # the three trajectories differ, so the order is tested


def test_run_suite_gives_each_cell_its_seeds_in_order_equal_to_runs_one_at_a_time():
    config = CompareConfig(scenarios=('straight',), controllers=('pid',),
                           estimators=('dead_reckoning', 'truth'), seeds=3)
    results = run_suite(config, workers=2)
    assert set(results) == {('straight', 'pid', 'dead_reckoning'), ('straight', 'pid', 'truth')}
    for cell, runs in results.items():
        assert len(runs) == 3
        for seed, run in enumerate(runs, 1):
            _, metrics, reason = _run_one((*cell, seed))
            assert _same(run, {**metrics, 'reason': reason}), (cell, seed)
    # The worker's cached scenario, trajectory and configurations give what a run from the
    # files gives.
    fresh = run_closed_loop(load_scenario('straight'), 'pid', 'dead_reckoning', seed=2)
    cached = results[('straight', 'pid', 'dead_reckoning')][1]
    assert _same({k: cached[k] for k in METRICS}, {k: fresh.metrics[k] for k in METRICS})
    # Different seeds are different runs (the seeds reach the simulator).
    dr = results[('straight', 'pid', 'dead_reckoning')]
    assert dr[0]['rms_cross_track'] != dr[1]['rms_cross_track']
