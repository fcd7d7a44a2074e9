"""Reference trajectories: a cubic spline through waypoints, parameterised by arc length.

The paper (section V.B) fits cubic functions through chosen points and takes the closest point
on the curve as the desired state. Here the spline is fitted over the chord-length parameter u
(scipy CubicSpline, one per coordinate), then re-parameterised by arc length s by Gauss-Legendre
quadrature of |r'(u)|. Every point carries its heading theta (rad, REP-103, wrapped to (-pi, pi]),
signed curvature kappa (1/m, positive turning left) and the speed profile's v (m/s) and time t (s).

The speed profile is the slowest of: max_speed; the lateral-acceleration and turn-rate limits of
the curvature (v <= sqrt(a_lat / |kappa|), v <= omega_max / |kappa|); acceleration from
start_speed at s = 0; deceleration to rest at s = length (a smooth stop: v = sqrt(2 a (L - s))).

``ProgressTracker`` finds the closest point while moving forward only, inside a window, so a
self-crossing path (figure eight) never jumps to the other branch.

A controller queries one arc length at a time, several times per step. Those scalar queries
evaluate the splines' own polynomial pieces on Python floats (``PiecewiseCubic``) and the
tables by a scalar linear interpolation (``interp``): the same arithmetic as scipy's and
numpy's, bit for bit, without the microseconds each numpy or scipy call costs on a 0-d array.
Array queries (``sampled``, the tables) still go through scipy.
"""
from __future__ import annotations

import bisect
import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np
from scipy.interpolate import CubicSpline

from diffbot.config import CONFIG_DIR, ConfigError, from_mapping, load_yaml
from diffbot.kinematics import wrap_angle, wrap_angle_float
from diffbot.types import Pose2D

TRAJECTORY_DIR = CONFIG_DIR / 'trajectories'

PAPER_WAYPOINTS = ((0.0, 0.0), (0.0, 1.0), (1.0, 0.0))   # section V.B

BOUNDARY_CONDITIONS = ('not-a-knot', 'natural', 'clamped')

_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(5)


@dataclass(frozen=True)
class SpeedProfile:
    """Limits that shape the reference speed along the path.

    max_speed: m/s (the course's Vmax, 0.2). start_speed: m/s at s = 0, so that the reference
    moves from the first step. max_accel, max_decel: m/s^2 along the path (the stop at the end
    uses max_decel). max_lateral_accel: m/s^2, v^2 |kappa| <= this. max_turn_rate: rad/s,
    v |kappa| <= this. table_step: m, spacing of the tables used for the profile and the
    closest-point search.
    """
    max_speed: float = 0.2
    start_speed: float = 0.05
    max_accel: float = 0.2
    max_decel: float = 0.2
    max_lateral_accel: float = 0.1
    max_turn_rate: float = 1.5
    table_step: float = 0.005

    def __post_init__(self):
        for name in ('max_speed', 'max_accel', 'max_decel', 'max_lateral_accel', 'max_turn_rate',
                     'table_step'):
            if not getattr(self, name) > 0.0:
                raise ValueError(f'{name} must be positive, got {getattr(self, name)!r}')
        if not 0.0 < self.start_speed <= self.max_speed:
            raise ValueError(f'start_speed must be in (0, max_speed], got {self.start_speed!r}')


@dataclass(frozen=True)
class TrajectoryConfig:
    """A trajectory file (config/trajectories/NAME.yaml).

    waypoints: (x, y) pairs in odom, m. closed: join the last waypoint back to the first with a
    periodic spline (one lap, the goal is the start). boundary: scipy CubicSpline end condition
    of an open path. profile: the speed profile.
    """
    waypoints: tuple[tuple[float, ...], ...] = PAPER_WAYPOINTS
    closed: bool = False
    boundary: str = 'not-a-knot'
    description: str = ''
    profile: SpeedProfile = field(default_factory=SpeedProfile)

    def __post_init__(self):
        for i, point in enumerate(self.waypoints):
            if len(point) != 2:
                raise ValueError(f'waypoints[{i}] must be a pair x, y, got {point!r}')
        if self.boundary not in BOUNDARY_CONDITIONS:
            raise ValueError(f'boundary must be one of {", ".join(BOUNDARY_CONDITIONS)}, '
                             f'got {self.boundary!r}')


@dataclass(frozen=True)
class TrackingError:
    """A pose's error against a reference point, in the reference's path frame.

    along: m, ahead of the reference along its tangent. cross: m, to the left of the path
    (positive left, REP-103). heading: rad, robot heading minus path heading, wrapped.
    """
    along: float
    cross: float
    heading: float


