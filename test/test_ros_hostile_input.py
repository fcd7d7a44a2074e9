"""Hostile input to a running graph (issue 24, items 1, 3 and 4): one run of the simulated plant
on the wall clock (plant.launch sim:=true use_sim_time:=false) and controller.launch, the EKF
driving the paper trajectory, with, one after the other:

1. stamps from the future: a rogue node publishes ROGUE_FUTURE /imu/data messages over a second,
   copies of the genuine readings stamped AHEAD s after ROS time;
3. a paused estimator: the EKF node is SIGSTOPped for PAUSE s and SIGCONTed;
4. a flood: the rogue node publishes FLOOD plausible /imu/data messages in one second.

Asserted, for each: the estimate stays within CLOSE of the ground truth (or is reported not
usable), /diagnostics says what happened within REPORT_WITHIN s (the topic, the publishers),
the estimate is never started over, and at the end the controller reports the goal reached
only with the ground truth within CLOSE of the goal.

A second run, of sim.launch (on /clock): readings dropped. Rogues publish STALE copies of the
IMU's and of the encoders' readings stamped a second in the past, within a second: the stamp
order drops them (older than what it released), more than a second's worth of each sensor's
readings, so the EKF reports its estimate lost (ERROR), and the controller, told so on
/diagnostics, ends the run as 'done: estimate_lost', never 'done: goal_reached'.
"""
import json
import math
import subprocess
import time

import numpy as np
import pytest

import reliability_probe as probe
from diffbot.ros.frames import compose, inverse
from diffbot.trajectory import load_trajectory
from test_ros_reliability_process import Graph, node_pid

pytestmark = pytest.mark.ros

EKF = '/robot_state_estimate/ekf'
IMU_STATUS = f'{EKF}: /imu/data'
ESTIMATE_STATUS = f'{EKF}: estimate'
ROGUE = '/rogue_imu'
ROGUE_FUTURE = 50            # messages, over a second
AHEAD = 10.0                 # s ahead of ROS time
PAUSE = 3.0                  # s of SIGSTOP
FLOOD = 5000                 # messages in a second
STALE = 1500                 # messages stamped a second behind, in a second
CLOSE = 0.05                 # m, the estimate to the ground truth, the truth to the goal
REPORT_WITHIN = 1.0          # s of wall time from the event to its report on /diagnostics
POSE_TIMEOUT = 0.5           # s, config/ros.yaml controller.pose_timeout
WARN, ERROR = 1, 2


def rogue(g, name, count, duration, ahead, topics=('/imu/data',)):
    """Run a rogue publisher of each of ``topics`` at once, to their end; the first one's first
    and last publication (wall time)."""
    outs = []
    for topic in topics:
        out = g.tmp / f'{name}{topic.replace("/", "_")}.json'
        p = probe.start('rogue', [topic, out, count, duration, ahead], g.env, g.tmp / f'{name}{topic.replace("/", "_")}.log')
        g.processes.append(p)
        outs.append((out, p))
    for out, p in outs:
        probe.wait_for(lambda: out.exists() and json.loads(out.read_text()), 60.0, f'the rogue ({name})', alive=[p])
    return json.loads(outs[0][0].read_text())


@pytest.fixture(scope='module')
def run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('hostile')
    with Graph(tmp) as g:
        probe_topics = ['/robot_pose_ekf:odom']
        g.processes.append(probe.start('record', [tmp / 'poses.jsonl', *probe_topics], g.env, tmp / 'poses.log'))
        plant = g.launch('plant.launch', {'sim': True, 'use_sim_time': False}, 'plant.log')
        launch = g.launch('controller.launch', {'sim': False}, 'launch.log')
        g.status_after(0.0, 'running', 120.0, alive=[plant, launch])
        time.sleep(2.0)
        future = rogue(g, 'future', ROGUE_FUTURE, 1.0, AHEAD)
        time.sleep(2.0)
        ekf = node_pid(launch, 'ekf')
        stopped = time.time()
        subprocess.run(['kill', '-STOP', str(ekf)], check=True)
        time.sleep(PAUSE)
        subprocess.run(['kill', '-CONT', str(ekf)], check=True)
        resumed = time.time()
        time.sleep(2.0)
        flood = rogue(g, 'flood', FLOOD, 1.0, 0.0)
        done = g.status_after(0.0, 'done', 120.0, alive=[plant, launch])
        time.sleep(1.5)
        output = launch.output()
    return {'out': g.out, 'poses': tmp / 'poses.jsonl', 'future': future, 'stopped': stopped,
            'resumed': resumed, 'flood': flood, 'done': done, 'output': output}


