"""/robot_controller/status when the controller side ends (issue 24): the controller's last
status says it stopped, so that no subscriber is left with 'running'. Provoked for real in a
running graph (plant.launch sim:=true and controller.launch, each test its own master): the
controller stopped with SIGTERM (as `rosnode kill` or a shutdown does), and an estimator killed,
which ends controller.launch (the estimators are required) and so the controller with it."""
import os
import signal
import time

import pytest

from test_ros_reliability_process import Graph, node_pid      # a master, the probe, launches
import reliability_probe as probe

pytestmark = pytest.mark.ros


@pytest.mark.parametrize('node, sig', [('lqr_DR', signal.SIGTERM), ('ekf', signal.SIGKILL)],
                         ids=['controller-terminated', 'estimator-killed'])
def test_the_controllers_last_status_says_it_stopped_when_the_controller_side_ends(tmp_path, node, sig):
    with Graph(tmp_path) as g:
        plant = g.launch('plant.launch', {'sim': True, 'use_sim_time': False}, 'plant.log')
        controller = g.launch('controller.launch', {'sim': False}, 'controller.log')
        g.status_after(0.0, 'running', 120.0, alive=[plant, controller])
        time.sleep(1.0)
        killed_at = time.time()
        os.kill(node_pid(controller, node), sig)
        assert controller.wait(30.0) is not None, 'controller.launch did not end'
        time.sleep(1.0)                                      # the probe writes what it received
    statuses = probe.records(g.out, '/robot_controller/status')
    assert statuses[-1]['data'] == 'stopped: the controller node ended (running)', statuses[-3:]
    assert killed_at < statuses[-1]['wall'] < killed_at + 30.0