@dataclass(frozen=True)
class ReferencePoint:
    """One point of a trajectory.

    s: arc length from the start, m. x, y: m in odom. theta: path heading, rad, wrapped.
    kappa: signed curvature, 1/m, positive turning left. v: reference speed, m/s.
    t: time at which the speed profile reaches this point, s from the start.
    """
    s: float
    x: float
    y: float
    theta: float
    kappa: float
    v: float
    t: float

    @property
    def pose(self) -> Pose2D:
        return Pose2D(self.x, self.y, self.theta)

    @property
    def omega(self) -> float:
        """Reference turn rate v * kappa, rad/s."""
        return self.v * self.kappa

    def error_of(self, x: float, y: float, theta: float) -> TrackingError:
        """The error of pose (x, y, theta) in this point's path frame."""
        dx, dy = x - self.x, y - self.y
        c, s = math.cos(self.theta), math.sin(self.theta)
        return TrackingError(c * dx + s * dy, -s * dx + c * dy,
                             wrap_angle_float(theta - self.theta))


@dataclass(frozen=True)
class ReferenceSamples:
    """A trajectory sampled at a fixed arc-length step: one array per column of reference.csv."""
    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    kappa: np.ndarray
    v: np.ndarray

    COLUMNS = ('s', 'x', 'y', 'theta', 'kappa', 'v')

    def as_array(self) -> np.ndarray:
        """(N, 6) array in the order of COLUMNS."""
        return np.column_stack([getattr(self, name) for name in self.COLUMNS])


class PiecewiseCubic:
    """One coordinate of a scipy CubicSpline, evaluated at one point at a time on Python floats.

    Uses the spline's own breakpoints and coefficients (spline.x, spline.c[:, :, dim]): the
    piece i with x[i] <= u < x[i+1] (the last one closed; beyond the ends the end pieces go on),
    a periodic spline's u first wrapped into its period, and each piece's terms summed in the
    order scipy's PPoly evaluation sums them (c3 + c2 d + c1 d^2 + c0 d^3 with d = u - x[i], and
    the derivatives' terms with their factors), so the values equal scipy's bit for bit.
    """

    def __init__(self, spline: CubicSpline, dim: int = 0):
        if spline.c.shape[0] != 4:
            raise ValueError(f'expected a cubic spline, got degree {spline.c.shape[0] - 1}')
        coefficients = spline.c.reshape(4, spline.c.shape[1], -1)[:, :, dim]
        self.breaks = spline.x.tolist()
        self.pieces = [tuple(piece) for piece in coefficients.T.tolist()]   # (c0, c1, c2, c3)
        self.periodic = spline.extrapolate == 'periodic'

    def __call__(self, u: float) -> float:
        """The spline's value at u: spline(u)."""
        (c0, c1, c2, c3), d = self._piece(u)
        return c3 + c2 * d + c1 * (d * d) + c0 * (d * d * d)

    def with_derivatives(self, u: float) -> tuple[float, float, float]:
        """The spline's value, first and second derivative at u: spline(u), spline(u, 1) and
        spline(u, 2)."""
        (c0, c1, c2, c3), d = self._piece(u)
        return (c3 + c2 * d + c1 * (d * d) + c0 * (d * d * d),
                c2 + c1 * d * 2.0 + c0 * (d * d) * 3.0,
                c1 * 2.0 + c0 * d * 6.0)

    def _piece(self, u: float) -> tuple[tuple[float, float, float, float], float]:
        """The coefficients of the piece that holds u and u's offset into it."""
        breaks = self.breaks
        if self.periodic:
            u = breaks[0] + (u - breaks[0]) % (breaks[-1] - breaks[0])
        i = bisect.bisect_right(breaks, u) - 1
        if i < 0:
            i = 0
        elif i >= len(self.pieces):
            i = len(self.pieces) - 1
        return self.pieces[i], u - breaks[i]


def _heading(dx: float, dy: float) -> float:
    """The heading (rad) of the tangent (dx, dy), by numpy's arctan2 as on the array path.

    math.atan2 would save 0.7 us a call, but numpy's own (vectorised) arctan2 differs from it
    in the last bit for a few percent of headings, which the closed loop's quantised encoders
    can carry into millimetres; numpy's keeps scalar and array queries identical.
    """
    return float(np.arctan2(dy, dx))


