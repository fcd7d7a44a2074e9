"""Trajectories: spline geometry, arc length, curvature, speed profile, forward-only progress."""
import math

import numpy as np
import pytest

from scipy.interpolate import CubicSpline

from diffbot.config import ConfigError
from diffbot.kinematics import wrap_angle, wrap_angle_float
from diffbot.trajectory import (PAPER_WAYPOINTS, PiecewiseCubic, ProgressTracker, SpeedProfile,
                                Trajectory, interp, load_trajectory, load_trajectory_config,
                                parse_waypoints)


def circle(radius, count=16, clockwise=False):
    angles = np.arange(count) * 2.0 * np.pi / count * (-1.0 if clockwise else 1.0)
    return Trajectory(np.column_stack([radius * np.cos(angles), radius * np.sin(angles)]),
                      closed=True)


# Cubic-spline interpolation error bounds (Hall & Meyer 1976): |f - s| <= 5/384 h^4 |f''''| and
# |f'' - s''| <= 3/8 h^2 |f''''|. For a circle of radius R, |f''''| = 1 / R^3 per coordinate and
# the knot spacing is the chord h = 2 R sin(pi / n).
@pytest.mark.parametrize('radius', [0.3, 1.0])
def test_circle_arc_length_and_curvature_match_the_radius(radius):
    count = 16
    h = 2.0 * radius * math.sin(math.pi / count)
    position_bound = 5.0 / 384.0 * h ** 4 / radius ** 3
    trajectory = circle(radius, count)
    samples = trajectory.sampled(0.01)
    assert np.max(np.abs(np.hypot(samples.x, samples.y) - radius)) <= position_bound
    assert abs(trajectory.length - 2.0 * math.pi * radius) <= 2.0 * math.pi * position_bound
    kappa_bound = 3.0 / 8.0 * h ** 2 / radius ** 3
    assert np.max(np.abs(samples.kappa - 1.0 / radius)) <= kappa_bound


def test_clockwise_circle_has_negative_curvature_and_tangent_heading():
    trajectory = circle(0.5, clockwise=True)
    samples = trajectory.sampled(0.05)
    assert np.all(samples.kappa < 0.0)
    # Clockwise: the heading is the radius direction minus 90 degrees.
    radial = np.arctan2(samples.y, samples.x)
    assert np.max(np.abs(wrap_angle(samples.theta - (radial - np.pi / 2)))) < 1e-3


def test_arc_length_parameter_moves_one_metre_per_metre():
    """Points dense in s are as far apart in space as in s (to the chord's sagitta)."""
    trajectory = load_trajectory('paper')
    samples = trajectory.sampled(0.002)
    steps = np.hypot(np.diff(samples.x), np.diff(samples.y))
    ds = np.diff(samples.s)
    sagitta_shortening = ds ** 3 * trajectory.max_abs_curvature() ** 2 / 24.0
    assert np.all(np.abs(steps - ds) <= sagitta_shortening + 1e-9)   # + inversion error of u(s)


def test_straight_line_is_exact():
    trajectory = Trajectory([(0.0, 0.0), (1.0, 1.0), (2.0, 2.0)])
    assert math.isclose(trajectory.length, 2.0 * math.sqrt(2.0), rel_tol=1e-12)
    point = trajectory.sample(1.0)
    assert math.isclose(point.x, math.sqrt(0.5), abs_tol=1e-12)
    assert math.isclose(point.theta, math.pi / 4, abs_tol=1e-12)
    assert abs(point.kappa) < 1e-9


def test_paper_trajectory_passes_its_waypoints_and_starts_along_the_tangent():
    trajectory = load_trajectory('paper')
    start, goal = trajectory.start_pose(), trajectory.goal
    assert (start.x, start.y) == pytest.approx(PAPER_WAYPOINTS[0], abs=1e-12)
    assert (goal.x, goal.y) == pytest.approx(PAPER_WAYPOINTS[-1], abs=1e-12)
    middle = trajectory.sample(trajectory.closest_s(0.0, 1.0))
    assert math.hypot(middle.x, middle.y - 1.0) < 1e-6
    ahead = trajectory.sample(1e-4)
    assert math.isclose(start.theta, math.atan2(ahead.y - start.y, ahead.x - start.x), abs_tol=1e-3)
    # It climbs towards (0, 1) first: the start heading points up, slightly left of +y.
    assert math.pi / 2 < start.theta < 3 * math.pi / 4


