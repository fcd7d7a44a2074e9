"""A real robot's data: the Clearpath Husky bag of robot_localization's test suite (../shared/peer-bags).

Reference (the bag's README): robot_localization fusing the odometry's velocities with the
mount-corrected IMU orientation and rate ends at (-40.0454, -76.9988) in odom, within its own
repeatability bound of 1.0452 m. The wheel odometry alone ends tens of metres away.
"""
import math
from pathlib import Path

import pytest

from diffbot.bag import Topics
from diffbot.cli.replay import _parse_mount
from diffbot.estimation import load_estimation_config
from diffbot.estimation.mount import ImuMount
from diffbot.replay import run_replay

PEER_BAG = Path(__file__).resolve().parents[2] / 'shared' / 'peer-bags' / 'husky_parking_lot.bag'
REFERENCE = (-40.0454, -76.9988)
TOLERANCE = 1.0452       # m, robot_localization's own bound
HUSKY_MOUNT = '-1.570796327 0 1.570796327'    # base_link -> imu_link yaw pitch roll

if not PEER_BAG.exists():
    pytest.skip(f'{PEER_BAG} is absent (the shared peer bags are present in CI)', allow_module_level=True)


@pytest.fixture(scope='module')
def husky():
    import dataclasses
    config = load_estimation_config()
    sensors = dataclasses.replace(config.sensors, imu_orientation=dataclasses.replace(
        config.sensors.imu_orientation, fuse=('yaw',)))
    config = dataclasses.replace(config, sensors=sensors)
    topics = Topics(joint_states=None, odometry='/husky_velocity_controller/odom')
    return run_replay(PEER_BAG, ['ekf', 'dead_reckoning'], topics, config=config,
                      mount=ImuMount(_parse_mount(HUSKY_MOUNT)))


def _distance(pose):
    return math.hypot(pose['x'] - REFERENCE[0], pose['y'] - REFERENCE[1])


def test_ekf_with_mount_corrected_imu_ends_within_reference_tolerance(husky):
    assert husky.error is None
    assert _distance(husky.metrics['ekf']['final_pose']) < TOLERANCE


def test_wheel_odometry_alone_ends_tens_of_metres_off(husky):
    assert _distance(husky.metrics['dead_reckoning']['final_pose']) > 20.0
