"""The link between the robot and the laptop cut mid-trajectory, for 2 s and then for 200 s.

The two-namespace setup of test_ros_two_hosts.py: plant.launch (the simulated plant, in real
time on the wall clock) in the robot's namespace, the master and controller.launch in the
laptop's, joined by a veth pair whose robot end is set down and up again. A probe on each side
records what arrives there (reliability_probe.py: it resubscribes after a long loss,
as diffbot's nodes do): on the robot the plant's /diagnostics, its ground truth and the
/cmd_vel it receives; on the laptop the controller's status and commands.

For each cut:
- The plant commands zero wheel speed within its command timeout: its guard reports 'command
  timed out' with zero setpoints at most 0.5 s after the last command it received, which came
  before the cut; allowed on top: one 10 ms plant step and 0.15 s for the diagnostics to be
  published and for this machine's timer lateness (up to 0.11 s was measured, docs/ros.md).
- It never moves on a stale command: every guard status from the stop until the controller's
  first fresh command shows zero setpoints, and from 0.5 s after the stop (the wheel loops have
  braked the robot; what is left is a creep of a few mm/s dying out within about a second,
  3 mm in all measured) until that command the robot moves less than ROLL_OUT (5 mm) from where
  it was: driven at the trajectory's 0.2 m/s it would cover that in 25 ms. The commands the controller sent into the dead link arrive together when it
  returns: at most one computed before it noticed (it computes a command only from a new
  estimate), then the zeros of its hold; the plant drives only after the controller runs again.
- The run resumes after the link returns: the controller runs again and the plant drives
  again, within RESUME_AFTER_SHORT s after the 2 s cut (TCP retransmits by itself: its backoff
  after a 2 s silence is at most 1.6 s) and RESUME_AFTER_LONG s after the 200 s cut (the
  connections were dropped by then: the laptop's watchdogs find theirs gone within two 1 s
  checks and subscribe again; the controller, driving again, announces /cmd_vel to the master,
  which tells the plant to connect).
After the 200 s cut every subscriber that crosses the link is connected again (the estimators'
/joint_states and /imu/data by their watchdogs, the plant's /cmd_vel by the controller's
announcement or its own watchdog: it drives again), and the trajectory ends at its goal.
"""
import subprocess
import time

import numpy as np

import pytest

from diffbot.ros.launcher import Roscore, RosLaunch
from rosgraph_helpers import graph_environment, netns_pair, ros_environment
import reliability_probe as probe


pytestmark = pytest.mark.ros
PORT = 11311
SHORT_CUT, LONG_CUT = 2.0, 200.0
COMMAND_TIMEOUT = 0.5          # s, config/ros.yaml plant.command_guard.command_timeout
PLANT_STEP = 0.01              # s
LATENESS = 0.15                # s
SETTLE = 0.5                   # s for the stopped robot to come to rest
ROLL_OUT = 0.005               # m it may still creep after that
RESUME_AFTER_SHORT = 5.0       # s
RESUME_AFTER_LONG = 10.0       # s
GUARD = 'diffbot plant: command guard'
RESUBSCRIBED = 'no connection although the master lists a publisher; subscribing again'
ANNOUNCED = 'subscribers after the hold; announced again'


def veth(namespace: str) -> str:
    """The name of the veth device inside ``namespace``."""
    out = subprocess.run(['ip', '-n', namespace, '-o', 'link', 'show', 'type', 'veth'],
                         capture_output=True, text=True, check=True).stdout
    return out.split(':')[1].strip().split('@')[0]


def link(namespace: str, state: str) -> float:
    subprocess.run(['ip', '-n', namespace, 'link', 'set', 'dev', veth(namespace), state], check=True)
    return time.time()


def cut_report(robot, laptop, cut, restored):
    """What the probes saw around one cut (wall times, s)."""
    received = [r for r in probe.records(robot, '/cmd_vel') if r['wall'] < cut]
    guard = probe.statuses(robot, GUARD)
    stop = next(s for s in guard if s['wall'] > received[-1]['wall']
                and s['values'].get('reason') == 'command timed out')
    running = probe.status_after(laptop, restored, 'running')
    # the first command the controller computed again (from a fresh estimate), as it was sent
    fresh = next(r['wall'] for r in probe.records(laptop, '/cmd_vel')
                 if r['wall'] > restored and (r['v'] != 0.0 or r['omega'] != 0.0))
    truth = [r for r in probe.records(robot, '/ground_truth/odom')]
    moving_again = next((r['wall'] for r in truth if r['wall'] > fresh and abs(r['v']) > 1e-3), None)
    still = np.array([(r['x'], r['y']) for r in truth if stop['wall'] + SETTLE <= r['wall'] <= fresh])
    held = [s for s in guard if stop['wall'] <= s['wall'] <= fresh]
    return {'last_command': received[-1]['wall'], 'stop': stop, 'running': running['wall'],
            'fresh': fresh, 'moving_again': moving_again, 'still': still, 'held': held}


