"""The launch files as roslaunch reads them (no master needed): nodes, remaps, parameters.

- The paper's node names, in both plant.launch and controller.launch.
- estimator:=ekf remaps the controller's /robot_pose_estimated to /robot_pose_ekf; the estimator
  chosen is the only one broadcasting odom -> base_link.
- Launch arguments reach the parameters the nodes read; every config file is loaded.
- plant.launch sim:=false starts the hardware plant and IMU nodes (hardware:=emulated: the
  emulated robot in one node); another hardware value stops with a sentence.
- imu_average:= reaches every node that publishes the IMU; remote.launch passes it and
  exit_when_done on.
- playback.launch runs the estimators asked for, the player waiting for each of them (and the
  recorder), on simulated time.
"""
import subprocess

import pytest
import yaml

from rosgraph_helpers import REPO, ros_environment

CONTROLLER_SIDE = {'/robot_state_estimate/dead_reckoning', '/robot_state_estimate/ekf',
                   '/robot_controller/lqr_DR', '/trajectory'}
PLANT_SIDE = {'/plant', '/robot_state_publisher'}


def roslaunch(*args):
    env = {**ros_environment(), 'ROS_MASTER_URI': 'http://127.0.0.1:9'}   # nobody needs it
    return subprocess.run(['roslaunch', *args], env=env, capture_output=True, text=True, timeout=60)


def nodes(launch_file, *args):
    proc = roslaunch('--nodes', 'diffbot', launch_file, *args)
    assert proc.returncode == 0, proc.stderr
    return set(proc.stdout.split())


def params(launch_file, *args):
    proc = roslaunch('--dump-params', 'diffbot', launch_file, *args)
    assert proc.returncode == 0, proc.stderr
    return yaml.safe_load(proc.stdout)


def test_each_side_starts_the_papers_nodes():
    assert nodes('plant.launch') == PLANT_SIDE
    assert nodes('controller.launch') == CONTROLLER_SIDE
    assert nodes('sim.launch') == PLANT_SIDE | CONTROLLER_SIDE
    assert nodes('sim.launch', 'rviz:=true', 'record:=true') == PLANT_SIDE | CONTROLLER_SIDE | {'/rviz', '/record'}


def test_gyro_odometry_is_a_third_estimator_node_recorded_beside_the_others():
    gyro_odometry = '/robot_state_estimate/gyro_odometry'
    assert nodes('sim.launch', 'gyro_odometry:=true') == PLANT_SIDE | CONTROLLER_SIDE | {gyro_odometry}
    assert params('sim.launch', 'gyro_odometry:=true')[f'{gyro_odometry}/estimator'] == 'gyro_odometry'
    proc = roslaunch('--args', '/record', 'diffbot', 'sim.launch', 'record:=true', 'gyro_odometry:=true')
    assert proc.returncode == 0 and '/robot_pose_gyro_odometry' in proc.stdout, proc.stderr
    proc = roslaunch('--args', '/record', 'diffbot', 'sim.launch', 'record:=true')
    assert proc.returncode == 0 and '/robot_pose_gyro_odometry' not in proc.stdout, proc.stderr


@pytest.mark.parametrize('estimator, remapped', [('ekf', True), ('dead_reckoning', False)])
def test_estimator_argument_remaps_the_controller_and_moves_the_tf(estimator, remapped):
    proc = roslaunch('--args', '/robot_controller/lqr_DR', 'diffbot', 'sim.launch', f'estimator:={estimator}')
    assert proc.returncode == 0, proc.stderr
    assert ('/robot_pose_estimated:=/robot_pose_ekf' in proc.stdout) == remapped
    p = params('sim.launch', f'estimator:={estimator}')
    tf = {name: p[f'/robot_state_estimate/{name}/publish_tf'] for name in ('ekf', 'dead_reckoning')}
    assert tf == {'ekf': estimator == 'ekf', 'dead_reckoning': estimator == 'dead_reckoning'}
    assert p['/robot_controller/lqr_DR/pose_source'] == estimator


