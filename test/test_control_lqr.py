"""The linearised, gain-scheduled LQR."""
import numpy as np
import pytest

import diffbot.control.lqr as lqr_module
from diffbot.control import CommonConfig, ControlConfig, Limits, LqrConfig, make_controller
from diffbot.control.lqr import discretise, error_dynamics, gain_schedule, lqr_gain
from diffbot.kinematics import RobotGeometry, wheels_from_body
from diffbot.trajectory import Trajectory, load_trajectory
from diffbot.types import Estimate, Pose2D
from test_control_plant import simulate

DT = 0.05


def controllability_rank(A, B):
    return np.linalg.matrix_rank(np.hstack([B, A @ B, A @ A @ B]), tol=1e-9)


@pytest.mark.parametrize('v_r, kappa', [(0.2, 0.0), (0.05, 5.0), (0.4, -12.0)])
def test_error_dynamics_are_controllable_while_the_reference_moves(v_r, kappa):
    assert controllability_rank(*discretise(*error_dynamics(v_r, kappa), DT)) == 3


def test_a_reference_at_rest_leaves_the_lateral_error_uncontrollable():
    assert controllability_rank(*error_dynamics(0.0, 0.0)) == 2


def test_zero_order_hold_matches_the_closed_form_on_a_straight_path():
    v = 0.2
    Ad, Bd = discretise(*error_dynamics(v, 0.0), DT)
    assert Ad == pytest.approx(np.array([[1, 0, 0], [0, 1, v * DT], [0, 0, 1]]), abs=1e-12)
    assert Bd == pytest.approx(np.array([[DT, 0], [0, 0.5 * v * DT ** 2], [0, DT]]), abs=1e-12)


def test_scheduled_gains_stabilise_every_grid_node():
    config = LqrConfig()
    schedule = gain_schedule(config, DT)
    for i, v in enumerate(schedule.speeds):
        for j, kappa in enumerate(schedule.curvatures):
            Ad, Bd = discretise(*error_dynamics(v, kappa), DT)
            assert np.max(np.abs(np.linalg.eigvals(Ad - Bd @ schedule.K[i, j]))) < 1.0


def test_interpolated_gains_are_close_to_the_exact_ones_between_nodes():
    config = LqrConfig()
    schedule = gain_schedule(config, DT)
    Q, R = np.diag(config.Q), np.diag(config.R)
    assert schedule.gain(schedule.speeds[3], schedule.curvatures[7]) == pytest.approx(
        lqr_gain(schedule.speeds[3], schedule.curvatures[7], DT, Q, R))
    rng = np.random.default_rng(4)
    for v, kappa in zip(rng.uniform(config.speed_min, config.speed_max, 20),
                        rng.uniform(-config.curvature_max, config.curvature_max, 20)):
        exact = lqr_gain(v, kappa, DT, Q, R)
        assert np.max(np.abs(schedule.gain(v, kappa) - exact)) <= 0.03 * np.max(np.abs(exact))


def test_a_control_step_solves_no_riccati_equation(monkeypatch):
    controller = make_controller('lqr')

    def refuse(*args, **kwargs):
        raise AssertionError('solve_discrete_are called during a control step')

    monkeypatch.setattr(lqr_module, 'solve_discrete_are', refuse)
    run = simulate(controller, load_trajectory('paper'), duration=3.0)
    assert len(run.outputs) == 60


def test_a_control_step_evaluates_no_scipy_spline(monkeypatch):
    """The per-step trajectory queries run on the splines' pieces as floats (test_trajectory
    checks them against scipy); scipy's evaluation costs about 10 us a call on a scalar."""
    from scipy.interpolate import CubicSpline
    trajectory = load_trajectory('paper')
    controller = make_controller('lqr')

    def refuse(*args, **kwargs):
        raise AssertionError('a scipy spline evaluated during a control step')

    monkeypatch.setattr(CubicSpline, '__call__', refuse)
    run = simulate(controller, trajectory, duration=3.0)
    assert len(run.outputs) == 60


def bilinear_gain_on_the_arrays(schedule, v_r, kappa):
    """The schedule's K at (v_r, kappa) by numpy indexing, clamped to the grid."""
    def cell(grid, value):
        value = min(max(value, grid[0]), grid[-1])
        i = min(int(np.searchsorted(grid, value, side='right')) - 1, len(grid) - 2)
        return i, (value - grid[i]) / (grid[i + 1] - grid[i])
    (i, a), (j, b) = cell(schedule.speeds, v_r), cell(schedule.curvatures, kappa)
    K = schedule.K
    return ((1 - a) * ((1 - b) * K[i, j] + b * K[i, j + 1])
            + a * ((1 - b) * K[i + 1, j] + b * K[i + 1, j + 1]))