def test_link_cut_for_2_s_and_200_s_the_plant_stops_in_time_and_the_run_resumes(tmp_path):
    ros_environment()
    with netns_pair('10.231.8') as ((robot_ns, robot_ip), (laptop_ns, laptop_ip)):
        laptop_env = graph_environment(PORT, laptop_ip, tmp_path / 'laptop')
        robot_env = graph_environment(PORT, robot_ip, tmp_path / 'robot', master_ip=laptop_ip)
        robot, laptop = tmp_path / 'robot.jsonl', tmp_path / 'laptop.jsonl'
        core = Roscore(PORT, laptop_env, tmp_path / 'roscore.log', netns=laptop_ns)
        started = []
        try:
            core.wait_online()
            started += [probe.start('record', [robot, '/diagnostics:diag', '/ground_truth/odom:odom',
                                               '/cmd_vel:twist'], robot_env, tmp_path / 'probe_robot.log',
                                    netns=robot_ns),
                        probe.start('record', [laptop, '/robot_controller/status:string', '/cmd_vel:twist'],
                                    laptop_env, tmp_path / 'probe_laptop.log', netns=laptop_ns)]
            plant = RosLaunch('plant.launch', {'sim': True, 'use_sim_time': False}, robot_env,
                              tmp_path / 'plant.log', netns=robot_ns)
            controller = RosLaunch('controller.launch', {'sim': False}, laptop_env,
                                   tmp_path / 'controller.log', netns=laptop_ns)
            started += [plant, controller]
            alive = [plant, controller]
            probe.wait_for(lambda: probe.status_after(laptop, 0.0, 'running'), 90.0, 'the run', alive=alive)
            cuts = []
            for duration, resume_bound in ((SHORT_CUT, RESUME_AFTER_SHORT), (LONG_CUT, RESUME_AFTER_LONG)):
                time.sleep(3.0)
                cut = link(robot_ns, 'down')
                time.sleep(duration)
                restored = link(robot_ns, 'up')
                probe.wait_for(lambda: probe.status_after(laptop, restored, 'running'), 60.0,
                               f'the run after the {duration:g} s cut', alive=alive)
                cuts.append((duration, cut, restored, resume_bound))
            done = probe.wait_for(lambda: probe.status_after(laptop, restored, 'done'), 90.0,
                                  'the end of the run', alive=alive)
            outputs = plant.output() + controller.output()
        finally:
            for p in reversed(started):
                p.stop()
            core.stop()
    for duration, cut, restored, resume_bound in cuts:
        r = cut_report(robot, laptop, cut, restored)
        print(f'\n{duration:g} s cut: zero setpoint {r["stop"]["wall"] - cut:.3f} s after the cut, '
              f'{r["stop"]["wall"] - r["last_command"]:.3f} s after the last command received; '
              f'controller running {r["running"] - restored:.2f} s and the plant driving '
              f'{(r["moving_again"] or np.nan) - restored:.2f} s after the link returned; rolled '
              f'{1e3 * np.hypot(*(r["still"][-1] - r["still"][0])):.1f} mm while held')
        assert r['stop']['wall'] - r['last_command'] <= COMMAND_TIMEOUT + PLANT_STEP + LATENESS
        assert r['stop']['wall'] - cut <= COMMAND_TIMEOUT + PLANT_STEP + LATENESS
        assert float(r['stop']['values']['v_left_setpoint']) == 0.0 == float(r['stop']['values']['v_right_setpoint'])
        still = r['still']
        assert len(still) and np.hypot(*(still[-1] - still[0])) < ROLL_OUT
        assert all(float(s['values']['v_left_setpoint']) == 0.0 == float(s['values']['v_right_setpoint'])
                   for s in r['held'])
        assert r['running'] - restored <= resume_bound
        assert r['moving_again'] is not None and r['moving_again'] - restored <= resume_bound
    for topic in ('/joint_states', '/imu/data'):                # the laptop's watchdogs
        assert f'{topic}: {RESUBSCRIBED}' in outputs, topic
    # the plant's /cmd_vel: its watchdog, or the master told by the controller's announcement
    assert f'/cmd_vel: {RESUBSCRIBED}' in outputs or ANNOUNCED in outputs
    assert done['data'] in ('done: goal_reached', 'done: end_of_path'), done
