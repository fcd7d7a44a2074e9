"""IMU mounting: REP-145 samples in imu_link turned into base_link yaw readings."""
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from diffbot.estimation.config import MountConfig
from diffbot.estimation.mount import ImuMount
from diffbot.types import ImuSample


def test_upside_down_mount_flips_the_yaw_rate():
    mount = ImuMount(MountConfig(roll=math.pi))
    r = mount.to_base(ImuSample(1.0, np.array([0.0, 0.0, -0.3]), np.diag([1e-4, 2e-4, 3e-4])))
    assert r.yaw_rate == pytest.approx(0.3)
    assert r.yaw_rate_var == pytest.approx(3e-4)
    assert not r.has_yaw


def test_rotated_mount_recovers_base_heading_from_imu_orientation():
    # The Husky bag's mount: yaw -pi/2, roll pi/2 (base_link -> imu_link).
    mount_cfg = MountConfig(yaw=-math.pi / 2, pitch=0.0, roll=math.pi / 2)
    R_bi = Rotation.from_euler('ZYX', [mount_cfg.yaw, mount_cfg.pitch, mount_cfg.roll])
    base_heading, base_rate = 0.8, 0.25
    R_wb = Rotation.from_euler('z', base_heading)
    q_wi = (R_wb * R_bi).as_quat()                       # the IMU's orientation in the world
    w_imu = R_bi.inv().apply([0.0, 0.0, base_rate])      # the base's rate in IMU axes
    r = ImuMount(mount_cfg).to_base(ImuSample(1.0, w_imu, None, q_wi, np.diag([1e-3, 1e-3, 2e-3])))
    assert r.yaw == pytest.approx(base_heading)
    assert r.yaw_rate == pytest.approx(base_rate)
    assert r.yaw_var == pytest.approx(2e-3)
    assert math.isnan(r.yaw_rate_var)


def test_mount_from_quaternion_round_trips():
    q = Rotation.from_euler('ZYX', [0.3, -0.2, 1.1]).as_quat()
    m = ImuMount.from_quaternion(q).config
    assert (m.yaw, m.pitch, m.roll) == pytest.approx((0.3, -0.2, 1.1))


def test_unknown_covariances_give_nan_variance():
    r = ImuMount().to_base(ImuSample(1.0, np.zeros(3), np.zeros((3, 3)), np.array([0, 0, 0, 1.0]),
                                     np.full((3, 3), -1.0)))
    assert math.isnan(r.yaw_rate_var) and math.isnan(r.yaw_var) and r.yaw == pytest.approx(0.0)


def test_the_heading_equals_scipys_rotation_for_any_mount_and_orientation():
    # ImuMount computes the heading in floats; the reference is the rotation matrices themselves:
    # R_world_base = R_world_imu R^T (scipy), heading = atan2(R_wb[1, 0], R_wb[0, 0]).
    rng = np.random.default_rng(11)
    for _ in range(300):
        mount = ImuMount(MountConfig(*rng.uniform(-math.pi, math.pi, 3)))
        q = rng.normal(size=4)
        q *= rng.uniform(0.6, 2.0) / np.linalg.norm(q)            # not normalised
        R_wb = Rotation.from_quat(q / np.linalg.norm(q)).as_matrix() @ mount.rotation.as_matrix().T
        expected = math.atan2(R_wb[1, 0], R_wb[0, 0])
        yaw = mount.to_base(ImuSample(1.0, np.zeros(3), None, q, np.eye(3) * 1e-3)).yaw
        assert abs(math.remainder(yaw - expected, 2 * math.pi)) < 1e-12
    for bad in ([0.0, 0.0, 0.0, 0.0], [0.0, 0.0, math.nan, 1.0]):
        reading = ImuMount().to_base(ImuSample(1.0, np.zeros(3), None, np.array(bad), np.eye(3)))
        assert math.isnan(reading.yaw) and math.isnan(reading.yaw_var)
