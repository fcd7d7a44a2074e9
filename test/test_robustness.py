"""Bad input never breaks the core: arbitrary sequences of malformed readings (hypothesis).

Whatever arrives (NaN or infinite fields, zero stamps, stamps out of order, duplicated or jumping
back, zero or negative covariances, encoder jumps), every estimate stays finite, every covariance
symmetric positive (semi-)definite, and every command finite and within the limits.
"""
import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from diffbot.control import load_control_config, make_controller
from diffbot.estimation import make_pipeline
from diffbot.kinematics import RobotGeometry
from diffbot.trajectory import load_trajectory
from diffbot.types import BodyTwist, Estimate, ImuSample, WheelAngles

GEOM = RobotGeometry()
odd_floats = st.one_of(st.floats(-1e3, 1e3), st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, 1e300]))
stamps = st.one_of(st.floats(0.0, 50.0), st.sampled_from([0.0, -1.0, math.nan, math.inf]))


def covariance():
    return st.one_of(st.none(), st.sampled_from([np.zeros((3, 3)), -np.eye(3), np.eye(3) * 1e-4,
                                                 np.full((3, 3), math.nan), np.diag([-1.0, 0, 0])]))


@st.composite
def readings(draw):
    """A sequence of readings, mostly sensible (so the filter runs), with bad ones mixed in."""
    n = draw(st.integers(5, 60))
    t = 10.0
    out = []
    left = right = 0.0
    for _ in range(n):
        kind = draw(st.sampled_from(['wheels', 'wheels', 'imu', 'imu', 'cmd', 'odom', 'bad_wheels', 'bad_imu', 'jump']))
        t += draw(st.sampled_from([0.004, 0.01, 0.0, -0.005, -5.0, 0.5]))
        if kind == 'wheels':
            left += draw(st.floats(-0.1, 0.1))
            right += draw(st.floats(-0.1, 0.1))
            out.append(('wheels', WheelAngles(t, left, right)))
        elif kind == 'bad_wheels':
            out.append(('wheels', WheelAngles(draw(stamps), draw(odd_floats), draw(odd_floats))))
        elif kind == 'jump':
            out.append(('wheels', WheelAngles(t, left + draw(st.floats(-1e6, 1e6)), right)))
        elif kind == 'imu':
            w = np.array([0.0, 0.0, draw(st.floats(-3, 3))])
            q = draw(st.one_of(st.none(), st.just(np.array([0.0, 0.0, 0.0, 1.0])), st.just(np.zeros(4))))
            out.append(('imu', ImuSample(t, w, draw(covariance()), q, draw(covariance()))))
        elif kind == 'bad_imu':
            w = np.array([draw(odd_floats), draw(odd_floats), draw(odd_floats)])
            out.append(('imu', ImuSample(draw(stamps), w, draw(covariance()))))
        elif kind == 'cmd':
            out.append(('cmd', BodyTwist(t, draw(odd_floats), draw(odd_floats))))
        else:
            cov = draw(st.sampled_from([None, np.zeros((2, 2)), -np.eye(2), np.eye(2) * 1e-3]))
            out.append(('odom', BodyTwist(draw(st.one_of(st.just(t), stamps)), draw(odd_floats), draw(odd_floats), cov)))
    return out


def _check(estimate):
    assert all(math.isfinite(v) for v in (estimate.x, estimate.y, estimate.theta, estimate.v, estimate.omega))
    P = estimate.pose_cov
    assert np.all(np.isfinite(P)) and np.allclose(P, P.T, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(P) >= -1e-12)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(readings(), st.sampled_from(['ekf', 'dead_reckoning', 'ekf_paper']))
def test_estimators_stay_finite_and_positive_definite_on_any_input(seq, name):
    pipeline = make_pipeline(name, GEOM)
    for kind, reading in seq:
        if kind == 'cmd':
            pipeline.command(reading)
            continue
        estimate = {'wheels': pipeline.wheels, 'imu': pipeline.imu, 'odom': pipeline.odometry}[kind](reading)
        if estimate is not None:
            _check(estimate)
    if pipeline.latest() is not None:
        _check(pipeline.latest())
    if name == 'ekf':
        P = pipeline.P
        assert np.all(np.linalg.eigvalsh(P) > 0)


TRAJECTORY = load_trajectory('paper')
CONTROL = load_control_config()


@st.composite
def estimates(draw):
    n = draw(st.integers(1, 40))
    t = 0.0
    out = []
    for _ in range(n):
        t += draw(st.sampled_from([0.05, 0.0, -0.05, 0.5, 3.0]))
        out.append((t, Estimate(t, draw(st.one_of(st.floats(-5, 5), odd_floats)), draw(st.floats(-5, 5)),
                                draw(st.one_of(st.floats(-10, 10), odd_floats)), 0.0, 0.0)))
    return out


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(estimates(), st.sampled_from(['lqr', 'pid', 'pure_pursuit', 'lqr_paper']))
def test_controllers_command_finite_and_within_limits_on_any_estimate(seq, name):
    ctrl = make_controller(name, CONTROL, GEOM)
    ctrl.reset(TRAJECTORY)
    limit = CONTROL.common.limits.max_wheel_speed
    for t, estimate in seq:
        out = ctrl.step(estimate, t)
        v, w = out.cmd.v, out.cmd.omega
        assert math.isfinite(v) and math.isfinite(w)
        half = 0.5 * w * GEOM.track_width
        assert max(abs(v + half), abs(v - half)) <= limit + 1e-9
