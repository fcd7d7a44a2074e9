"""Process faults in a running graph: the controller killed, the plant killed, the master
restarted. Each test has its own master; the simulated plant runs in real time on /clock.

- The controller SIGKILLed mid-run: the plant's guard stops the wheels within its command
  timeout (0.5 s of plant time after the last command, plus one 10 ms plant step and the
  delivery of the diagnostics); roslaunch starts it again (controller.launch respawn:=true), it
  resumes from its saved progress and the run ends at the goal.
- The plant SIGKILLed mid-run: /clock stops with it, so the controller side sees its ROS clock
  stand still; within diagnostics.clock_stall (2 s of wall time) plus a check (0.1 s) it holds
  (zero commands), reports ERROR on /diagnostics and in its status, and the estimators report
  their sensors silent. A new plant starts the clock over: the estimators start afresh, the
  controller starts the trajectory over and reaches the goal.
- The master restarted (roscore stopped and started again on the same port): the nodes keep
  their connections, but the new master knows none of them, so nothing could reconnect after
  another fault. The controller notices within two checks (1 s each, plus the new master's
  start), holds the robot still and says to restart the launch files; the plant stops.
"""
import subprocess
import time
from pathlib import Path

import numpy as np

import pytest

from diffbot.ros.launcher import Roscore, RosLaunch
from rosgraph_helpers import free_port, graph_environment, ros_environment
import reliability_probe as probe


pytestmark = pytest.mark.ros
TOPICS = ['/robot_controller/status:string', '/cmd_vel:twist', '/diagnostics:diag',
          '/ground_truth/odom:odom']
GUARD = 'diffbot plant: command guard'
CONTROL = '/robot_controller/lqr_DR: control'
COMMAND_TIMEOUT = 0.5       # s, config/ros.yaml plant.command_guard.command_timeout
PLANT_STEP = 0.01           # s, 1 / plant.loop_rate
CLOCK_STALL = 2.0           # s of wall time, DiagnosticsConfig.clock_stall
GOAL = ('done: goal_reached', 'done: end_of_path')


class Graph:
    """A master, the probe and launch files, all stopped at the end (also on failure)."""

    def __init__(self, tmp):
        ros_environment()
        self.tmp = tmp
        self.port = free_port()
        self.env = graph_environment(self.port, '127.0.0.1', tmp / 'ros_home')
        self.out = tmp / 'probe.jsonl'
        self.processes = []
        self.core = None

    def __enter__(self):
        self.start_master('roscore.log')
        self.processes.append(probe.start('record', [self.out, *TOPICS], self.env, self.tmp / 'probe.log'))
        return self

    def start_master(self, log):
        self.core = Roscore(self.port, self.env, self.tmp / log)
        self.core.wait_online()

    def launch(self, name, args, log):
        launch = RosLaunch(name, args, self.env, self.tmp / log)
        self.processes.append(launch)
        return launch

    def __exit__(self, *exc):
        for p in reversed(self.processes):
            p.stop()
        self.core.stop()

    def status_after(self, wall, prefix, timeout, alive=()):
        return probe.wait_for(lambda: probe.status_after(self.out, wall, prefix), timeout,
                              f'controller status {prefix!r}', alive=alive)


def node_pid(launch: RosLaunch, name: str) -> int:
    """The pid of the node ``__name:=name`` that this launch started."""
    children = Path(f'/proc/{launch.proc.pid}/task/{launch.proc.pid}/children').read_text().split()
    pids = [int(pid) for pid in children
            if f'__name:={name}'.encode() in Path(f'/proc/{pid}/cmdline').read_bytes().split(b'\0')]
    assert len(pids) == 1, children
    return pids[0]


def truth_speeds(out, wall0=-np.inf, wall1=np.inf):
    recs = [r for r in probe.records(out, '/ground_truth/odom') if wall0 <= r['wall'] < wall1]
    return np.array([[r['wall'], r['v'], r['omega']] for r in recs]).reshape(-1, 3)


def guard_timeout_after(out, ros_time):
    """The first plant guard status 'command timed out' stamped after ROS time ``ros_time``."""
    return next((s for s in probe.statuses(out, GUARD)
                 if s['stamp'] > ros_time and s['values'].get('reason') == 'command timed out'), None)