def interp(x: float, xs: list[float], ys: list[float]) -> float:
    """np.interp for one float x over ascending breakpoints xs (Python lists): ys[0] below xs[0],
    ys[-1] above xs[-1], NaN for NaN, and numpy's formula (and result) in between."""
    if math.isnan(x):
        return x
    if x <= xs[0]:
        return ys[0]
    if x >= xs[-1]:
        return ys[-1]
    j = bisect.bisect_right(xs, x) - 1             # xs[j] <= x < xs[j + 1]
    if xs[j] == x:
        return ys[j]
    slope = (ys[j + 1] - ys[j]) / (xs[j + 1] - xs[j])
    return slope * (x - xs[j]) + ys[j]


class Trajectory:
    """A cubic-spline path through waypoints with a speed profile.

    waypoints: (N, 2) array-like, m in odom, N >= 2 (N >= 3 distinct points when closed).
    Consecutive waypoints must differ. Build from files with ``load_trajectory``.
    """

    def __init__(self, waypoints, profile: SpeedProfile = SpeedProfile(), closed: bool = False,
                 boundary: str = 'not-a-knot'):
        points = np.asarray(waypoints, dtype=float)
        if points.ndim != 2 or points.shape[1] != 2:
            raise ValueError(f'waypoints must be a list of (x, y) pairs, got shape {points.shape}')
        if not np.all(np.isfinite(points)):
            raise ValueError('waypoints must be finite numbers')
        if closed and np.allclose(points[0], points[-1]):
            points = points[:-1]
        if len(points) < (3 if closed else 2):
            raise ValueError(f'a {"closed" if closed else "open"} trajectory needs at least '
                             f'{3 if closed else 2} waypoints, got {len(points)}')
        if closed:
            points = np.vstack([points, points[:1]])
        chords = np.linalg.norm(np.diff(points, axis=0), axis=1)
        if np.any(chords < 1e-6):
            i = int(np.argmin(chords))
            raise ValueError(f'waypoints {i} and {i + 1} coincide ({points[i].tolist()})')
        if boundary not in BOUNDARY_CONDITIONS:
            raise ValueError(f'boundary must be one of {", ".join(BOUNDARY_CONDITIONS)}')
        self.waypoints = points
        self.closed = closed
        self.profile = profile
        u = np.concatenate([[0.0], np.cumsum(chords)])
        self._spline = CubicSpline(u, points, bc_type='periodic' if closed else boundary)
        self._path_x = PiecewiseCubic(self._spline, 0)      # x(u), m
        self._path_y = PiecewiseCubic(self._spline, 1)      # y(u), m
        self._build_arc_length(u)
        self._build_tables()

    # -- construction --------------------------------------------------------------------------
    def _speed_along_u(self, u: np.ndarray) -> np.ndarray:
        return np.linalg.norm(self._spline(u, 1), axis=-1)

    def _build_arc_length(self, knots: np.ndarray) -> None:
        """s(u) on a fine grid by 5-point Gauss-Legendre per cell, and its inverse u(s)."""
        cells_per_knot = max(8, int(math.ceil(knots[-1] / len(knots) / 0.002)))
        u = np.unique(np.concatenate([np.linspace(a, b, cells_per_knot + 1)
                                      for a, b in zip(knots[:-1], knots[1:])]))
        if np.min(self._speed_along_u(u)) < 1e-3:
            raise ValueError('the waypoints make the spline stop and turn back (a cusp); '
                             'space them more evenly')
        half = 0.5 * np.diff(u)
        mid = 0.5 * (u[:-1] + u[1:])
        nodes = mid[:, None] + half[:, None] * _GAUSS_NODES[None, :]
        ds = half * (self._speed_along_u(nodes) @ _GAUSS_WEIGHTS)
        s = np.concatenate([[0.0], np.cumsum(ds)])
        self.length = float(s[-1])
        self._u_of_s = CubicSpline(s, u)
        self._u_at = PiecewiseCubic(self._u_of_s)

    def _geometry(self, s: np.ndarray):
        u = self._u_of_s(np.clip(s, 0.0, self.length))
        p, d1, d2 = self._spline(u), self._spline(u, 1), self._spline(u, 2)
        speed = np.linalg.norm(d1, axis=-1)
        kappa = (d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]) / speed ** 3
        theta = np.arctan2(d1[..., 1], d1[..., 0])
        return p[..., 0], p[..., 1], theta, kappa

    def _geometry_at(self, s: float) -> tuple[float, float, float, float]:
        """``_geometry`` for one arc length s (m) within [0, length], on floats."""
        u = self._u_at(s)
        x, dx, ddx = self._path_x.with_derivatives(u)
        y, dy, ddy = self._path_y.with_derivatives(u)
        speed = math.sqrt(dx * dx + dy * dy)
        kappa = (dx * ddy - dy * ddx) / speed ** 3
        return x, y, _heading(dx, dy), kappa

    def _build_tables(self) -> None:
        prof = self.profile
        n = max(2, int(math.ceil(self.length / prof.table_step)) + 1)
        s = np.linspace(0.0, self.length, n)
        x, y, theta, kappa = self._geometry(s)
        bend = np.maximum(np.abs(kappa), 1e-9)
        v = np.minimum.reduce([np.full(n, prof.max_speed),
                               np.sqrt(prof.max_lateral_accel / bend),
                               prof.max_turn_rate / bend])
        ds = np.diff(s)
        v[0] = min(v[0], prof.start_speed)
        for i in range(1, n):                       # forward pass: acceleration limit
            v[i] = min(v[i], math.sqrt(v[i - 1] ** 2 + 2.0 * prof.max_accel * ds[i - 1]))
        v[-1] = 0.0
        for i in range(n - 2, -1, -1):              # backward pass: deceleration to rest
            v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2.0 * prof.max_decel * ds[i]))
        # Constant acceleration within a cell: dt = 2 ds / (v_i + v_i+1), finite at the stop.
        t = np.concatenate([[0.0], np.cumsum(2.0 * ds / (v[:-1] + v[1:]))])
        self._s, self._x, self._y, self._theta, self._kappa = s, x, y, theta, kappa
        self._v2, self._t = v * v, t
        self.duration = float(t[-1])
        self._s_list, self._t_list, self._v2_list = s.tolist(), t.tolist(), self._v2.tolist()
        self._chord_x, self._chord_y = np.diff(x), np.diff(y)        # table point i to i + 1, m
        self._chord_squared = self._chord_x * self._chord_x + self._chord_y * self._chord_y

    # -- queries -------------------------------------------------------------------------------
    def sample(self, s: float) -> ReferencePoint:
        """The reference point at arc length s (m), clamped to [0, length]."""
        s = min(max(float(s), 0.0), self.length)
        x, y, theta, kappa = self._geometry_at(s)
        return ReferencePoint(s, x, y, theta, kappa,
                              math.sqrt(interp(s, self._s_list, self._v2_list)),
                              interp(s, self._s_list, self._t_list))

    def heading_at(self, s: float) -> float:
        """The path heading (rad) at arc length s (m), clamped to [0, length]: sample(s).theta."""
        u = self._u_at(min(max(float(s), 0.0), self.length))
        _, dx, _ = self._path_x.with_derivatives(u)
        _, dy, _ = self._path_y.with_derivatives(u)
        return _heading(dx, dy)

    def sample_at_time(self, t: float) -> ReferencePoint:
        """The point the speed profile reaches t seconds after the start (clamped to the end)."""
        return self.sample(self.s_at_time(t))

    def s_at_time(self, t: float) -> float:
        """Arc length (m) the speed profile reaches at time t (s), clamped to [0, length]."""
        return interp(float(t), self._t_list, self._s_list)

    def speed_at(self, s):
        """Reference speed (m/s) at arc length s (m, scalar or array). v^2 is interpolated
        linearly in s: constant acceleration within a table cell, as the times assume."""
        speed = np.sqrt(np.interp(s, self._s, self._v2))
        return float(speed) if np.ndim(speed) == 0 else speed

    def sampled(self, step: float = 0.01) -> ReferenceSamples:
        """The trajectory every ``step`` metres (and at its end), for reference.csv."""
        if not step > 0.0:
            raise ValueError(f'step must be positive, got {step!r}')
        s = np.arange(0.0, self.length, step)
        s = np.append(s, self.length) if self.length - s[-1] > 1e-9 else s
        x, y, theta, kappa = self._geometry(s)
        return ReferenceSamples(s, x, y, wrap_angle(theta), kappa, self.speed_at(s))

    @property
    def goal(self) -> Pose2D:
        """The last point of the path with the path's heading there."""
        return self.sample(self.length).pose

    def start_pose(self) -> Pose2D:
        """The first point, facing along the tangent: where the robot starts."""
        return self.sample(0.0).pose

    def max_abs_curvature(self) -> float:
        """Largest |kappa| on the path, 1/m."""
        return float(np.max(np.abs(self._kappa)))

    def closest_s(self, x: float, y: float, s_min: float = 0.0,
                  s_max: Optional[float] = None) -> float:
        """Arc length of the path point closest to (x, y) among s in [s_min, s_max].

        Projects onto the chords of the table (table_step apart): the chord's sagitta,
        table_step^2 |kappa| / 8, is below a tenth of a millimetre for |kappa| < 30 1/m.
        """
        s_max = self.length if s_max is None else s_max
        s_min = min(max(s_min, 0.0), self.length)
        s_max = min(max(s_max, s_min), self.length)
        table_s = self._s_list
        i0 = min(max(bisect.bisect_right(table_s, s_min) - 1, 0), len(table_s) - 2)
        i1 = min(bisect.bisect_left(table_s, s_max), len(table_s) - 1)
        i1 = max(i1, i0 + 1)
        ax, ay = self._x[i0:i1], self._y[i0:i1]
        ex, ey, e2 = self._chord_x[i0:i1], self._chord_y[i0:i1], self._chord_squared[i0:i1]
        frac = np.minimum(np.maximum(((x - ax) * ex + (y - ay) * ey) / e2, 0.0), 1.0)
        dx, dy = ax + frac * ex - x, ay + frac * ey - y
        k = int(np.argmin(dx * dx + dy * dy))
        s = table_s[i0 + k] + float(frac[k]) * (table_s[i0 + k + 1] - table_s[i0 + k])
        return float(min(max(s, s_min), s_max))


