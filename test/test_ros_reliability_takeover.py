"""A node started under the driving controller's name, in a running graph (issue 24, item 2).

The plant (plant.launch sim:=true, on the wall clock) obeys only /robot_controller/lqr_DR
(allowed_publishers); controller.launch drives the paper trajectory. A rogue
``rostopic pub /cmd_vel ... __name:=lqr_DR __ns:=/robot_controller`` then starts: the master shuts
the real controller down (same name), and controller.launch ends with it (the controller is
required). The rogue's commands reach the plant under the allowed name, over another connection.

Asserted: the plant refuses them and holds the robot still (the ground truth stops and stays
stopped while the rogue publishes 0.5 m/s for 5 s); /diagnostics says so with an ERROR naming the
old and the new address (each the TCPROS address its node gives for /cmd_vel) within 1 s of the
rogue's first command; once the rogue is gone and cmd_vel has paused for the takeover window,
a controller started again drives (a new run), and the plant says it obeys it at its new address.
"""
import time
import xmlrpc.client

import numpy as np
import pytest

from diffbot.plant.config import AllowListConfig
from diffbot.ros.launcher import Process
import reliability_probe as probe
from test_ros_reliability_process import Graph      # a master, the probe of its TOPICS, launches

pytestmark = pytest.mark.ros

CONTROLLER = '/robot_controller/lqr_DR'
PUBLISHERS = 'diffbot cmd_vel: publishers'
GUARD = 'diffbot plant: command guard'
ROGUE_SPEED = 0.5           # m/s, what the rogue commands (the controller's paper run: <= 0.2)
ROGUE_TIME = 5.0            # s of wall time the rogue publishes
STOPPED = 0.01              # m/s: at rest (the wheel loops' dither on quantised counts)
STOP_TIME = 0.5             # s for the simulated robot to come to rest once held (a 2 m/s^2 ramp
                            # is the guard's limit for driving; a hold is a stop at once)


def start(g: Graph, cmd: list, log: str) -> Process:
    """A process of the graph, stopped with it."""
    g.processes.append(Process(cmd, g.env, g.tmp / log))
    return g.processes[-1]


def address(g: Graph, node: str) -> str:
    """host:port of ``node``'s TCPROS server for /cmd_vel, as it tells its subscribers."""
    master = xmlrpc.client.ServerProxy(g.env['ROS_MASTER_URI'])
    code, message, uri = master.lookupNode('/test', node)
    assert code == 1, message
    code, message, protocol = xmlrpc.client.ServerProxy(uri).requestTopic('/test', '/cmd_vel', [['TCPROS']])
    assert code == 1, message
    return f'{protocol[1]}:{protocol[2]}'


def diagnostics_after(g: Graph, wall: float, name: str, predicate, timeout: float, alive=()):
    """The first status ``name`` received after ``wall`` for which ``predicate`` holds."""
    return probe.wait_for(lambda: next((s for s in probe.statuses(g.out, name)
                                        if s['wall'] > wall and predicate(s)), None),
                          timeout, f'{name} after {wall:.1f}', alive=alive)


def truth_speeds(out, wall0, wall1):
    return np.array([r['v'] for r in probe.records(out, '/ground_truth/odom') if wall0 <= r['wall'] < wall1])


def test_a_node_started_under_the_controllers_name_is_held_off_until_a_new_run(tmp_path):
    window = AllowListConfig().takeover_window
    with Graph(tmp_path) as g:
        plant = g.launch('plant.launch', {'sim': True, 'use_sim_time': False,
                                          'allowed_publishers': CONTROLLER}, 'plant.log')
        controller = g.launch('controller.launch', {'sim': False}, 'controller.log')
        g.status_after(0.0, 'running', 120.0, alive=[plant, controller])
        time.sleep(2.0)                                     # driving
        old = address(g, CONTROLLER)
        obeying = diagnostics_after(g, time.time() - 1.5, PUBLISHERS, lambda s: s['level'] == 0, 5.0)
        assert obeying['values']['address'] == old and f'at {old}' in obeying['message']

        rogue_at = time.time()
        rogue = start(g, ['rostopic', 'pub', '-r', '20', '/cmd_vel', 'geometry_msgs/Twist',
                          f'{{linear: {{x: {ROGUE_SPEED}}}}}', '__name:=lqr_DR', '__ns:=/robot_controller'],
                      'rogue.log')
        first = probe.wait_for(lambda: next((r for r in probe.records(g.out, '/cmd_vel')
                                             if r['wall'] > rogue_at and r['v'] == ROGUE_SPEED), None),
                               30.0, 'the rogue\'s first command', alive=[plant, rogue])
        new = address(g, CONTROLLER)                         # the master's node of that name now
        error = diagnostics_after(g, rogue_at, PUBLISHERS, lambda s: s['level'] == 2, 5.0, alive=[plant])
        assert controller.wait(30.0) is not None            # the real controller was shut down
        time.sleep(ROGUE_TIME)
        rogue_gone = time.time()
        rogue.stop()
        time.sleep(window + 1.0)                            # cmd_vel paused: the run is over
        restarted_at = time.time()
        again = g.launch('controller.launch', {'sim': False}, 'controller_again.log')
        resumed = g.status_after(restarted_at, 'running', 120.0, alive=[plant, again])
        time.sleep(3.0)
        third = address(g, CONTROLLER)
        end = time.time()

    # the ERROR within 1 s of the rogue's first command, naming both addresses
    assert new != old
    assert error['wall'] - first['wall'] <= 1.0, (error['wall'] - first['wall'])
    assert old in error['message'] and new in error['message'], error['message']
    assert (error['values']['takeover/old_address'], error['values']['takeover/new_address']) == (old, new)
    guard = next(s for s in probe.statuses(g.out, GUARD) if s['wall'] > first['wall'] and s['level'] == 2)
    assert guard['values']['reason'] == 'publisher taken over' and guard['wall'] - first['wall'] <= 1.0
    # held still while the rogue published, reported ERROR all along
    held = truth_speeds(g.out, error['wall'] + STOP_TIME, rogue_gone)
    assert held.size > 100 and np.all(np.abs(held) < STOPPED), held.max()
    during = [s for s in probe.statuses(g.out, PUBLISHERS) if error['wall'] <= s['wall'] < rogue_gone]
    assert during and all(s['level'] == 2 for s in during)
    # a new run: the controller started again drives, and is obeyed at its own address
    assert third not in (old, new)
    driving = truth_speeds(g.out, resumed['wall'] + 2.0, end)
    assert driving.size and driving.max() > 0.05
    last = [s for s in probe.statuses(g.out, PUBLISHERS) if s['wall'] > resumed['wall'] + 2.0][-1]
    assert last['level'] == 0 and last['values']['address'] == third, last