def test_controller_killed_the_plant_stops_in_its_timeout_and_the_respawned_one_finishes(tmp_path):
    with Graph(tmp_path) as g:
        launch = g.launch('sim.launch', {'respawn': True}, 'launch.log')
        running = g.status_after(0.0, 'running', 90.0, alive=[launch])
        time.sleep(3.0)
        killed_at = time.time()
        subprocess.run(['kill', '-KILL', str(node_pid(launch, 'lqr_DR'))], check=True)
        g.status_after(killed_at + 0.5, 'running', 60.0, alive=[launch])
        done = g.status_after(killed_at, 'done', 90.0, alive=[launch])
        output = launch.output()
    commands = [r for r in probe.records(g.out, '/cmd_vel') if r['wall'] < killed_at]
    seen_last = commands[-1]['clock']           # the probe's clock at the last command it saw
    stop = guard_timeout_after(g.out, seen_last)
    assert stop is not None
    # The plant's own age of the command it timed out on: the probe, loaded, can get the
    # controller's last command after the kill and so miss it (CI: 0.55 s = 0.5 + 1/20 s).
    age = float(stop['values']['command_age'])
    assert stop['stamp'] - age >= seen_last - 2 * PLANT_STEP
    assert age <= COMMAND_TIMEOUT + PLANT_STEP + 0.02
    assert float(stop['values']['v_left_setpoint']) == 0.0 == float(stop['values']['v_right_setpoint'])
    assert 'resuming the trajectory at' in output
    assert done['data'] in GOAL
    assert running['wall'] < killed_at


def test_plant_killed_the_controller_side_holds_and_reports_and_resumes_on_a_new_plant(tmp_path):
    with Graph(tmp_path) as g:
        controller = g.launch('controller.launch', {'sim': True}, 'controller.log')
        plant = g.launch('plant.launch', {'sim': True}, 'plant.log')
        g.status_after(0.0, 'running', 90.0, alive=[controller, plant])
        time.sleep(3.0)
        killed_at = time.time()
        subprocess.run(['kill', '-KILL', str(node_pid(plant, 'plant'))], check=True)
        holding = g.status_after(killed_at, 'holding: the ROS clock has stopped', 30.0,
                                 alive=[controller])
        time.sleep(2.0)
        assert plant.wait(20.0) is not None          # the plant was required: its launch ends
        restarted_at = time.time()
        plant = g.launch('plant.launch', {'sim': True}, 'plant2.log')
        resumed = g.status_after(restarted_at, 'running', 60.0, alive=[controller, plant])
        done = g.status_after(restarted_at, 'done', 90.0, alive=[controller, plant])
        output = controller.output()
    assert holding['wall'] - killed_at <= CLOCK_STALL + 0.5
    while_gone = [r for r in probe.records(g.out, '/cmd_vel') if holding['wall'] <= r['wall'] < restarted_at]
    assert while_gone and all(r['v'] == 0.0 and r['omega'] == 0.0 for r in while_gone)
    control = [s for s in probe.statuses(g.out, CONTROL) if killed_at < s['wall'] < restarted_at]
    assert any(s['level'] == 2 and '/clock' in s['message'] for s in control)
    sensors = [s for s in probe.statuses(g.out, '/robot_state_estimate/ekf: /joint_states')
               if holding['wall'] < s['wall'] < restarted_at]
    assert any(s['level'] == 2 and 'no /joint_states reading for' in s['message'] for s in sensors)
    assert 'starting the estimate over' in output and 'starting the trajectory over' in output
    assert resumed['wall'] > restarted_at and done['data'] in GOAL


def test_master_restarted_the_robot_is_held_still_and_told_to_restart(tmp_path):
    with Graph(tmp_path) as g:
        launch = g.launch('sim.launch', {}, 'launch.log')
        g.status_after(0.0, 'running', 90.0, alive=[launch])
        time.sleep(3.0)
        stopped_at = time.time()
        g.core.stop()
        starting_at = time.time()       # the controller may see the new master before it is
        g.start_master('roscore2.log')  # found online here, so the status is looked for from
        restarted_at = time.time()      # the start of the restart
        held = g.status_after(starting_at, 'holding: the ROS master', 30.0, alive=[launch])
        time.sleep(2.0)
        output = launch.output()
    assert 'was restarted' in held['data'] and 'start them again' in held['data']
    assert held['wall'] - restarted_at <= 3.0
    assert 'stop both launch files and start them again' in output
    after = [r for r in probe.records(g.out, '/cmd_vel') if r['wall'] > held['wall']]
    assert after and all(r['v'] == 0.0 and r['omega'] == 0.0 for r in after)
    # Held means not driving: a second after the stop the wheel-speed loop's unwinding integral
    # may still creep the robot at a few mm/s (it drives at 100-200 mm/s), never more.
    moving = truth_speeds(g.out, held['wall'] + 1.0)
    assert len(moving) and np.all(np.abs(moving[:, 1]) < 5e-3)
    assert stopped_at < restarted_at
