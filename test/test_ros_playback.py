"""``roslaunch diffbot playback.launch bag:=FILE``: a recorded run played into the laptop side's
estimator nodes, on a master of its own.

bags/paper.bag (the robot's topics of the paper trajectory, with its ground truth) is played
with record:=true (rviz:=false here; test_ros_rviz.py looks at its view). What the nodes
published must be what ``python -m diffbot replay`` computes from the same bag, estimate by
estimate, within the 1 mm of the online-equals-offline test (test_ros_graph.py), for both
estimators; the recording must hold every message of the bag's played topics, so that it can be
replayed again. A bag that does not exist ends the launch with one line.
"""
import pytest
from rosbags.rosbag1 import Reader

from diffbot.cli.demo import read_run
from diffbot.ros.launcher import RosLaunch
from rosgraph_helpers import (REPO, assert_online_equals_replay, launch_and_wait, node_summary,
                              replay, ros_environment, ros_graph)

pytestmark = pytest.mark.ros

BAG = REPO / 'bags' / 'paper.bag'
PLAYED = ('/joint_states', '/imu/data', '/cmd_vel', '/ground_truth/odom')
ESTIMATES = {'ekf': '/robot_pose_ekf', 'dead_reckoning': '/robot_pose_estimated'}


def counts(bag):
    with Reader(bag) as reader:
        return {c.topic: c.msgcount for c in reader.connections}


@pytest.fixture(scope='module')
def played(tmp_path_factory):
    ros_environment()
    tmp = tmp_path_factory.mktemp('playback')
    out = tmp / 'playback.bag'
    with ros_graph(tmp) as env:
        launch = launch_and_wait('playback.launch', {'bag': BAG, 'rviz': False, 'record': True, 'out': out,
                                                     'exit_when_done': True},
                                 env, tmp / 'launch.log', 120.0)
    return tmp, out, launch.output()


@pytest.mark.parametrize('estimator', ['ekf', 'dead_reckoning'])
def test_the_estimates_played_back_equal_the_offline_replay_of_the_bag(played, estimator):
    tmp, out, log = played
    online = read_run(out).online[estimator]
    replayed = replay(BAG, tmp / f'replay_{estimator}', estimator)
    print(f'\n{estimator}: {len(online)} estimates published, {len(replayed.estimates)} replayed')
    assert_online_equals_replay(online, replayed, node_summary(log, estimator))


def test_the_recording_holds_every_played_message_and_the_estimates(played):
    _, out, _ = played
    original, recorded = counts(BAG), counts(out)
    assert {t: recorded.get(t) for t in PLAYED} == {t: original[t] for t in PLAYED}
    assert all(recorded.get(topic, 0) > 100 for topic in ESTIMATES.values())


def test_a_bag_that_does_not_exist_ends_the_playback_with_one_line_and_exit_code_2(tmp_path):
    ros_environment()
    with ros_graph(tmp_path) as env:
        launch = RosLaunch('playback.launch', {'bag': tmp_path / 'nowhere.bag', 'rviz': False,
                                               'estimator': 'ekf', 'exit_when_done': True},
                           env, tmp_path / 'launch.log')
        try:
            ended = launch.wait(90.0)
        finally:
            launch.stop()
    output = launch.output()
    assert ended is not None, output[-3000:]
    assert f'bag_play: no bag file {tmp_path / "nowhere.bag"}' in output
    assert [line for line in launch.died_nodes() if 'player' in line and 'exit code 2,' in line], output[-3000:]