def test_speed_profile_respects_every_limit_and_stops_at_the_end():
    profile = SpeedProfile()
    trajectory = load_trajectory('paper')
    samples = trajectory.sampled(0.005)
    v, kappa, s = samples.v, samples.kappa, samples.s
    assert v[0] == pytest.approx(profile.start_speed)
    assert v[-1] == 0.0
    assert np.all(v <= profile.max_speed + 1e-12)
    # Limits hold at the profile's own nodes; between nodes v is interpolated linearly.
    slack = 1.02
    assert np.all(v ** 2 * np.abs(kappa) <= profile.max_lateral_accel * slack)
    assert np.all(v * np.abs(kappa) <= profile.max_turn_rate * slack)
    accel = np.diff(v ** 2) / (2.0 * np.diff(s))
    assert np.all(accel <= profile.max_accel * slack)
    assert np.all(-accel <= profile.max_decel * slack)
    assert max(v) == pytest.approx(profile.max_speed)


def test_profile_time_is_increasing_and_finite_at_the_stop():
    trajectory = load_trajectory('straight')
    times = [trajectory.sample(s).t for s in np.linspace(0.0, trajectory.length, 200)]
    assert np.all(np.diff(times) > 0.0)
    # 3 m: accelerate 0.05 -> 0.2 m/s at 0.2 m/s^2, cruise, brake to rest at 0.2 m/s^2.
    accel_time, brake_time = (0.2 - 0.05) / 0.2, 0.2 / 0.2
    accel_length, brake_length = (0.2 ** 2 - 0.05 ** 2) / 0.4, 0.2 ** 2 / 0.4
    cruise = (3.0 - accel_length - brake_length) / 0.2
    assert trajectory.duration == pytest.approx(accel_time + cruise + brake_time, rel=1e-3)
    assert trajectory.s_at_time(trajectory.duration + 5.0) == trajectory.length


def test_sampled_every_centimetre_for_reference_csv():
    trajectory = load_trajectory('paper')
    samples = trajectory.sampled(0.01)
    table = samples.as_array()
    assert samples.COLUMNS == ('s', 'x', 'y', 'theta', 'kappa', 'v')
    assert table.shape == (len(samples.s), 6)
    assert np.allclose(np.diff(samples.s)[:-1], 0.01)
    assert samples.s[-1] == trajectory.length
    assert np.all(np.abs(samples.theta) <= math.pi)
    point = trajectory.sample(samples.s[77])
    assert table[77] == pytest.approx([point.s, point.x, point.y, point.theta, point.kappa,
                                       point.v])


def test_forward_only_closest_point_stays_on_its_branch_through_the_figure_eight_crossing():
    trajectory = load_trajectory('figure8')
    half = trajectory.closest_s(0.0, 0.0, 0.25 * trajectory.length, 0.75 * trajectory.length)
    crossing = trajectory.sample(half)
    assert math.hypot(crossing.x, crossing.y) < 1e-3
    tracker = ProgressTracker(trajectory, window=0.25)
    # Walk a point along the path 2 cm to its left, 1.5 cm per step (0.3 m/s at 20 Hz).
    for s_true in np.arange(0.0, trajectory.length, 0.015):
        point = trajectory.sample(s_true)
        x = point.x - 0.02 * math.sin(point.theta)
        y = point.y + 0.02 * math.cos(point.theta)
        assert tracker.update(x, y).s == pytest.approx(s_true, abs=0.005)
    # Just past the crossing on the other branch, an unrestricted search takes that branch;
    # the tracker, arriving along its own branch, stays on it.
    other = trajectory.sample(0.02)
    assert trajectory.closest_s(other.x, other.y) == pytest.approx(0.02, abs=1e-3)
    tracker.reset(half - 0.05)
    assert tracker.update(other.x, other.y).s == pytest.approx(half, abs=0.03)