def errors(run, wall0=-math.inf, wall1=math.inf):
    """(wall time, distance m) of each EKF estimate received in [wall0, wall1) from the ground
    truth at its stamp (interpolated; both in odom)."""
    truth = probe.records(run['out'], '/ground_truth/odom')
    t = np.array([r['stamp'] for r in truth])
    x, y = np.array([r['x'] for r in truth]), np.array([r['y'] for r in truth])
    est = [r for r in probe.records(run['poses'], '/robot_pose_ekf') if wall0 <= r['wall'] < wall1
           and t[0] <= r['stamp'] <= t[-1]]
    return np.array([(r['wall'], math.hypot(r['x'] - np.interp(r['stamp'], t, x),
                                            r['y'] - np.interp(r['stamp'], t, y))) for r in est]).reshape(-1, 2)


def first_report(out, name, after, level, *words):
    """The first status ``name`` the probe recorded in ``out`` after wall time ``after`` at
    ``level`` or worse whose message holds every one of ``words``."""
    return next((s for s in probe.statuses(out, name) if s['wall'] > after and s['level'] >= level
                 and all(w in s['message'] for w in words)), None)


def counted(run, key):
    """The EKF's last reported count of ``key`` (its estimate status's rejected/...)."""
    last = probe.statuses(run['out'], ESTIMATE_STATUS)[-1]
    return int(last['values'].get(f'rejected/{key}', 0))


def test_stamps_from_the_future_are_rejected_counted_and_reported_with_their_publisher(run):
    start = run['future']['first']
    report = first_report(run['out'], IMU_STATUS, start, WARN, 'future', ROGUE)
    assert report is not None
    print(f"\nfuture: reported {report['wall'] - start:.2f} s after the first: {report['message'][:160]}")
    assert report['wall'] - start <= REPORT_WITHIN
    assert counted(run, 'imu/future') == ROGUE_FUTURE
    assert 'starting the estimate over' not in run['output']
    est = probe.statuses(run['out'], ESTIMATE_STATUS)[-1]
    assert est['values']['clock_resets'] == '0' and 'rejected/clock/jumped_back' not in est['values']
    offsets = [s for s in probe.statuses(run['out'], f'{EKF}: clock offset') if start <= s['wall'] <= start + 5.0]
    assert offsets and all(s['level'] < ERROR for s in offsets), offsets[-1]     # a forged stamp is no clock
    statuses = [r['data'] for r in probe.records(run['out'], '/robot_controller/status')]
    assert not [s for s in statuses if 'clock' in s], statuses
    e = errors(run, start, start + 2.0)
    print(f'future: estimate within {1000 * e[:, 1].max():.1f} mm of the truth')
    assert len(e) > 50 and e[:, 1].max() <= CLOSE


def test_two_publishers_of_the_imu_are_reported_naming_both(run):
    start = run['future']['first']
    report = first_report(run['out'], IMU_STATUS, start, WARN, 'publishers at once', ROGUE, '/plant')
    assert report is not None and report['wall'] - start <= REPORT_WITHIN


