"""launch/ekf.launch on another robot's data: the Husky bag played into a running graph.

The EKF node alone fuses the base's wheel odometry and the IMU's orientation and rate, with the
IMU's mounting rotation taken from /tf_static (published here, as a robot's URDF would), and
must end where the offline replay ends: within robot_localization's own tolerance of its
reference point (see test_peer_bag.py and docs/results/husky.md).
"""
import math
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from diffbot.types import Pose2D

from diffbot.ros.launcher import Process, RosLaunch
from rosgraph_helpers import ros_graph

pytestmark = pytest.mark.ros

PEER_BAG = Path(__file__).resolve().parents[2] / 'shared' / 'peer-bags' / 'husky_parking_lot.bag'
REFERENCE = (-40.0454, -76.9988)
TOLERANCE = 1.0452
RATE = 8.0                      # bag seconds per wall second

if not PEER_BAG.exists():
    pytest.skip(f'{PEER_BAG} is absent (the shared peer bags are present in CI)', allow_module_level=True)

STATIC_TF = '''
import rospy, tf2_ros
from geometry_msgs.msg import TransformStamped
from scipy.spatial.transform import Rotation
rospy.init_node('imu_mount_publisher')
t = TransformStamped()
t.header.stamp = rospy.Time(0)
t.header.frame_id, t.child_frame_id = 'base_link', 'imu_link'
t.transform.translation.y, t.transform.translation.z = -0.3, 0.52
q = Rotation.from_euler('ZYX', [-1.570796327, 0.0, 1.570796327]).as_quat()
t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z, t.transform.rotation.w = q
tf2_ros.StaticTransformBroadcaster().sendTransform(t)
rospy.spin()
'''


def _last_pose(bag: Path, topic: str):
    from rosbags.rosbag1 import Reader
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS1_NOETIC)
    last, count = None, 0
    with Reader(bag) as r:
        for conn, _, raw in r.messages([c for c in r.connections if c.topic == topic]):
            last = store.deserialize_ros1(raw, conn.msgtype)
            count += 1
    return last, count


def test_ekf_launch_on_the_husky_bag_ends_within_the_reference_tolerance(tmp_path):
    with ros_graph(tmp_path) as env:
        processes = []
        try:
            tf = Process([sys.executable, '-c', STATIC_TF], env, tmp_path / 'tf.log')
            processes.append(tf)
            ekf = RosLaunch('ekf.launch', {'odom': '/husky_velocity_controller/odom', 'imu': '/imu/data',
                                           'imu_mount': 'tf', 'use_sim_time': True}, env, tmp_path / 'ekf.log')
            processes.append(ekf)
            out = tmp_path / 'out.bag'
            record = Process(['rosbag', 'record', '-O', str(out), '/robot_pose_ekf', '/odom_combined'],
                             env, tmp_path / 'record.log')
            processes.append(record)
            time.sleep(6.0)         # the node and the recorder subscribe; the static TF is latched
            play = Process(['rosbag', 'play', '--clock', '-q', '-d', '1', '-r', str(RATE), str(PEER_BAG)],
                           env, tmp_path / 'play.log')
            processes.append(play)
            assert play.wait(395.0 / RATE + 90.0) is not None, 'rosbag play did not finish'
            time.sleep(2.0)
            assert ekf.running, ekf.output()[-3000:]
        finally:
            for p in reversed(processes):
                p.stop()
        assert 'from TF base_link -> imu_link' in ekf.output(), ekf.output()[-3000:]
        odom, n = _last_pose(out, '/robot_pose_ekf')
        assert n > 1000, f'only {n} estimates recorded'
        p = odom.pose.pose.position
        assert math.hypot(p.x - REFERENCE[0], p.y - REFERENCE[1]) < TOLERANCE, (p.x, p.y)
        combined, m = _last_pose(out, '/odom_combined')
        assert m > 1000 and combined.header.frame_id == 'odom'
        assert combined.pose.covariance[0] > 0.0


