"""The paper's LQR (eqs 13-20) and what its uncontrollable model implies."""
import math

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from diffbot.control import LqrPaperConfig, make_controller
from diffbot.control.lqr_paper import A, dare_iteration, gain, input_matrix
from diffbot.kinematics import RobotGeometry, wheels_from_body
from diffbot.trajectory import load_trajectory
from diffbot.types import Pose2D
from test_control_plant import simulate

DT = 0.05
Q, R = np.eye(3), 0.1 * np.eye(2)
HEADINGS = [0.0, 0.3, 2.0, -2.9]


def lateral(gamma):
    """The direction normal to the heading, in (x, y, gamma) space."""
    return np.array([-math.sin(gamma), math.cos(gamma), 0.0])


def scalar_dare_gain(q, r, dt):
    """Gain of x' = x + dt u with cost q x^2 + r u^2: X^2 dt^2 - q dt^2 X - q r = 0."""
    X = (q * dt ** 2 + math.sqrt(q ** 2 * dt ** 4 + 4.0 * dt ** 2 * q * r)) / (2.0 * dt ** 2)
    return X * dt / (r + X * dt ** 2)


@pytest.mark.parametrize('gamma', HEADINGS)
def test_paper_model_is_not_controllable(gamma):
    B = input_matrix(gamma, DT)
    reach = np.hstack([B, A @ B, A @ A @ B])
    assert np.linalg.matrix_rank(reach) == 2
    assert np.allclose(lateral(gamma) @ B, 0.0)


@pytest.mark.parametrize('gamma', HEADINGS)
def test_riccati_iteration_never_meets_its_tolerance_and_grows_along_the_lateral_direction(gamma):
    """Nothing removes cost along n, and Q adds 1 per pass: n' X n = 1 + iterations."""
    result = dare_iteration(A, input_matrix(gamma, DT), Q, R, 150, 0.01)
    assert not result.converged and result.iterations == 150
    n = lateral(gamma)
    assert n @ result.X @ n == pytest.approx(151.0)


@pytest.mark.parametrize('gamma', HEADINGS)
def test_scipy_finds_no_stabilising_solution_for_the_paper_model(gamma):
    """solve_discrete_are looks for the stabilising solution, which the paper's model has not.
    It raises LinAlgError, or (where the CPU's rounding lets its pencil split, as on an AMD EPYC
    machine for gamma 0.3 and -2.9) returns an X whose gain, like every gain, leaves the lateral
    direction's eigenvalue 1 in the closed loop."""
    B = input_matrix(gamma, DT)
    try:
        X = solve_discrete_are(A, B, Q, R)
    except np.linalg.LinAlgError:
        return
    closed = A - B @ gain(A, B, X, R)
    n = lateral(gamma)
    assert np.allclose(n @ closed, n)
    assert np.max(np.abs(np.linalg.eigvals(closed))) >= 1.0 - 1e-9


@pytest.mark.parametrize('gamma', HEADINGS)
def test_paper_gain_has_no_lateral_column(gamma):
    """K n = 0; along the heading and in heading, K is the scalar LQR gain of x' = x + dt u."""
    B = input_matrix(gamma, DT)
    K = gain(A, B, dare_iteration(A, B, Q, R, 150, 0.01).X, R)
    assert np.allclose(K @ lateral(gamma), 0.0, atol=1e-12)
    k = scalar_dare_gain(1.0, 0.1, DT)
    heading_direction = np.array([math.cos(gamma), math.sin(gamma), 0.0])
    assert K @ heading_direction == pytest.approx([k, 0.0], abs=1e-6)
    assert K @ np.array([0.0, 0.0, 1.0]) == pytest.approx([0.0, k], abs=1e-6)


def test_paper_lqr_leaves_a_10_cm_lateral_offset_where_it_is():
    controller = make_controller('lqr_paper')
    run = simulate(controller, load_trajectory('straight'), Pose2D(0.0, 0.1, 0.0), duration=3.0)
    assert run.x[-1] > 0.5                                    # it drives along the path ...
    assert np.allclose(run.y, 0.1, atol=1e-12)                # ... exactly as far off as it began
    assert np.allclose(run.omega, 0.0, atol=1e-12)
    assert np.allclose(controller.K[:, 1], 0.0, atol=1e-12)  # heading 0: n is the y column


def test_paper_lqr_recomputes_its_gain_every_step_from_the_estimated_heading():
    controller = make_controller('lqr_paper')
    run = simulate(controller, load_trajectory('paper'), duration=1.0)
    assert controller.last_dare.iterations == 150
    B = input_matrix(run.theta[-1], controller.period)
    assert controller.K == pytest.approx(gain(A, B, controller.last_dare.X, R))


def test_each_wheel_is_clipped_to_the_originals_range():
    config = LqrPaperConfig()
    run = simulate(make_controller('lqr_paper'), load_trajectory('paper'),
                   Pose2D(0.3, 0.4, -2.0), duration=6.0)
    v_r, v_l = wheels_from_body(run.v, run.omega, RobotGeometry().track_width)
    for wheel in (v_r, v_l):
        assert np.min(wheel) >= config.wheel_speed_min - 1e-12
        assert np.max(wheel) <= config.wheel_speed_max + 1e-12
    assert np.min(np.minimum(v_r, v_l)) == pytest.approx(config.wheel_speed_min)


def test_reference_runs_ahead_only_while_the_robot_is_slow():
    """The reference advances at reference_speed while |v| < advance_below_speed, so the robot
    settles near that speed: on the straight line, between 0.2 and 0.35 m/s."""
    run = simulate(make_controller('lqr_paper'), load_trajectory('straight'), duration=6.0)
    cruising = (run.t > 2.0) & (run.t < 6.0)
    assert 0.2 < np.mean(run.v[cruising]) < 0.35
    lead = np.array([o.reference.s - o.closest.s for o in run.outputs])
    assert np.all(lead[cruising] > 0.0)
