"""Who may drive, and stalls, as a running system: the simulated plant provoked over /cmd_vel.

Each test runs its own roscore on a free port, ``plant.launch`` (the simulated plant on the wall
clock, so /diagnostics stamps compare with this process's clock) and a bag recorder, and drives
the plant with ``rostopic pub`` processes under chosen node names. Everything is stopped even
when a test fails; the assertions read the bag.

- Allow-list (/driver_a and /driver_b allowed): the plant follows /driver_a; /intruder's faster
  commands are ignored (the robot keeps /driver_a's speed) and reported (WARN naming it); when
  /driver_b joins, the two compete: ERROR, and the robot stops; when /driver_b falls silent,
  /driver_a drives again after the compete window.
- Stall: the simulator's wheel_stall blocks the left wheel while /driver_a drives: within the
  stall time (plus the time the wheel loop needs to raise the command past min_command) the
  plant reports an ERROR naming the left wheel and both motor commands are zero; after the
  cool-down, with the wheel free again, the robot drives on.
"""
import time
import xmlrpc.client

import numpy as np
import pytest

from diffbot.ros.launcher import Process, RosLaunch
from diffbot.plant.config import AllowListConfig, StallConfig
from diffbot.wheel_loop import WheelLoopConfig
from rosgraph_helpers import ros_environment, ros_graph

pytestmark = pytest.mark.ros

OK, WARN, ERROR = 0, 1, 2
STOPPED = 0.01           # m/s: at rest, allowing for the wheel loop's dither on quantised counts
SPEED = 0.1              # m/s commanded by the drivers
SETTLE = 1.5             # s for the robot to reach a commanded speed (guard ramp 2 m/s^2, loop)
START_TIMEOUT = 30.0     # s of wall time for a process to start on a loaded machine


def read_bag(path):
    """(truth rows (t, v), diagnostics rows (t, name, level, message, values)) from a bag."""
    from rosbags.rosbag1 import Reader
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS1_NOETIC)
    truth, diagnostics = [], []
    with Reader(path) as reader:
        for conn, _, raw in reader.messages():
            msg = store.deserialize_ros1(raw, conn.msgtype)
            t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            if conn.topic == '/ground_truth/odom':
                truth.append((t, msg.twist.twist.linear.x))
            elif conn.topic == '/diagnostics':
                for s in msg.status:
                    diagnostics.append((t, s.name, int(s.level), s.message,
                                        {kv.key: kv.value for kv in s.values}))
    return np.array(truth), diagnostics


def speeds(truth, t0, t1):
    return truth[(truth[:, 0] >= t0) & (truth[:, 0] <= t1), 1]


def simulated_seconds(truth, t0, t1):
    """Simulated seconds between stamps t0 < t1: the wall seconds less the stamps' skips ahead.

    When the loaded machine leaves the simulator more than its MAX_LAG behind, its stamps skip
    ahead to the present (plant_sim_node): a gap in the truth stream much longer than its period.
    """
    t = truth[(truth[:, 0] >= t0) & (truth[:, 0] <= t1), 0]
    gaps = np.diff(t)
    period = np.median(gaps)
    return (t1 - t0) - np.sum(gaps[gaps > period + 0.1] - period)


def statuses(diagnostics, name, t0=-np.inf, t1=np.inf):
    return [d for d in diagnostics if d[1] == name and t0 <= d[0] <= t1]


class Graph:
    """A roscore, plant.launch and a bag recorder; drivers are ``rostopic pub`` processes."""

    def __init__(self, tmp, env, launch_args):
        self.tmp, self.env = tmp, env
        self.bag = tmp / 'run.bag'
        self.processes = []
        try:
            self.plant = self._keep(RosLaunch('plant.launch', {'sim': True, 'use_sim_time': False,
                                                               **launch_args}, env, tmp / 'plant.log'))
            self.record = self._keep(Process(['rosbag', 'record', '-O', str(self.bag), '/diagnostics',
                                              '/ground_truth/odom', '__name:=record'], env,
                                             tmp / 'record.log'))
            self.wait_for(self.plant, 'simulated plant:')
            self.wait_until(lambda: self.listed('subscribers', '/diagnostics', '/record'), self.record)
        except BaseException:
            self.close()
            raise

    def _keep(self, process):
        self.processes.append(process)
        return process

    def wait_for(self, process, text):
        deadline = time.monotonic() + START_TIMEOUT
        while text not in process.output():
            assert process.running() and time.monotonic() < deadline, process.output()[-3000:]
            time.sleep(0.1)

    def driver(self, name, v):
        """A node /NAME publishing cmd_vel (v m/s) at 20 Hz; returns it once it publishes."""
        process = self._keep(Process(['rostopic', 'pub', '-r', '20', '/cmd_vel', 'geometry_msgs/Twist',
                                      f'{{linear: {{x: {v}}}}}', f'__name:={name}'], self.env,
                                     self.tmp / f'{name}.log'))
        self.wait_until(lambda: self.listed('publishers', '/cmd_vel', f'/{name}'), process)
        return process

    def wait_until(self, condition, process):
        deadline = time.monotonic() + START_TIMEOUT
        while not condition():
            assert process.running() and time.monotonic() < deadline, process.output()[-3000:]
            time.sleep(0.1)

    def listed(self, kind, topic, node):
        """Whether the master lists ``node`` among the publishers or subscribers of ``topic``."""
        master = xmlrpc.client.ServerProxy(self.env['ROS_MASTER_URI'])
        _, _, (publishers, subscribers, _) = master.getSystemState('/test')
        return node in dict(publishers if kind == 'publishers' else subscribers).get(topic, [])

    def close(self):
        for process in reversed(self.processes):
            process.stop()


