"""The estimator node's IMU mount and its gyro-against-wheels check, in a running graph.

A drive whose gyro is mounted upright and whose IMU messages are in base_link is played into
ekf.launch twice: with the default mount choice the node takes no mount (the messages' frame) and
says so, and the gyro agrees with the wheels; with the paper robot's upside-down mount forced on it
the node warns, in its log and on /diagnostics within a few seconds of turning, that the gyro runs
opposite to the wheels, naming the mount to try.
"""
import time
from pathlib import Path

import pytest

from diffbot.ros.launcher import Process, RosLaunch
from rosgraph_helpers import ros_graph
from synthetic import TOUR, drive, write_base_link_imu_bag

pytestmark = pytest.mark.ros

STATUS = '/robot_state_estimate/ekf: gyro vs wheels'


def write_upright_bag(path: Path) -> Path:
    """Two tours (about 11 s of turning): encoders at 100 Hz, an upright gyro in base_link at 250 Hz."""
    write_base_link_imu_bag(path, drive(TOUR + TOUR, scrub=1.08, t0=1000.0), bias=0.016, noise=0.002)
    return path


def gyro_statuses(bag: Path):
    """(stamp, level, message, values) of every 'gyro vs wheels' status recorded in ``bag``."""
    from rosbags.rosbag1 import Reader
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS1_NOETIC)
    out = []
    with Reader(bag) as r:
        for conn, _, raw in r.messages([c for c in r.connections if c.topic == '/diagnostics']):
            msg = store.deserialize_ros1(raw, conn.msgtype)
            t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            for s in msg.status:
                if s.name == STATUS:
                    out.append((t, int(s.level[0] if isinstance(s.level, bytes) else s.level), s.message,
                                {kv.key: kv.value for kv in s.values}))
    return out


def play_into_ekf(tmp_path: Path, bag: Path, mount: str, name: str):
    """ekf.launch on the bag's /joint_states and /imu/data with ``mount``; the node's output and
    its recorded 'gyro vs wheels' statuses."""
    out = tmp_path / f'{name}.bag'
    with ros_graph(tmp_path / name) as env:
        processes = []
        try:
            ekf = RosLaunch('ekf.launch', {'odom': '', 'joint_states': True, 'imu_orientation': False,
                                           'imu_mount': mount, 'use_sim_time': True}, env, tmp_path / f'{name}.log')
            processes.append(ekf)
            record = Process(['rosbag', 'record', '-O', str(out), '/diagnostics'], env, tmp_path / f'{name}-rec.log')
            processes.append(record)
            time.sleep(5.0)
            play = Process(['rosbag', 'play', '--clock', '-q', '-d', '1', '-r', '2', str(bag)], env,
                           tmp_path / f'{name}-play.log')
            processes.append(play)
            assert play.wait(60.0) is not None, 'rosbag play did not finish'
            time.sleep(2.0)
            assert ekf.running, ekf.output()[-3000:]
        finally:
            for p in reversed(processes):
                p.stop()
    return ekf.output(), gyro_statuses(out)


def test_the_node_takes_the_messages_frame_and_warns_of_a_gyro_that_turns_against_the_wheels(tmp_path):
    bag = write_upright_bag(tmp_path / 'upright.bag')
    log, statuses = play_into_ekf(tmp_path, bag, 'auto', 'auto')
    assert "IMU mount none: the IMU's messages are in base_link" in log, log[-3000:]
    assert statuses and statuses[-1][1] == 0, statuses[-3:]
    assert statuses[-1][3]['verdict'] == 'agrees' and float(statuses[-1][3]['turning_s']) >= 8.0
    assert "none: the IMU's messages are in base_link" in statuses[-1][3]['imu_mount']
    assert 'opposite' not in log

    log, statuses = play_into_ekf(tmp_path, bag, '0 0 3.141592653589793', 'forced')
    warned = [s for s in statuses if s[1] == 1]
    assert warned, statuses[-3:]
    t, _, message, values = warned[0]
    assert "the gyro's yaw rate runs opposite to the wheels'" in message and "'0 0 0'" in message, message
    assert values['verdict'] == 'opposite' and float(values['correlation']) < -0.99
    assert values['imu_mount'] == "'0 0 3.142', as given"
    # within a few seconds of the turning it needs (4 s): the first turn starts 6 s into the drive
    assert t - 1000.0 < 6.0 + 4.0 + 6.0, t - 1000.0
    assert all(s[1] == 1 for s in statuses if s[0] >= t)
    assert "runs opposite to the wheels'" in log and "~imu_mount '0 0 0'" in log, log[-3000:]