class ProgressTracker:
    """The closest path point, searched forward only within a window.

    window: m of path ahead of the last point that the next search may reach. It must exceed
    the distance driven in one control step (0.2 m/s at 10 Hz: 2 cm) and stay shorter than the
    arc between two branches of the path that pass near each other.
    """

    def __init__(self, trajectory: Trajectory, window: float = 0.25, s: float = 0.0):
        if not window > 0.0:
            raise ValueError(f'window must be positive, got {window!r}')
        self.trajectory = trajectory
        self.window = window
        self.s = float(s)

    def reset(self, s: float = 0.0) -> None:
        self.s = float(s)

    def update(self, x: float, y: float) -> ReferencePoint:
        """Advance to the closest point ahead of the last one and return it."""
        self.s = self.trajectory.closest_s(x, y, self.s, self.s + self.window)
        return self.trajectory.sample(self.s)


def parse_waypoints(text: str) -> tuple[tuple[float, float], ...]:
    """Waypoints from a string "x,y x,y ..." (metres); a bad pair raises ValueError naming it."""
    pairs = text.replace(';', ' ').split()
    if len(pairs) < 2:
        raise ValueError(f'expected at least two waypoints "x,y x,y ...", got {text!r}')
    points = []
    for i, pair in enumerate(pairs):
        parts = pair.split(',')
        try:
            if len(parts) != 2:
                raise ValueError
            x, y = float(parts[0]), float(parts[1])
        except ValueError:
            raise ValueError(f'waypoint {i + 1} {pair!r} is not "x,y" with two numbers') from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f'waypoint {i + 1} {pair!r} is not finite')
        points.append((x, y))
    return tuple(points)