def write_odom_vo_bag(path):
    """A base's wheel odometry whose turns are 8 % too large (scrub) and a visual odometry of its
    own frame and drift (synthetic.vo_poses), at their rates, with /clock-able stamps."""
    from diffbot.bag import BagWriter
    from diffbot.kinematics import body_from_wheels
    from synthetic import GEOM, TOUR, drive, vo_poses
    d = drive(TOUR, scrub=1.08, t0=1000.0)
    step = int(round(0.02 / (d.t[1] - d.t[0])))
    events = [(float(d.t[k]), 'o', k) for k in range(0, len(d.t), step)] + [(t, 'v', p) for t, p in vo_poses(d)]
    with BagWriter(path) as bag:
        for stamp, kind, item in sorted(events, key=lambda e: e[0]):
            if kind == 'o':
                v, omega = body_from_wheels(d.v_right[item], d.v_left[item], GEOM.track_width)
                bag.odometry(stamp + 0.002, stamp, Pose2D(0.0, 0.0, 0.0), float(v), float(omega), topic='/odom',
                             twist_cov=np.diag([1e-4, 0, 0, 0, 0, 1e-3]))
            else:
                bag.odometry(stamp + 0.03, stamp, item, 0.0, 0.0, topic='/vo', frame='vo_odom', child='camera',
                             pose_cov=np.diag([1e-6, 1e-6, 0, 0, 0, 1e-6]))
    return path


def test_ekf_launch_fuses_a_visual_odometry_as_the_replay_does(tmp_path):
    """ekf.launch vo:=/vo: the node's published estimates are the replay's (--vo-topic) at the
    same stamps, to 1 mm."""
    from diffbot.bag import Topics
    from diffbot.replay import run_replay
    bag = write_odom_vo_bag(tmp_path / 'odom_vo.bag')
    out = tmp_path / 'out.bag'
    with ros_graph(tmp_path) as env:
        processes = []
        try:
            ekf = RosLaunch('ekf.launch', {'odom': '/odom', 'vo': '/vo', 'imu_orientation': False,
                                           'imu_mount': '0 0 0', 'use_sim_time': True}, env, tmp_path / 'ekf.log')
            processes.append(ekf)
            record = Process(['rosbag', 'record', '-O', str(out), '/robot_pose_ekf'], env, tmp_path / 'record.log')
            processes.append(record)
            time.sleep(6.0)
            play = Process(['rosbag', 'play', '--clock', '-q', '-d', '1', '-r', '2', str(bag)], env,
                           tmp_path / 'play.log')
            processes.append(play)
            assert play.wait(60.0) is not None, 'rosbag play did not finish'
            time.sleep(2.0)
            assert ekf.running, ekf.output()[-3000:]
        finally:
            for p in reversed(processes):
                p.stop()
    offline = run_replay(bag, ['ekf'], Topics(joint_states=None, imu=None, odometry='/odom', vo='/vo'))
    rows = offline.tracks['ekf'].array()
    online = _poses(out, '/robot_pose_ekf')
    assert len(online) > 200
    gaps = []
    for t, x, y in online:
        same = np.flatnonzero(np.abs(rows[:, 0] - t) < 1e-6)
        assert same.size, f'no offline estimate at {t}'
        gaps.append(np.min(np.hypot(rows[same, 1] - x, rows[same, 2] - y)))
    assert max(gaps) < 1e-3, max(gaps)
    assert not any(k.startswith('vo/') for k in offline.metrics['ekf']['rejected'])


def _poses(bag: Path, topic: str):
    from rosbags.rosbag1 import Reader
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS1_NOETIC)
    out = []
    with Reader(bag) as r:
        for conn, _, raw in r.messages([c for c in r.connections if c.topic == topic]):
            m = store.deserialize_ros1(raw, conn.msgtype)
            out.append((m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec, m.pose.pose.position.x,
                        m.pose.pose.position.y))
    return out
