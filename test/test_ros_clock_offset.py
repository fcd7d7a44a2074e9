"""The robot's clock off the laptop's: the robot is held still, and every laptop node says why.

The two namespaces of test_ros_two_hosts.py, the robot's side (plant.launch, the simulated plant
on the wall clock: sim:=true use_sim_time:=false, as the hardware plant runs) under libfaketime
with its clock shifted by OFFSETS, the master and controller.launch on the true clock. For each
offset, on the laptop:
- both estimators and the controller report 'clock offset' at ERROR on /diagnostics, with the
  offset they measured (this clock minus the robot's, plus the smallest latency: so -offset plus
  between 0 and LATENCY s) and a sentence that says which way, and to install chrony;
- the controller's status says it holds because the clocks disagree (not that the estimate is
  old), and its log says so;
- nothing drives: every /cmd_vel the laptop sends is zero, and the robot's ground truth does
  not move by more than STILL from where it was placed.
The plant's own clock shifts its stamps, its command timeout and its ground truth alike, so
what the laptop sees is what a robot with a wrong clock gives it.
"""
import re
import time

import numpy as np
import pytest

from diffbot.ros.launcher import RosLaunch
import reliability_probe as probe
from rosgraph_helpers import faketime, kill_in_netns, ros_environment, two_hosts

pytestmark = pytest.mark.ros

OFFSETS = (0.3, -0.3, 2.0, -2.0)     # s, the robot's clock minus the laptop's
LATENCY = 0.1                        # s the measured offset may read high by (link, sensor, a loaded
                                     # machine's estimator and simulated plant: 7-17 ms measured)
STILL = 0.001                        # m the held robot may move
HOLD_FOR = 5.0                       # s of wall time watched once the controller holds
CLOCK_HOLD = "holding: the robot's clock and this computer's disagree"
NODES = ('/robot_state_estimate/ekf', '/robot_state_estimate/dead_reckoning', '/robot_controller/lqr_DR')


def held_run(hosts, tmp, offset, record):
    """Both sides for one offset until the controller has held for HOLD_FOR s; the wall time
    span of the run and the laptop's output."""
    started = time.time()
    plant = RosLaunch('plant.launch', {'sim': True, 'use_sim_time': False},
                      faketime(hosts.robot_env, offset), tmp / f'plant{offset:+g}.log', netns=hosts.robot_ns)
    controller = RosLaunch('controller.launch', {'sim': False}, hosts.laptop_env,
                           tmp / f'controller{offset:+g}.log', netns=hosts.laptop_ns)
    try:
        probe.wait_for(lambda: probe.status_after(record, started, CLOCK_HOLD), 90.0,
                       f'the controller to hold with the robot {offset:+g} s off', alive=[plant, controller])
        time.sleep(HOLD_FOR)
        return (started, time.time()), controller.output()
    finally:
        controller.stop()
        plant.stop(grace=2.0)           # its nodes do not end under libfaketime (rosgraph_helpers.faketime)
        kill_in_netns(hosts.robot_ns)


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    ros_environment()
    tmp = tmp_path_factory.mktemp('clock_offset')
    record = tmp / 'laptop.jsonl'
    out = {}
    with two_hosts(tmp, '10.232.2') as hosts:
        recorder = probe.start('record', [record, '/robot_controller/status:string', '/diagnostics:diag',
                                          '/ground_truth/odom:odom', '/cmd_vel:twist'],
                               hosts.laptop_env, tmp / 'probe.log', netns=hosts.laptop_ns)
        try:
            for offset in OFFSETS:
                out[offset] = held_run(hosts, tmp, offset, record)
        finally:
            recorder.stop()
    return record, out


def within(records, span):
    return [r for r in records if span[0] <= r['wall'] <= span[1]]


@pytest.mark.parametrize('offset', OFFSETS)
def test_the_laptop_nodes_measure_the_offset_and_report_an_error_that_says_to_synchronise(runs, offset):
    record, out = runs
    span, _ = out[offset]
    side = 'ahead of' if offset > 0 else 'behind'
    for node in NODES:
        reports = within(probe.statuses(record, f'{node}: clock offset'), span)
        assert reports, f'{node} reported no clock offset'
        last = reports[-1]
        measured = float(last['values']['offset_s'])
        print(f'\nrobot {offset:+g} s: {node} measured {measured:+.4f} s ({last["message"][:60]}...)')
        assert last['level'] == 2, last
        assert 0.0 <= measured + offset <= LATENCY, (node, measured)
        said = re.search(r'stamped ([0-9.]+) s (ahead of|behind) this computer\'s clock', last['message'])
        assert said and said.group(2) == side and float(said.group(1)) == pytest.approx(abs(measured), abs=6e-4)
        assert 'install chrony' in last['message'] and 'the controller holds the robot still' in last['message']


@pytest.mark.parametrize('offset', OFFSETS)
def test_the_robot_is_held_still_and_the_controller_says_it_is_the_clocks(runs, offset):
    record, out = runs
    span, log = out[offset]
    statuses = [r['data'] for r in within(probe.records(record, '/robot_controller/status'), span)]
    side = 'ahead of' if offset > 0 else 'behind'
    said = f"{CLOCK_HOLD}: the robot's clock is about {abs(offset):.1f} s {side} this computer's"
    assert any(s.startswith(said) for s in statuses), statuses
    assert not any(s in ('running',) or s.startswith('done') for s in statuses), statuses
    commands = within(probe.records(record, '/cmd_vel'), span)
    assert commands and all(c['v'] == 0.0 and c['omega'] == 0.0 for c in commands)
    truth = np.array([(r['x'], r['y']) for r in within(probe.records(record, '/ground_truth/odom'), span)])
    assert len(truth) > 100
    moved = np.max(np.hypot(*(truth - truth[0]).T))
    print(f'\nrobot {offset:+g} s: held; {len(commands)} zero commands, moved {1e3 * moved:.2f} mm')
    assert moved <= STILL
    assert 'by more than 0.25 s an estimate' in log and 'install chrony' in log
    assert 'the pose estimate is' not in log        # the old, misleading explanation
