"""Closed loop through the simulator (no ROS): the paper's trajectory with each controller."""
import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from diffbot.closed_loop import REFERENCE_HEADER, RUN_HEADER, run_closed_loop
from diffbot.sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
COL = {name: i for i, name in enumerate(RUN_HEADER)}


@pytest.fixture(scope='module')
def paper():
    return load_scenario('paper')


def test_lqr_with_ekf_completes_the_paper_trajectory(paper):
    run = run_closed_loop(paper, 'lqr', 'ekf')
    assert run.reason == 'goal_reached'
    assert run.metrics['final_distance_to_goal'] < 0.05
    assert run.metrics['rms_cross_track'] < 0.02


@pytest.mark.parametrize('controller', ['lqr', 'lqr_paper', 'pid', 'pure_pursuit'])
def test_every_controller_stops_at_the_end_and_stays_stopped(paper, controller):
    run = run_closed_loop(paper, controller, 'truth')
    assert run.reason == 'goal_reached'
    t_done = run.metrics['completion_time']
    after = run.rows[run.rows[:, COL['t']] >= t_done]
    assert len(after) >= 10
    assert np.all(after[:, COL['v_cmd']] == 0.0) and np.all(after[:, COL['omega_cmd']] == 0.0)
    # The wheels coast to a stop within a few tenths of a second: the last half second is still.
    last = after[after[:, COL['t']] >= after[-1, COL['t']] - 0.5]
    assert np.all(np.abs(last[:, [COL['v_left'], COL['v_right']]]) < 0.005)


def test_lqr_beats_pid_in_cross_track_error_over_seeds(paper):
    seeds = range(1, 5)
    def mean_rms(controller, estimator):
        return np.mean([run_closed_loop(paper, controller, estimator, seed=s).metrics['rms_cross_track']
                        for s in seeds])
    assert mean_rms('lqr', 'truth') < mean_rms('pid', 'truth')
    assert mean_rms('lqr', 'ekf') < mean_rms('pid', 'ekf')


def test_ekf_beats_dead_reckoning_in_closed_loop(paper):
    ekf = run_closed_loop(paper, 'pid', 'ekf').metrics
    dr = run_closed_loop(paper, 'pid', 'dead_reckoning').metrics
    # 8 % turn scrub bends dead reckoning's idea of the path; the gyro keeps the EKF's heading.
    assert ekf['rms_cross_track'] < dr['rms_cross_track'] / 2


def test_open_loop_scenario_drives_the_paper_trajectory_with_its_disturbances():
    run = run_closed_loop(load_scenario('slip'), 'lqr', 'ekf')
    assert run.reason == 'goal_reached' and run.metrics['final_distance_to_goal'] < 0.05


def test_sim_cli_writes_the_contract_files(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT / 'src'))
    r = subprocess.run([sys.executable, '-m', 'diffbot', 'sim', '--controller', 'pid', '--estimator', 'ekf',
                        '--waypoints', '0,0 0.5,0 1,0.3', '--seed', '3', '--out', str(tmp_path)],
                       capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    with open(tmp_path / 'run.csv') as f:
        assert next(csv.reader(f)) == RUN_HEADER
    with open(tmp_path / 'reference.csv') as f:
        rows = list(csv.reader(f))
    assert rows[0] == REFERENCE_HEADER
    s = np.array([float(row[0]) for row in rows[1:]])
    assert np.allclose(np.diff(s)[:-1], 0.01)
    metrics = json.loads((tmp_path / 'metrics.json').read_text())
    assert metrics['seed'] == 3 and metrics['reason'] == 'goal_reached'
    for key in ('rms_cross_track', 'max_cross_track', 'final_distance_to_goal', 'completion_time',
                'control_effort', 'estimation_rmse'):
        assert key in metrics
    assert (tmp_path / 'run.png').stat().st_size > 10_000


def test_sim_cli_bad_input_is_one_line_exit_2(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT / 'src'))
    for args in (['--scenario', 'no_such_scenario'], ['--waypoints', '0,0 1,x']):
        r = subprocess.run([sys.executable, '-m', 'diffbot', 'sim', *args, '--out', str(tmp_path)],
                           capture_output=True, text=True, env=env, timeout=60)
        assert r.returncode == 2 and r.stderr.count('\n') == 1 and 'Traceback' not in r.stderr, r.stderr


def test_compare_runs_the_suite_and_writes_the_table(tmp_path):
    from diffbot.compare import CompareConfig, run_suite, write_report
    config = CompareConfig(scenarios=('straight',), controllers=('lqr', 'pid'), estimators=('ekf', 'truth'), seeds=2)
    results = run_suite(config, workers=2)
    assert set(results) == {('straight', c, e) for c in ('lqr', 'pid') for e in ('ekf', 'truth')}
    assert all(len(v) == 2 for v in results.values())
    text = write_report(results, config, tmp_path / 'compare.md', 1.0, 2)
    assert '| lqr |' in text and '+-' in text


@pytest.mark.parametrize('estimator', ['dead_reckoning', 'truth'])
def test_skipping_the_readings_an_estimator_does_not_use_leaves_the_run_unchanged(estimator, monkeypatch):
    import diffbot.closed_loop as closed_loop
    scenario = load_scenario('kidnap')
    skipped = run_closed_loop(scenario, 'pid', estimator, seed=3)
    monkeypatch.setitem(closed_loop.SENSORS_USED, estimator, ('encoders', 'imu'))
    everything = run_closed_loop(scenario, 'pid', estimator, seed=3)
    assert skipped.rows.tobytes() == everything.rows.tobytes()
    assert skipped.metrics == everything.metrics


def test_a_given_trajectory_excludes_waypoints(paper):
    from diffbot.closed_loop import scenario_trajectory
    with pytest.raises(ValueError, match='not both'):
        run_closed_loop(paper, 'pid', 'truth', trajectory=scenario_trajectory(paper), waypoints='0,0 1,0')