def test_a_paused_estimator_reads_its_backlog_in_stamp_order_and_says_so(run):
    stopped, resumed = run['stopped'], run['resumed']
    statuses = [r for r in probe.records(run['out'], '/robot_controller/status') if stopped < r['wall'] < resumed + 2.0]
    held = next((r for r in statuses if r['data'].startswith('holding: the pose estimate is older')), None)
    assert held is not None and held['wall'] - stopped <= POSE_TIMEOUT + 0.5
    assert any(r['data'] == 'running' and r['wall'] > held['wall'] for r in statuses)
    report = first_report(run['out'], ESTIMATE_STATUS, resumed, WARN, 'did not run for')
    assert report is not None
    print(f"\npause: reported {report['wall'] - resumed:.2f} s after SIGCONT: {report['message'][:160]}")
    assert report['wall'] - resumed <= REPORT_WITHIN
    before = [s for s in probe.statuses(run['out'], ESTIMATE_STATUS) if s['wall'] < stopped][-1]
    after = [s for s in probe.statuses(run['out'], ESTIMATE_STATUS) if s['wall'] < resumed + 3.0][-1]
    dropped = (int(after['values'].get('rejected/order/out_of_order', 0))
               - int(before['values'].get('rejected/order/out_of_order', 0)))
    print(f'pause: {dropped} readings dropped out of order across it')
    assert dropped <= 10              # 0 measured; 25 without the catch-up, 503 before it
    e = errors(run, resumed, resumed + 2.0)
    print(f'pause: estimate within {1000 * e[:, 1].max():.1f} mm of the truth after it')
    assert len(e) > 50 and e[:, 1].max() <= CLOSE


def test_a_flood_is_reported_and_the_estimate_stays_close_or_is_reported_unusable(run):
    start, end = run['flood']['first'], run['flood']['last']
    rate = FLOOD / max(end - start, 1e-3)
    report = first_report(run['out'], IMU_STATUS, start, WARN, 'flood')
    assert report is not None
    print(f"\nflood: {rate:.0f} Hz published, reported {report['wall'] - start:.2f} s after its start: "
          f"{report['message'][:200]}")
    assert report['wall'] - start <= REPORT_WITHIN
    assert first_report(run['out'], IMU_STATUS, start, WARN, 'publishers at once', ROGUE) is not None
    e = errors(run, start, end + 2.0)
    unusable = [s for s in probe.statuses(run['out'], ESTIMATE_STATUS) if start <= s['wall'] <= end + 2.0
                and s['level'] == ERROR]
    print(f'flood: estimate within {1000 * e[:, 1].max():.1f} mm of the truth')
    assert len(e) > 50 and (e[:, 1].max() <= CLOSE or unusable)


def test_the_goal_is_reported_reached_only_with_the_truth_at_the_goal(run):
    trajectory = load_trajectory()
    goal = compose(inverse(trajectory.start_pose()), trajectory.goal)      # in odom
    truth = probe.records(run['out'], '/ground_truth/odom')[-1]
    miss = math.hypot(truth['x'] - goal.x, truth['y'] - goal.y)
    print(f"\nend: {run['done']['data']}, the truth {1000 * miss:.1f} mm from the goal")
    if run['done']['data'] == 'done: goal_reached':
        assert miss <= CLOSE
    ends = [r['data'] for r in probe.records(run['out'], '/robot_controller/status') if r['data'].startswith('done')]
    assert ends == [run['done']['data']] and 'starting the trajectory over' not in run['output']
    e = errors(run)
    print(f'run: estimate within {1000 * e[:, 1].max():.1f} mm of the truth throughout')


def test_an_estimate_that_dropped_a_second_of_readings_is_reported_lost_and_never_ends_at_the_goal(tmp_path):
    with Graph(tmp_path) as g:
        launch = g.launch('sim.launch', {}, 'launch.log')
        g.status_after(0.0, 'running', 120.0, alive=[launch])
        time.sleep(2.0)
        stale = rogue(g, 'stale', STALE, 1.0, -1.0, topics=('/imu/data', '/joint_states'))
        done = g.status_after(0.0, 'done', 120.0, alive=[launch])
        output = launch.output()
    report = first_report(g.out, ESTIMATE_STATUS, stale['first'], ERROR, 'lost')
    assert report is not None and report['values']['estimate_lost'] == 'true'
    print(f"\nlost: reported {report['wall'] - stale['first']:.2f} s after the rogue's first: "
          f"{report['message'][:120]}; the run ended {done['data']!r}")
    assert report['wall'] - stale['first'] <= REPORT_WITHIN
    assert done['data'] == 'done: estimate_lost'
    assert 'the estimate was reported lost' in output
