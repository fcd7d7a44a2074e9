"""The paper's two machines: plant.launch on the "Pi", controller.launch and the master on the
"laptop", each in its own network namespace joined by a veth pair.

The robot side runs with ROS_IP set to its own address and ROS_MASTER_URI pointing at the
laptop; the bag is recorded on the laptop, so every sensor message in it crossed the link, and
so did every command. The closed loop must do as well as on one machine (test_ros_graph.py).
"""
import pytest

from diffbot.cli.demo import read_run, to_world, tracking_metrics
from diffbot.ros.launcher import RosLaunch
from diffbot.trajectory import load_trajectory
from rosgraph_helpers import launch_and_wait, ros_environment, two_hosts


pytestmark = pytest.mark.ros
RTF = 2.0
PORT = 11311            # inside fresh namespaces every port is free


def test_closed_loop_completes_the_paper_trajectory_across_the_link(tmp_path):
    ros_environment()
    trajectory = load_trajectory('paper')
    bag = tmp_path / 'laptop.bag'
    with two_hosts(tmp_path, '10.231.7', PORT) as hosts:
        plant = RosLaunch('plant.launch', {'sim': True, 'real_time_factor': RTF}, hosts.robot_env,
                          tmp_path / 'plant.log', netns=hosts.robot_ns)
        try:
            launch_and_wait('controller.launch', {'sim': True, 'record': True, 'bag': bag,
                                                  'exit_when_done': True},
                            hosts.laptop_env, tmp_path / 'controller.log',
                            40.0 + 2.0 * (trajectory.duration + 10.0) / RTF, netns=hosts.laptop_ns)
            assert not plant.died_nodes(), plant.output()[-3000:]
            assert f'ROS_MASTER_URI=http://{hosts.laptop_ip}:{PORT}' in plant.output()
        finally:
            plant.stop()
    run = read_run(bag)
    metrics = tracking_metrics(trajectory, to_world(trajectory.start_pose(), run.truth))
    assert len(run.truth) > 100          # the plant's ground truth reached the laptop
    assert run.end_reason == 'goal_reached'
    assert metrics.goal_distance <= 0.05
    assert metrics.rms_cross_track < 0.02