@pytest.fixture
def graph(tmp_path):
    ros_environment()
    made = []

    def start(**launch_args):
        made.append(Graph(tmp_path, env, launch_args))
        return made[-1]

    with ros_graph(tmp_path) as env:
        try:
            yield start
        finally:
            for g in made:
                g.close()


def test_only_allowed_publishers_drive_and_two_competing_stop_the_robot(graph):
    window = AllowListConfig().compete_window
    g = graph(allowed_publishers='/driver_a,/driver_b', scenario='straight')
    g.driver('driver_a', SPEED)
    time.sleep(SETTLE + 1.0)
    t_intruder = time.time()
    g.driver('intruder', 3 * SPEED)
    time.sleep(SETTLE + 1.0)
    t_b = time.time()
    b = g.driver('driver_b', SPEED)
    time.sleep(SETTLE + 1.0)
    t_b_gone = time.time()            # its last command left within 50 ms before this
    b.stop()
    time.sleep(window + SETTLE + 1.0)
    t_end = time.time()
    g.close()
    truth, diagnostics = read_bag(g.bag)
    publishers = 'diffbot cmd_vel: publishers'

    # /driver_a alone, then with the intruder: the robot keeps /driver_a's speed
    assert speeds(truth, t_intruder - 1.0, t_intruder) == pytest.approx(SPEED, abs=0.02)
    assert speeds(truth, t_intruder, t_b).max() < SPEED + 0.02
    ignored = statuses(diagnostics, publishers, t_intruder, t_b)
    assert ignored and ignored[-1][2] == WARN and '/intruder' in ignored[-1][3]
    assert int(ignored[-1][4]['ignored//intruder']) > 10

    # /driver_b joins: refused, reported, stopped
    competing = [d for d in statuses(diagnostics, publishers, t_b, t_b_gone) if d[2] == ERROR]
    assert competing, 'no ERROR while two allowed publishers competed'
    t_competing = competing[0][0]
    assert '/driver_a' in competing[0][3] and '/driver_b' in competing[0][3]
    guard = statuses(diagnostics, 'diffbot plant: command guard', t_competing, t_competing + 0.05)
    assert any(d[4]['reason'] == 'competing publishers' for d in guard)   # by the next loop
    assert np.all(np.abs(speeds(truth, t_competing + 0.5, t_b_gone)) < STOPPED)

    # /driver_b gone: /driver_a drives again once the compete window has passed
    resumed = speeds(truth, t_b_gone + window + SETTLE, t_end)
    assert resumed.size and resumed.min() > SPEED - 0.02
    assert statuses(diagnostics, publishers, t_b_gone + window + SETTLE, t_end)[-1][2] == WARN  # intruder


def test_a_stalled_wheel_cuts_the_motors_and_reports_an_error(graph, tmp_path):
    stall = StallConfig()
    stall_at, stall_for = 3.0, 1.5                 # s of simulated time; freed before the cool-down ends
    scenario = tmp_path / 'stall.yaml'
    scenario.write_text(f'name: stall\nduration: 20.0\nseed: 3\ninitial_pose: [0.0, 0.0, 0.0]\n'
                        f'waypoints: [[0.0, 0.0], [5.0, 0.0]]\n'
                        f'disturbances:\n  - {{kind: wheel_stall, wheel: left, t: {stall_at}, '
                        f'duration: {stall_for}}}\n')
    g = graph(scenario=str(scenario), initial_pose='scenario')
    g.driver('driver_a', SPEED)
    time.sleep(stall_at + stall.time + stall.cooldown + SETTLE + 1.5)
    t_end = time.time()
    g.close()
    truth, diagnostics = read_bag(g.bag)
    # the stall's onset as the ground truth shows it: the blocked left wheel halves the speed
    # (stamps can skip ahead under load, so the onset is not clock_zero + stall_at)
    moving = truth[truth[:, 0] >= truth[0, 0] + SETTLE]
    t_stall = moving[moving[:, 1] < 0.75 * SPEED, 0][0]
    clock_zero = truth[0, 0] - 0.01               # the first truth: the first 10 ms step
    assert simulated_seconds(truth, clock_zero, t_stall) == pytest.approx(stall_at, abs=0.03)

    wheels = statuses(diagnostics, 'diffbot wheels')
    errors = [d for d in wheels if d[2] == ERROR]
    assert errors, 'no stall reported'
    t_error, _, _, message, values = errors[0]
    # The stall timer starts once the command passes min_command: the loop's rate limit raises
    # it by at most rate_limit x dt, from at least 0 (so within min_command / rate_limit s);
    # the detection comes at an encoder reading (10 ms) and is published at the next loop.
    rise = stall.min_command / WheelLoopConfig().rate_limit
    assert stall.time - 0.03 <= simulated_seconds(truth, t_stall, t_error) <= stall.time + rise + 0.03
    assert 'left wheel stalled' in message and 'cut' in message
    cut = [d for d in wheels if t_error + 0.02 <= d[0] <= t_error + stall.cooldown - 0.1]
    assert cut and all(float(d[4]['command_left']) == float(d[4]['command_right']) == 0.0 for d in cut)
    assert all(d[2] == ERROR for d in cut)
    guard = statuses(diagnostics, 'diffbot plant: command guard', t_error, t_error + 0.05)
    assert any(d[4]['reason'] == 'wheel stalled' and d[2] == ERROR for d in guard)  # the next loop

    # after the cool-down (the wheel freed meanwhile) the next command drives again
    after = t_error + stall.cooldown + SETTLE
    assert speeds(truth, after, t_end).min() > SPEED - 0.02
    assert wheels[-1][2] in (OK, WARN) and wheels[-1][4]['stalls_left'] == '1'