def test_forward_only_closest_point_never_moves_back():
    trajectory = load_trajectory('paper')
    tracker = ProgressTracker(trajectory, window=0.25)
    tracker.update(0.0, 0.5)
    s_then = tracker.s
    assert tracker.update(0.0, 0.0).s == s_then      # the robot backed off: progress holds


def test_tracking_error_signs_and_heading_wrap():
    trajectory = load_trajectory('straight')
    point = trajectory.sample(1.0)
    error = point.error_of(1.2, 0.1, 2.0 * math.pi - 0.1)
    assert error.along == pytest.approx(0.2)
    assert error.cross == pytest.approx(0.1)          # left of a path along +x is +y
    assert error.heading == pytest.approx(-0.1)


def test_waypoints_parse_from_a_string():
    assert parse_waypoints('0,0 0,1  1,0') == ((0.0, 0.0), (0.0, 1.0), (1.0, 0.0))
    assert parse_waypoints('0,0;1.5,-2') == ((0.0, 0.0), (1.5, -2.0))


@pytest.mark.parametrize('text, fragment', [('0,0', 'at least two'), ('0,0 1', "'1'"),
                                            ('0,0 1,x', "'1,x'"), ('0,0 1,2,3', "'1,2,3'"),
                                            ('0,0 nan,1', 'not finite')])
def test_bad_waypoint_strings_are_named(text, fragment):
    with pytest.raises(ValueError, match=fragment):
        parse_waypoints(text)


@pytest.mark.parametrize('points, fragment', [([(0.0, 0.0)], 'at least 2'),
                                              ([(0, 0), (0, 0), (1, 0)], 'coincide'),
                                              ([(0, 0), (float('nan'), 1)], 'finite'),
                                              ([(0, 0, 0), (1, 1, 1)], 'pairs')])
def test_bad_waypoints_raise_a_clear_error(points, fragment):
    with pytest.raises(ValueError, match=fragment):
        Trajectory(points)


@pytest.mark.parametrize('name', ['paper', 'straight', 'square', 'figure8'])
def test_every_trajectory_file_loads(name):
    config = load_trajectory_config(name)
    trajectory = load_trajectory(name)
    assert trajectory.length > 1.0
    if config.closed:
        assert math.hypot(trajectory.goal.x - trajectory.start_pose().x,
                          trajectory.goal.y - trajectory.start_pose().y) < 1e-9


def test_waypoints_from_the_command_line_keep_the_files_profile():
    trajectory = load_trajectory('paper', waypoints='0,0 2,0')
    assert trajectory.length == pytest.approx(2.0)
    assert trajectory.profile == load_trajectory_config('paper').profile


def test_unknown_trajectory_and_bad_keys_are_named(tmp_path):
    with pytest.raises(ConfigError, match='figure8'):
        load_trajectory('no_such_path')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('waypoints: [[0, 0], [1, 0]]\nprofile: {max_sped: 0.3}\n')
    with pytest.raises(ConfigError, match='max_sped'):
        load_trajectory(bad)
    bad.write_text('waypoints: [[0, 0], [1, 0, 2]]\n')
    with pytest.raises(ConfigError, match='pair'):
        load_trajectory(bad)


# The scalar queries (one arc length per call, as the controllers ask) evaluate the splines'
# pieces and the tables on Python floats; they must give what scipy's and numpy's evaluation of
# the same pieces and tables gives, to rounding, at the ends and beyond them too.
TIGHT = 1e-12


def close_to(expected, got):
    return abs(got - expected) <= TIGHT * max(1.0, abs(expected))


def queries_around(breaks, rng, count=400):
    """Random points over the breakpoints' span and half a span beyond each end, the
    breakpoints themselves, the ends and points an ulp inside and outside them."""
    start, end = breaks[0], breaks[-1]
    span = end - start
    return np.concatenate([rng.uniform(start - 0.5 * span, end + 0.5 * span, count), breaks,
                           [start, end, np.nextafter(start, -np.inf), np.nextafter(end, np.inf),
                            np.nextafter(start, np.inf), np.nextafter(end, -np.inf)]]).tolist()