def test_arguments_reach_the_parameters_and_every_config_file_is_loaded():
    p = params('sim.launch', 'controller:=pid', 'trajectory:=square', 'real_time_factor:=3',
               'ekf:=ekf_paper', 'scenario:=slip')
    assert p['/robot_controller/lqr_DR/controller'] == 'pid'
    assert p['/robot_state_estimate/ekf/estimator'] == 'ekf_paper'
    assert p['/diffbot/ros/plant/real_time_factor'] == 3.0
    assert p['/plant/scenario'] == 'slip'
    assert p['/use_sim_time'] is True
    square = yaml.safe_load((REPO / 'config' / 'trajectories' / 'square.yaml').read_text())
    assert p['/diffbot/trajectory/waypoints'] == square['waypoints']
    for section in ('ros/topics/cmd_vel', 'robot/track_width', 'estimation/ekf/gate_sigma',
                    'control/common/rate_hz'):
        assert f'/diffbot/{section}' in p
    assert '<robot name="diffbot">' in p['/robot_description']


def test_controller_side_alone_follows_the_clock_only_in_simulation():
    assert params('controller.launch')['/use_sim_time'] is False
    assert params('controller.launch', 'sim:=true')['/use_sim_time'] is True


def test_plant_without_simulation_starts_the_hardware_or_its_emulation():
    assert nodes('plant.launch', 'sim:=false') == {'/plant', '/imu', '/robot_state_publisher'}
    assert nodes('plant.launch', 'sim:=false', 'hardware:=emulated') == PLANT_SIDE
    proc = roslaunch('--nodes', 'diffbot', 'plant.launch', 'sim:=false', 'hardware:=bogus')
    assert proc.returncode != 0 and 'is not real or emulated' in proc.stdout + proc.stderr


def test_imu_average_reaches_the_nodes_that_publish_the_imu_and_remote_launch_passes_it_on():
    assert '/plant/imu_average' not in params('plant.launch')            # config/ros.yaml's then
    assert params('plant.launch', 'imu_average:=4')['/plant/imu_average'] == 4
    assert params('plant.launch', 'sim:=false', 'imu_average:=4')['/imu/imu_average'] == 4
    assert params('plant.launch', 'sim:=false', 'hardware:=emulated', 'imu_average:=4')['/plant/imu_average'] == 4
    p = params('remote.launch', 'imu_average:=4', 'exit_when_done:=true', 'sim:=true')
    assert p['/plant/imu_average'] == 4 and p['/robot_controller/lqr_DR/exit_when_done'] is True


@pytest.mark.parametrize('estimator, started', [('both', {'ekf', 'dead_reckoning'}), ('ekf', {'ekf'}),
                                                ('dead_reckoning', {'dead_reckoning'})])
def test_playback_runs_the_estimators_asked_for_and_waits_for_each(estimator, started):
    bag = str(REPO / 'bags' / 'paper.bag')
    expected = {f'/robot_state_estimate/{n}' for n in started}
    assert nodes('playback.launch', f'bag:={bag}', f'estimator:={estimator}', 'rviz:=false') == \
        expected | {'/robot_state_publisher', '/odometry_path', '/player'}
    p = params('playback.launch', f'bag:={bag}', f'estimator:={estimator}')
    assert p['/use_sim_time'] is True
    assert [n for n in started if p[f'/robot_state_estimate/{n}/publish_tf']] == \
        ['ekf' if 'ekf' in started else 'dead_reckoning']
    proc = roslaunch('--args', '/player', 'diffbot', 'playback.launch', f'bag:={bag}',
                     f'estimator:={estimator}', 'record:=true')
    assert proc.returncode == 0, proc.stderr
    words = proc.stdout.split()
    waits = {words[i + 1] for i, w in enumerate(words) if w == '--wait-for'}
    assert waits == expected | {'/playback_record'} and f'--clock --rate 1.0 {bag} --topics' in proc.stdout


def test_playback_of_another_estimator_stops_with_a_sentence():
    proc = roslaunch('--nodes', 'diffbot', 'playback.launch', 'bag:=x.bag', 'estimator:=kalman')
    assert proc.returncode != 0 and 'is not ekf, dead_reckoning or both' in proc.stdout + proc.stderr
