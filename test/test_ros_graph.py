"""The ROS graph as a running system: roscore, sim.launch, the paper trajectory driven to its end.

Each run gets its own master on a free port and records a bag; the assertions read the bag
(ground truth, the online estimates, the controller's end reason). The simulation runs faster
than real time on /clock.

Bounds:
- lqr on the EKF: the issue's targets, 5 cm from the goal and RMS cross-track below 2 cm.
- lqr on dead reckoning: the simulated tyres scrub in turns (effective track 1.087 times the
  geometric one, config/sim.yaml), so dead reckoning over-counts every turn by 1 - 1/1.087 = 8 % of the angle
  turned, and the controller steers the true robot off by that heading error. The bound is the
  position error that heading error builds up along the path (``scrub_drift``: 31 cm at the
  end of the paper path, 14 cm RMS along it), plus the 2 cm allowed for tracking itself.
- pid on the EKF: the course's follower closes first-order heading (gamma = 3 1/s) and lateral
  (beta = 2 1/s) loops on the closest point, with curvature feedforward. Where the curvature
  changes by dk at speed v, the heading loop's lag leaves about v^2 dk / (2 gamma^2) of lateral
  error: 6 mm where the paper path turns hardest (v 0.1 m/s, k 10.4 1/m). The bounds allow five
  times that and the EKF's centimetre: RMS below 3 cm, within 5 cm of the goal.
"""
import time

import numpy as np
import pytest
from rosbags.rosbag1 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from diffbot.cli.demo import read_run, to_world, tracking_metrics
from diffbot.ros.launcher import Process, RosLaunch
from diffbot.trajectory import load_trajectory
from rosgraph_helpers import (assert_online_equals_replay, launch_and_wait, node_summary, replay,
                              ros_environment, ros_graph, scrub_drift, track_factor)

pytestmark = pytest.mark.ros

RTF = 2.0                       # simulated seconds per wall second


def wall_timeout(trajectory):
    """Start-up (LQR gain tables) plus the run at RTF with a factor 2 margin for a loaded machine."""
    return 40.0 + 2.0 * (trajectory.duration + 10.0) / RTF


def run_sim(tmp, estimator='ekf', controller='lqr', **args):
    trajectory = load_trajectory('paper')
    bag = tmp / 'run.bag'
    with ros_graph(tmp) as env:
        launch_and_wait('sim.launch', {'estimator': estimator, 'controller': controller,
                                       'real_time_factor': RTF, 'record': True, 'bag': bag,
                                       'exit_when_done': True, **args},
                        env, tmp / 'launch.log', wall_timeout(trajectory))
    run = read_run(bag)
    metrics = tracking_metrics(trajectory, to_world(trajectory.start_pose(), run.truth))
    return bag, run, metrics


@pytest.fixture(scope='module')
def ekf_lqr(tmp_path_factory):
    ros_environment()
    return run_sim(tmp_path_factory.mktemp('ekf_lqr'), gyro_odometry=True)


def test_lqr_on_the_ekf_completes_the_paper_trajectory(ekf_lqr):
    bag, run, metrics = ekf_lqr
    assert run.end_reason == 'goal_reached'
    assert metrics.goal_distance <= 0.05
    assert metrics.rms_cross_track < 0.02


def test_online_ekf_estimates_equal_the_offline_replay_of_the_bag(ekf_lqr, tmp_path):
    """The replay re-interleaves the bag's topics by stamp (a recorder held up on a loaded
    machine writes one topic behind another), so it feeds what the node fed unless the node
    itself was held up for longer than reorder_wait: its summary then counts the readings it
    dropped and says from which stamp on. The estimates agree to 1 mm up to there; after it,
    each online estimate still has an offline twin (the replay fused every reading the node did)."""
    bag, run, _ = ekf_lqr
    replayed = replay(bag, tmp_path / 'replay', 'ekf')
    assert_online_equals_replay(run.online['ekf'], replayed, node_summary(bag.parent / 'launch.log', 'ekf'))


def test_online_gyro_odometry_equals_the_offline_replay_of_the_bag(ekf_lqr, tmp_path):
    """sim.launch gyro_odometry:=true: a third estimator node, recorded, whose estimates the
    replay of the bag reproduces as it does the EKF's."""
    bag, run, _ = ekf_lqr
    replayed = replay(bag, tmp_path / 'replay', 'gyro_odometry')
    assert_online_equals_replay(run.online['gyro_odometry'], replayed,
                                node_summary(bag.parent / 'launch.log', 'gyro_odometry'))


def test_lqr_on_dead_reckoning_is_off_by_no_more_than_the_tyre_scrub_drift(tmp_path):
    trajectory = load_trajectory('paper')
    _, run, metrics = run_sim(tmp_path, estimator='dead_reckoning')
    drift = scrub_drift(trajectory, track_factor('paper'))
    assert run.end_reason in ('goal_reached', 'end_of_path')
    assert metrics.goal_distance <= drift[-1] + 0.02
    assert metrics.rms_cross_track <= np.sqrt(np.mean(drift ** 2)) + 0.02


def test_pid_on_the_ekf_completes_the_paper_trajectory(tmp_path):
    _, run, metrics = run_sim(tmp_path, controller='pid')
    assert run.end_reason == 'goal_reached'
    assert metrics.goal_distance <= 0.05
    assert metrics.rms_cross_track < 0.03


def test_the_ekf_broadcasts_odom_to_base_link_with_its_pose_while_tf_has_a_listener(tmp_path):
    """REP-105: the EKF node sends odom -> base_link with the pose it publishes, at the same
    stamps; it builds the transform only while /tf has a subscriber (here the recorder)."""
    bag = tmp_path / 'tf.bag'
    with ros_graph(tmp_path) as env:
        launch = RosLaunch('sim.launch', {'real_time_factor': RTF, 'rviz': False}, env, tmp_path / 'launch.log')
        record = None
        try:
            deadline = time.monotonic() + 120.0
            while 'ekf estimator publishing' not in launch.output() and time.monotonic() < deadline:
                assert launch.running, launch.output()[-3000:]
                time.sleep(0.5)
            time.sleep(3.0)               # the plant's sensors reach it
            record = Process(['rosbag', 'record', '-O', str(bag), '/tf', '/robot_pose_ekf'], env,
                             tmp_path / 'record.log')
            time.sleep(8.0)
            assert launch.running and not launch.died_nodes(), launch.output()[-3000:]
        finally:
            if record is not None:
                record.stop()
            launch.stop()
    poses, transforms = {}, {}
    store = get_typestore(Stores.ROS1_NOETIC)
    with Reader(bag) as reader:
        for conn in reader.connections:             # tf2_msgs is not among the store's own types
            store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        for conn, _, raw in reader.messages():
            msg = store.deserialize_ros1(raw, conn.msgtype)
            if conn.topic == '/robot_pose_ekf':
                poses[msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec] = msg.pose.pose
            else:
                for t in msg.transforms:
                    if (t.header.frame_id, t.child_frame_id) == ('odom', 'base_link'):
                        transforms[t.header.stamp.sec + 1e-9 * t.header.stamp.nanosec] = t.transform
    common = sorted(set(poses) & set(transforms))
    assert len(poses) > 100 and len(common) >= 0.9 * len(poses), (len(poses), len(transforms), len(common))
    for stamp in common:
        p, t = poses[stamp], transforms[stamp]
        assert (t.translation.x, t.translation.y) == pytest.approx((p.position.x, p.position.y), abs=1e-9)
        assert (t.rotation.z, t.rotation.w) == pytest.approx((p.orientation.z, p.orientation.w), abs=1e-9)
