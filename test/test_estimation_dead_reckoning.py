"""Dead reckoning: exact on noise-free straight lines, turns in place and circles; honest covariance."""
import math

import numpy as np
import pytest

from diffbot.estimation import Pipeline
from diffbot.estimation.dead_reckoning import move, wheel_arc
from diffbot.kinematics import arc_step, arc_step_jacobians, wheel_to_arc_matrix
from diffbot.types import BodyTwist
from synthetic import GEOM, Segment, drive, wheel_angles


def run_dead_reckoning(segments):
    d = drive(segments, lag=0.0)
    dr = Pipeline('dead_reckoning', GEOM)
    for w in wheel_angles(d):
        dr.wheels(w)
    return dr.latest(), d.truth[-1]


@pytest.mark.parametrize('segment', [Segment(3.0, 0.2, 0.2),        # straight line
                                     Segment(3.0, 0.15, -0.15),     # in-place rotation
                                     Segment(6.0, 0.25, 0.15)],     # constant-radius circle
                         ids=['straight', 'in_place', 'circle'])
def test_noise_free_analytic_cases_are_exact(segment):
    e, truth = run_dead_reckoning([segment])
    v = 0.5 * (segment.v_right + segment.v_left)
    w = (segment.v_right - segment.v_left) / GEOM.track_width
    T = segment.duration
    expected = (v * T, 0.0, 0.0) if w == 0 else (v / w * math.sin(w * T), v / w * (1 - math.cos(w * T)), w * T)
    assert (e.x, e.y, e.theta) == pytest.approx(expected, abs=1e-9)
    assert (e.x, e.y, e.theta) == pytest.approx(tuple(truth), abs=1e-9)


def test_covariance_grows_with_distance_not_time():
    d = drive([Segment(2.0, 0.0, 0.0), Segment(2.0, 0.2, 0.2), Segment(2.0, 0.0, 0.0)], lag=0.0)
    dr = Pipeline('dead_reckoning', GEOM)
    var = []
    for w in wheel_angles(d):
        e = dr.wheels(w)
        if e is not None:
            var.append((e.stamp, np.trace(e.pose_cov)))
    var = np.array(var)
    standing = var[var[:, 0] < d.t[0] + 1.9, 1]
    after = var[var[:, 0] > d.t[0] + 4.1, 1]
    assert np.all(standing == 0.0)
    assert np.ptp(after) == pytest.approx(0.0, abs=1e-15)
    # 0.4 m per wheel at 1e-4 m^2/m: the along-track variance is about 0.4 * 1e-4 / 2.
    assert e.pose_cov[0, 0] == pytest.approx(0.4 * 1e-4 / 2, rel=0.05)


def test_odometry_twist_is_integrated_between_messages():
    dr = Pipeline('dead_reckoning', GEOM)
    for k in range(101):
        dr.odometry(BodyTwist(10.0 + 0.1 * k, 0.5, 0.0))
    e = dr.latest()
    assert (e.x, e.y) == pytest.approx((5.0, 0.0), abs=1e-9)


def test_the_compiled_step_is_the_arc_and_its_jacobians_in_numpy():
    # move / wheel_arc (numba) against the same equations in numpy: kinematics.arc_step and
    # arc_step_jacobians, P' = F P F^T + G (M W M^T) G^T
    rng = np.random.default_rng(7)
    M = wheel_to_arc_matrix(GEOM.track_width)
    for d_right, d_left in [(0.01, 0.01), (0.01, -0.01), (0.0, 0.0)] + [tuple(rng.normal(0, 0.01, 2)) for _ in range(20)]:
        pose = rng.normal(0, 1, 3)
        A = rng.normal(0, 0.01, (3, 3))
        P = A @ A.T
        ds, dtheta, Q_arc = wheel_arc(d_right, d_left, M, 1e-4, 2e-4)
        Q_expected = M @ np.diag([1e-4 * abs(d_right), 2e-4 * abs(d_left)]) @ M.T
        np.testing.assert_allclose((ds, dtheta), M @ (d_right, d_left), rtol=0, atol=1e-15)
        np.testing.assert_allclose(Q_arc, Q_expected, rtol=1e-14, atol=1e-22)
        F, G = arc_step_jacobians(pose[2], ds, dtheta)
        P_expected = F @ P @ F.T + G @ Q_expected @ G.T
        pose_expected = arc_step(*pose, ds, dtheta)
        move(pose, P, ds, dtheta, Q_arc)
        np.testing.assert_allclose(pose, pose_expected, rtol=0, atol=1e-15)
        np.testing.assert_allclose(P, P_expected, rtol=1e-12, atol=1e-20)
        np.testing.assert_array_equal(P, P.T)