def trajectory_from_config(config: TrajectoryConfig) -> Trajectory:
    return Trajectory(config.waypoints, config.profile, config.closed, config.boundary)


def load_trajectory_config(name_or_path: str | Path = 'paper') -> TrajectoryConfig:
    """A TrajectoryConfig from config/trajectories/NAME.yaml or from a YAML file path."""
    path = Path(name_or_path)
    if path.suffix not in ('.yaml', '.yml'):
        path = TRAJECTORY_DIR / f'{name_or_path}.yaml'
        if not path.exists():
            known = sorted(p.stem for p in TRAJECTORY_DIR.glob('*.yaml'))
            raise ConfigError(f'no trajectory named {name_or_path!r} (known: {", ".join(known)})')
    return from_mapping(TrajectoryConfig, load_yaml(path), path.stem)


def load_trajectory(name_or_path: str | Path = 'paper',
                    waypoints: Optional[str] = None) -> Trajectory:
    """A trajectory from a file name or path; ``waypoints`` ("x,y x,y ...") replaces its points
    and keeps its speed profile."""
    config = load_trajectory_config(name_or_path)
    if waypoints is not None:
        config = dataclasses.replace(config, waypoints=parse_waypoints(waypoints), closed=False,
                                     description=f'waypoints {waypoints}')
    return trajectory_from_config(config)
