"""compare's scheduling: every run of the suite exactly once, the long ones first, and results that
do not depend on which process ran what or in which order."""
import math

from diffbot.closed_loop import run_closed_loop, scenario_trajectory
from diffbot.compare import (FAILED, METRICS, CompareConfig, failed_runs, run_job, run_suite, suite_inputs,
                             suite_jobs, write_report)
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
    inputs = suite_inputs(config)
    for cell, runs in results.items():
        assert len(runs) == 3
        for seed, run in enumerate(runs, 1):
            metrics, reason = run_job((*cell, seed), inputs)
            assert _same(run, {**metrics, 'reason': reason}), (cell, seed)
    # The worker's cached scenario, trajectory and configurations give what a run from the
    # files gives.
    fresh = run_closed_loop(load_scenario('straight'), 'pid', 'dead_reckoning', seed=2)
    cached = results[('straight', 'pid', 'dead_reckoning')][1]
    assert _same({k: cached[k] for k in METRICS}, {k: fresh.metrics[k] for k in METRICS})
    # Different seeds are different runs (the seeds reach the simulator).
    dr = results[('straight', 'pid', 'dead_reckoning')]
    assert dr[0]['rms_cross_track'] != dr[1]['rms_cross_track']


def test_a_run_that_fails_is_reported_with_its_error_and_the_others_are_kept(tmp_path):
    config = CompareConfig(scenarios=('straight',), controllers=('pid', 'no_such_controller'),
                           estimators=('truth',), seeds=2)
    results = run_suite(config, workers=2)
    assert [r['reason'] for r in results[('straight', 'pid', 'truth')]] == ['goal_reached'] * 2
    failed = results[('straight', 'no_such_controller', 'truth')]
    assert [r['reason'] for r in failed] == [FAILED] * 2
    assert all(math.isnan(r[k]) for r in failed for k in METRICS)
    assert failed_runs(results) == [(('straight', 'no_such_controller', 'truth'), seed, failed[0]['error'])
                                    for seed in (1, 2)]
    assert 'no_such_controller' in failed[0]['error']
    text = write_report(results, config, tmp_path / 'compare.md', 1.0, '2 processes')
    assert '## Failed runs' in text
    assert f'| straight | no_such_controller | truth | 2 | {failed[0]["error"]} |' in text
    assert '| no_such_controller | nan +- nan (nan, 2 failed) |' in text
