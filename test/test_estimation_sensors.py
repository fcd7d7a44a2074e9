"""The sensor models: a visual odometry fused as robot_pose_ekf fuses it (its pose changes between
messages, whatever its own frame), and the configured selection of each sensor's quantities."""
import math
from dataclasses import replace

import numpy as np
import pytest

from diffbot.bag import BagWriter, Topics
from diffbot.estimation import Pipeline, load_estimation_config
from diffbot.estimation.config import SensorSettings
from diffbot.replay import run_replay
from diffbot.types import Pose2D
from synthetic import TOUR, drive, vo_poses, wheel_angles

VO_TOPIC = '/vo'
#: The visual odometry's covariance as its messages give it: 1 mm and 1 mrad a frame.
VO_COVARIANCE = np.diag([1e-6, 1e-6, 0.0, 0.0, 0.0, 1e-6])


def write_vo_bag(path, d, vo):
    """Encoders and a visual odometry (no IMU), with the ground truth."""
    events = [(w.stamp, 'w', w) for w in wheel_angles(d, quantise=True)] + [(t, 'v', p) for t, p in vo]
    step = int(round(0.02 / (d.t[1] - d.t[0])))
    events += [(float(d.t[k]), 't', k) for k in range(0, len(d.t), step)]
    events.sort(key=lambda e: e[0])
    with BagWriter(path) as bag:
        for stamp, kind, item in events:
            if kind == 'w':
                bag.wheels(stamp + 0.002, item)
            elif kind == 'v':
                bag.odometry(stamp + 0.03, stamp, item, 0.0, 0.0, topic=VO_TOPIC, frame='vo_odom', child='camera',
                             pose_cov=VO_COVARIANCE)
            else:
                bag.odometry(stamp + 0.002, stamp, Pose2D(*d.truth[item]), 0.0, 0.0)
    return path


def final_error(result, name='ekf'):
    return result.metrics[name]['final_position_error']


def uncalibrated():
    """The configuration with the encoders' turns taken at their word (no scrub multiplier)."""
    config = load_estimation_config()
    return replace(config, ekf=replace(config.ekf, track_width_multiplier=1.0))


@pytest.fixture(scope='module')
def scrubbing_drive():
    return drive(TOUR, scrub=1.08)              # the encoders over-count every turn by 8 %


def test_a_visual_odometry_corrects_what_the_encoders_get_wrong(scrubbing_drive, tmp_path):
    d = scrubbing_drive
    bag = write_vo_bag(tmp_path / 'vo.bag', d, vo_poses(d))
    without = run_replay(bag, ['ekf'], Topics(imu=None), config=uncalibrated())
    with_vo = run_replay(bag, ['ekf'], Topics(imu=None, vo=VO_TOPIC), config=uncalibrated())
    assert with_vo.error is None, with_vo.error
    assert final_error(with_vo) < final_error(without) / 3, (final_error(with_vo), final_error(without))
    rejected = with_vo.metrics['ekf']['rejected']
    vo_count = len(vo_poses(d)) - 1
    assert sum(n for k, n in rejected.items() if k.startswith('vo/')) <= 0.01 * vo_count, rejected


def test_the_visual_odometrys_own_frame_does_not_matter(scrubbing_drive, tmp_path):
    """Only the changes between its messages are fused: a sensor that starts elsewhere, turned,
    gives the same estimates."""
    d = scrubbing_drive
    a = write_vo_bag(tmp_path / 'a.bag', d, vo_poses(d, origin=(0.0, 0.0, 0.0)))
    b = write_vo_bag(tmp_path / 'b.bag', d, vo_poses(d, origin=(5.0, -3.0, 2.5)))
    ta = run_replay(a, ['ekf'], Topics(imu=None, vo=VO_TOPIC)).tracks['ekf'].array()
    tb = run_replay(b, ['ekf'], Topics(imu=None, vo=VO_TOPIC)).tracks['ekf'].array()
    assert len(ta) == len(tb) > 1000
    np.testing.assert_allclose(ta[:, 1:4], tb[:, 1:4], atol=1e-6)


def test_the_encoders_hold_back_a_visual_odometry_that_drifts(tmp_path):
    """On a drive without scrub the encoders are right; a visual odometry whose heading drifts
    (0.02 rad/s, within the noise it claims) pulls the estimate off by less than its own drift."""
    d = drive(TOUR)
    vo = vo_poses(d, yaw_drift=0.02)
    bag = write_vo_bag(tmp_path / 'drift.bag', d, vo)
    fused = final_error(run_replay(bag, ['ekf'], Topics(imu=None, vo=VO_TOPIC), config=uncalibrated()))
    last_t, last = vo[-1]
    first_t, first = vo[0]
    # the VO's own end point, put in odom from its start: its drift over the drive
    c, s = math.cos(-first.theta), math.sin(-first.theta)
    vx, vy = c * (last.x - first.x) - s * (last.y - first.y), s * (last.x - first.x) + c * (last.y - first.y)
    vo_alone = math.hypot(vx - d.truth[-1, 0], vy - d.truth[-1, 1])
    assert fused < vo_alone, (fused, vo_alone)


def test_a_quantity_a_sensor_does_not_offer_is_refused_naming_the_setting():
    config = load_estimation_config()
    sensors = replace(config.sensors, vo=SensorSettings(('v',), (1e-3,)))
    with pytest.raises(ValueError, match=r"sensors\.vo\.fuse: 'v' is not offered"):
        Pipeline('ekf', config=replace(config, sensors=sensors))