@pytest.mark.parametrize('bc_type', ['not-a-knot', 'natural', 'clamped', 'periodic'])
def test_piecewise_cubic_equals_scipy_on_and_beyond_the_pieces(bc_type):
    rng = np.random.default_rng(11)
    u = np.concatenate([[0.0], np.cumsum(rng.uniform(0.1, 1.0, 9))])
    values = rng.normal(size=(10, 2))
    if bc_type == 'periodic':
        values[-1] = values[0]
    spline = CubicSpline(u, values, bc_type=bc_type)
    coordinates = [PiecewiseCubic(spline, 0), PiecewiseCubic(spline, 1)]
    for q in queries_around(u, rng):
        expected = [spline(q, nu) for nu in (0, 1, 2)]
        for dim, coordinate in enumerate(coordinates):
            got = coordinate.with_derivatives(q)
            for nu in (0, 1, 2):
                assert close_to(expected[nu][dim], got[nu]), (bc_type, q, dim, nu)
            assert coordinate(q) == got[0]


def test_piecewise_cubic_of_a_one_dimensional_spline_equals_scipy_and_passes_nan_through():
    spline = CubicSpline([0.0, 1.0, 3.0, 4.0], [0.0, 2.0, -1.0, 0.5])
    cubic = PiecewiseCubic(spline)
    for q in queries_around(spline.x, np.random.default_rng(2)):
        assert close_to(float(spline(q)), cubic(q))
    assert math.isnan(cubic(math.nan))
    assert all(math.isnan(value) for value in cubic.with_derivatives(math.nan))


def test_scalar_interp_equals_numpys_inside_at_and_beyond_the_ends():
    rng = np.random.default_rng(5)
    xs = np.cumsum(rng.uniform(0.01, 1.0, 50))
    ys = rng.normal(size=50)
    for x in queries_around(xs, rng) + [-math.inf, math.inf]:
        assert close_to(float(np.interp(x, xs, ys)), interp(x, xs.tolist(), ys.tolist()))
    assert math.isnan(interp(math.nan, xs.tolist(), ys.tolist()))


def test_scalar_wrap_equals_the_array_wrap():
    angles = np.concatenate([np.random.default_rng(3).uniform(-20.0, 20.0, 2000),
                             np.arange(-7, 8) * math.pi, [0.0, -0.0, 1e-300, -1e-300]])
    wrapped = wrap_angle(angles)                     # the numpy path, on the array
    for angle, expected in zip(angles.tolist(), wrapped.tolist()):
        assert wrap_angle_float(angle) == pytest.approx(expected, abs=TIGHT)
    assert wrap_angle_float(-math.pi) == math.pi


@pytest.mark.parametrize('name', ['paper', 'square', 'figure8'])
def test_sample_equals_the_array_evaluation_and_clamps_beyond_the_ends(name):
    """sample(s) on floats against sampled() (scipy and numpy on arrays) at arbitrary arc
    lengths, and the clamping of s below 0 and beyond the length."""
    trajectory = load_trajectory(name)
    samples = trajectory.sampled(0.0137)
    for k, s in enumerate(samples.s.tolist()):
        point = trajectory.sample(s)
        expected = (samples.x[k], samples.y[k], samples.theta[k], samples.kappa[k], samples.v[k])
        got = (point.x, point.y, point.theta, point.kappa, point.v)
        assert all(close_to(e, g) for e, g in zip(expected, got)), (s, expected, got)
        assert trajectory.heading_at(s) == point.theta
        assert close_to(s, trajectory.s_at_time(point.t))
    assert trajectory.sample(-1.0) == trajectory.sample(0.0)
    assert trajectory.sample(trajectory.length + 1.0) == trajectory.sample(trajectory.length)
    assert trajectory.heading_at(-1.0) == trajectory.sample(0.0).theta
    assert trajectory.s_at_time(-1.0) == 0.0