def test_gain_lookup_and_feedback_on_floats_equal_the_array_arithmetic():
    """Inside the grid, on its nodes and beyond its edges (clamped): the gain equals the
    bilinear interpolation on the arrays and the feedback equals -K e, to rounding."""
    config = LqrConfig()
    schedule = gain_schedule(config, DT)
    rng = np.random.default_rng(8)
    nodes = [(v, k) for v in schedule.speeds.tolist() for k in schedule.curvatures.tolist()]
    anywhere = zip(rng.uniform(-0.1, config.speed_max + 0.1, 300).tolist(),
                   rng.uniform(-1.3, 1.3, 300) * config.curvature_max)
    for v_r, kappa in nodes + list(anywhere):
        K = bilinear_gain_on_the_arrays(schedule, v_r, kappa)
        assert schedule.gain(v_r, kappa) == pytest.approx(K, rel=1e-12, abs=1e-12)
        e = rng.normal(0.0, [0.05, 0.05, 0.3])
        assert schedule.feedback(v_r, kappa, tuple(e.tolist())) == pytest.approx(
            -K @ e, rel=1e-12, abs=1e-12)


def test_lqr_removes_a_10_cm_lateral_offset_within_3_s():
    run = simulate(make_controller('lqr'), load_trajectory('straight'), Pose2D(0.0, 0.1, 0.0),
                   duration=6.0)
    after = run.t >= 3.0
    assert np.all(np.abs(run.y[after]) < 0.01)
    assert np.all(np.abs(run.cross_track[after]) < 0.01)
    assert np.max(run.y) <= 0.1 + 1e-9              # it turned towards the path, not away


@pytest.mark.parametrize('rate_hz', [10.0, 50.0])
def test_lqr_tracks_the_paper_trajectory_at_the_ends_of_the_rate_range(rate_hz):
    config = ControlConfig(common=CommonConfig(rate_hz=rate_hz))
    run = simulate(make_controller('lqr', config), load_trajectory('paper'))
    assert run.reason == 'goal_reached'
    assert run.rms_cross_track() < 0.002


def test_saturation_scales_the_lqr_command_without_changing_its_curvature():
    """The same step with and without a wheel-speed limit: same omega / v, outer wheel at the
    limit (no acceleration limit in the way: 1000 m/s^2)."""
    trajectory = load_trajectory('paper')
    outputs = []
    for max_wheel_speed in (10.0, 0.1):
        limits = Limits(max_wheel_speed=max_wheel_speed, max_wheel_accel=1000.0)
        controller = make_controller('lqr', ControlConfig(common=CommonConfig(limits=limits)))
        controller.reset(trajectory)
        start = trajectory.start_pose()
        estimate = Estimate(0.0, start.x + 0.05, start.y - 0.02, start.theta - 0.4, 0.0, 0.0)
        controller.step(estimate, 0.0)
        outputs.append(controller.step(estimate, controller.period).cmd)
    free, limited = outputs
    assert wheel_peak(free) > 0.1
    assert wheel_peak(limited) == pytest.approx(0.1)
    assert limited.omega / limited.v == pytest.approx(free.omega / free.v, rel=1e-12)


def wheel_peak(cmd):
    return max(abs(w) for w in wheels_from_body(cmd.v, cmd.omega, RobotGeometry().track_width))


def test_saturated_lqr_stays_on_a_circle_it_cannot_drive_at_full_speed():
    """Wheels limited to 0.12 m/s on a 0.25 m circle with a 0.2 m/s reference: the robot falls
    behind the timed reference (held max_lead ahead) but stays on the circle."""
    radius = 0.25
    angles = np.arange(16) * 2.0 * np.pi / 16
    trajectory = Trajectory(np.column_stack([radius * np.sin(angles),
                                             radius * (1 - np.cos(angles))]), closed=True)
    limits = Limits(max_wheel_speed=0.12, max_wheel_accel=1.0)
    controller = make_controller('lqr', ControlConfig(common=CommonConfig(limits=limits)))
    run = simulate(controller, trajectory, duration=8.0)
    steady = run.t > 3.0
    outer = run.v + 0.5 * run.omega * controller.geometry.track_width
    assert np.max(outer[steady]) == pytest.approx(0.12)
    assert np.max(np.abs(run.cross_track[steady])) < 0.005


def test_mirrored_gains_equal_the_solved_ones():
    Q, R = np.diag(LqrConfig().Q), np.diag(LqrConfig().R)
    schedule = gain_schedule(LqrConfig(), DT)
    j = int(np.argmin(np.abs(schedule.curvatures + 6.0)))
    assert schedule.curvatures[j] < 0.0
    assert schedule.K[4, j] == pytest.approx(lqr_gain(schedule.speeds[4], schedule.curvatures[j],
                                                      DT, Q, R), abs=1e-9)
