"""scripts/record_bags.py end to end: one short scenario recorded from a real ROS graph.

The script starts its own roscore on a free port, the simulated plant, ``rosbag record`` and the
command script, and shuts them down; the bag it leaves must be what bags/ holds: indexed and
readable by the real ``rosbag info`` and by the offline replay, every plant topic present, at
most 2 MB, with /cmd_vel following the scenario's command script. ``slip`` is the shortest
scenario (9 s of simulated time, under 5 s of wall time at twice real time, plus start-up).
"""
import subprocess
import sys

import pytest
import yaml

from diffbot.bag import read_bag
from diffbot.config import CONFIG_DIR, load_yaml
from diffbot.estimation.records import COMMAND
from diffbot.replay import run_replay
from diffbot.sim.scenario import load_scenario
from rosgraph_helpers import REPO, ros_environment

SCENARIO = 'slip'
PLANT_TOPICS = {'/joint_states', '/imu/data', '/cmd_vel', '/ground_truth/odom', '/tf_static'}
MAX_BAG_BYTES = 2_000_000
CLOCK_START = float(load_yaml(CONFIG_DIR / 'ros.yaml')['plant']['clock_start'])
#: s of simulated time a command may take from the script to the recorder: the plant's command
#: guard stops the wheels after 0.5 s without one, so a later command would be a failed run.
COMMAND_LATENCY = 0.5
#: s, one /clock period (plant.loop_rate 100 Hz): rosbag stamps a message with the newest /clock
#: it has received, which on a loaded machine can be a tick behind the clock the script
#: published at (CI: the step of t = 1.0 s recorded at 0.99 s).
CLOCK_TICK = 1.0 / float(load_yaml(CONFIG_DIR / 'ros.yaml')['plant']['loop_rate'])


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    out = tmp_path_factory.mktemp('bags')
    proc = subprocess.run([sys.executable, str(REPO / 'scripts' / 'record_bags.py'), SCENARIO,
                           '--out', str(out)], cwd=REPO, env=ros_environment(),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return out / f'{SCENARIO}.bag'


def test_recorded_bag_is_indexed_and_complete_for_rosbag_info(recorded):
    proc = subprocess.run(['rosbag', 'info', '--yaml', str(recorded)], env=ros_environment(),
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    info = yaml.safe_load(proc.stdout)
    assert info['indexed'] is True
    assert {t['topic'] for t in info['topics']} == PLANT_TOPICS
    assert all(t['messages'] >= 1 for t in info['topics'])
    # the whole scenario, from the plant's first readings to the script's end
    assert info['duration'] >= load_scenario(SCENARIO).duration - COMMAND_LATENCY


def test_recorded_bag_is_at_most_2_mb(recorded):
    assert recorded.stat().st_size <= MAX_BAG_BYTES


def test_recorded_bag_replays_offline_through_the_ekf(recorded):
    result = run_replay(recorded, ['ekf'])
    assert result.error is None, result.error
    assert result.metrics['ekf']['estimates'] > 1000
    assert result.metrics['ekf']['samples'] > 1000     # estimates compared with the ground truth


def test_recorded_cmd_vel_follows_the_scenarios_command_script(recorded):
    # Each command the recorder got at simulated time t is a script step in force at some time in
    # [t - COMMAND_LATENCY, t + CLOCK_TICK]; and every step of the script reached the bag.
    scenario = load_scenario(SCENARIO)
    steps = [(s.t, (s.v, s.omega)) for s in scenario.commands]

    def in_force(t):
        current = (0.0, 0.0)
        for t_step, twist in steps:
            if t_step <= t:
                current = twist
        return current

    data = read_bag(recorded)
    is_command = data.readings['kind'] == COMMAND
    commands = [(t - CLOCK_START, (v, omega)) for t, v, omega in zip(
        data.bag_time[is_command].tolist(), data.readings['v'][is_command].tolist(),
        data.readings['omega'][is_command].tolist())]
    assert commands
    for t, twist in commands:
        window = [t - COMMAND_LATENCY + k * 0.01
                  for k in range(int(round((COMMAND_LATENCY + CLOCK_TICK) / 0.01)) + 1)]
        assert any(in_force(tau) == twist for tau in window), (t, twist)
    assert {twist for _, twist in steps} <= {twist for _, twist in commands}


# ----------------------------------------------------------------------------- the command script
def test_command_script_holds_each_step_until_the_next_and_is_zero_before_the_first():
    from diffbot.ros.command_script_node import CommandScript
    from diffbot.sim.scenario import TwistStep
    script = CommandScript([TwistStep(1.0, 0.1, 0.0), TwistStep(4.0, 0.0, 0.5)], track_width=0.151)
    assert (script.at(0.5).v, script.at(0.5).omega) == (0.0, 0.0)
    assert (script.at(1.0).v, script.at(3.99).v) == (0.1, 0.1)
    assert (script.at(4.0).omega, script.at(100.0).omega) == (0.5, 0.5)
    assert script.first_motion() == 1.0
    times = script.publish_times(5.0, 20.0)
    assert times[0] == 0.0 and times[-1] == 5.0 and len(times) == 101
    assert max(b - a for a, b in zip(times, times[1:])) <= 1.0 / 20.0 + 1e-12


def test_command_script_turns_wheel_steps_into_the_twist_the_guard_turns_back():
    # The plant's command guard turns cmd_vel into wheel speeds with wheels_from_body over the
    # geometric track; the script's body_from_wheels over the same track is its exact inverse.
    from diffbot.kinematics import wheels_from_body
    from diffbot.ros.command_script_node import CommandScript
    from diffbot.sim.scenario import WheelStep
    track = 0.151
    cmd = CommandScript([WheelStep(0.0, 0.1, 0.25)], track).at(1.0)
    v_right, v_left = wheels_from_body(cmd.v, cmd.omega, track)
    assert v_left == pytest.approx(0.1, abs=1e-12) and v_right == pytest.approx(0.25, abs=1e-12)
