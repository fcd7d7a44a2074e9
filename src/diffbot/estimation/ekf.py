"""diffbot's Extended Kalman Filter for a differential-drive robot (the paper's section III, corrected).

State (paper eq 6, plus a gyro bias): x = [x, y, theta, v_r, v_l, b_g]
  x, y: m in odom; theta: rad, CCW from odom's x axis (REP-103), continuous;
  v_r, v_l: wheel ground speeds, m/s; b_g: gyro yaw-rate bias, rad/s (dropped when disabled).
Input (paper eq 7): commanded wheel speeds, m/s, from the last cmd_vel.

Differences from the paper, equation by equation, are in docs/math.md. In short: the pose moves
along the exact arc of the wheel speeds (not eq 8's y-forward Euler step), the Jacobian F carries
the theta derivatives eq 8 omits, the wheel speeds follow the command through a first-order lag
(not eq 9's v + u), the gyro observes the body rate (v_r - v_l) / W plus the bias (not eq 12's
rate times dt), dt comes from the stamps, innovations of angles are wrapped, the covariance update
is Joseph's form, and each update is gated by its Mahalanobis distance.

The arithmetic (the model, the prediction, the update) is in ``ekf_math``, compiled with numba;
this class keeps time, the measurement door and the counting. ``ekf_dense.DenseEkf`` computes the
same with numpy matrices, as the original code did; test/test_bench.py holds the two together and
docs/performance.md has the costs.
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from typing import Optional

import numpy as np

from diffbot.estimation import ekf_math
from diffbot.estimation.measurement import ANGULAR, Measurement
from diffbot.kinematics import RobotGeometry, body_from_wheels, wheels_from_body
from diffbot.types import BodyTwist, Estimate, Pose2D

X, Y, TH, VR, VL, BG = range(6)   # as ekf_math

_REJECTION = {ekf_math.SINGULAR: 'singular', ekf_math.GATED: 'gate', ekf_math.NUMERIC: 'numeric'}


@dataclass(frozen=True)
class EkfConfig:
    """Tuning of the EKF (config/estimation.yaml, section ``ekf``).

    use_gyro_bias: estimate the gyro's yaw-rate bias as a sixth state.
    use_commands: let commanded wheel speeds drive the prediction (paper eq 7); otherwise the
      wheel speeds are a random walk.
    track_width_multiplier: effective over geometric track width for the body's turn rate,
      omega = (v_r - v_l) / (multiplier * W). Wheels scrub sideways in turns, so a robot turns less
      than its wheel speeds claim; calibrate it from in-place turns measured by the gyro
      (docs/math.md). 1 is the ideal geometry.
    command_time_constant: s, how fast the wheel-speed loop makes a wheel follow its command.
    wheel_speed_noise: (m/s)^2 per s, random-walk intensity of each wheel speed (unmodelled
      acceleration, slip).
    wheel_slip_variance_per_metre: m^2 per m rolled, each wheel's ground-distance error.
    bias_random_walk: (rad/s)^2 per s, drift intensity of the gyro bias.
    initial_position_sigma: m. initial_heading_sigma: rad. initial_speed_sigma: m/s.
    initial_bias_sigma: rad/s.
    gate_sigma: a measurement whose Mahalanobis distance exceeds this is rejected (0 disables).
    max_prediction_step: s, longer gaps are predicted in steps no longer than this.
    reorder_tolerance: s, a measurement at most this much older than the filter is fused without
      predicting backwards; an older one is rejected.
    clock_jump_back: s, a stamp this much before the filter's time means the clock jumped back
      (bag loop, sim reset): the filter resets to its initial state at the new time.
    """
    use_gyro_bias: bool = True
    use_commands: bool = True
    track_width_multiplier: float = 1.0
    command_time_constant: float = 0.1
    wheel_speed_noise: float = 0.05
    wheel_slip_variance_per_metre: float = 1e-4
    bias_random_walk: float = 1e-6
    initial_position_sigma: float = 1e-3
    initial_heading_sigma: float = 1e-3
    initial_speed_sigma: float = 0.05
    initial_bias_sigma: float = 0.03
    gate_sigma: float = 5.0
    max_prediction_step: float = 0.05
    reorder_tolerance: float = 0.05
    clock_jump_back: float = 1.0

    def __post_init__(self):
        for name in ('track_width_multiplier', 'command_time_constant', 'max_prediction_step', 'initial_position_sigma',
                     'initial_heading_sigma', 'initial_speed_sigma', 'initial_bias_sigma'):
            if not getattr(self, name) > 0:
                raise ValueError(f'{name} must be positive')
        for name in ('wheel_speed_noise', 'wheel_slip_variance_per_metre', 'bias_random_walk',
                     'gate_sigma', 'reorder_tolerance', 'clock_jump_back'):
            if not getattr(self, name) >= 0:
                raise ValueError(f'{name} must not be negative')


class Ekf:
    """The EKF. Feed it with ``predict(t)``-free calls: ``update(measurement)`` predicts to the
    measurement's stamp first; ``set_command`` sets the input from then on.

    Attributes: x (n,), P (n, n), t (s, the time x and P refer to, None before the first input),
    rejected (Counter of rejected measurements by ``source/reason``), resets (clock jumps),
    model (the values of ekf_math.MODEL_PARAMETERS).
    """

    name = 'ekf'

    def __init__(self, geometry: RobotGeometry = RobotGeometry(), config: EkfConfig = EkfConfig(),
                 initial_pose: Pose2D = Pose2D(0.0, 0.0, 0.0)):
        self.geometry = geometry
        self.config = config
        self.initial_pose = initial_pose
        self.n = 6 if config.use_gyro_bias else 5
        ekf_math.prepare(self.n)
        self.turn_track_width = geometry.track_width * config.track_width_multiplier   # m, W_eff
        self.model = np.array([self.turn_track_width, config.command_time_constant,        # MODEL_PARAMETERS
                                config.wheel_slip_variance_per_metre, config.wheel_speed_noise, config.bias_random_walk])
        self._observations: dict = {}
        self.rejected: Counter = Counter()
        self.resets = 0
        self.updates = 0
        self.reset()

    # ----------------------------------------------------------------- state handling
    def reset(self, t: Optional[float] = None) -> None:
        """Back to the initial pose, at rest, with the initial covariance; time t (s) or unset."""
        c = self.config
        self.x = np.zeros(self.n)
        self.x[[X, Y, TH]] = self.initial_pose.x, self.initial_pose.y, self.initial_pose.theta
        sig = [c.initial_position_sigma, c.initial_position_sigma, c.initial_heading_sigma,
               c.initial_speed_sigma, c.initial_speed_sigma, c.initial_bias_sigma][:self.n]
        self.P = np.diag(np.square(sig))
        self.t = t
        self._command = np.full(2, math.nan)          # commanded (v_r, v_l), m/s; NaN: none yet
        self.yaw_initialised = False

    def set_command(self, cmd: BodyTwist) -> None:
        """Take a body velocity command (cmd_vel) as the input u = (v_r, v_l) of paper eq 7."""
        if self.config.use_commands and math.isfinite(cmd.v) and math.isfinite(cmd.omega):
            self._command = np.array(wheels_from_body(cmd.v, cmd.omega, self.geometry.track_width))

    @property
    def u(self) -> Optional[tuple[float, float]]:
        """The input: commanded wheel speeds (v_r, v_l), m/s; None before the first command."""
        return None if math.isnan(self._command[0]) else tuple(self._command.tolist())

    # ----------------------------------------------------------------- prediction
    def predict(self, t: float) -> None:
        """Propagate x and P to time t (s); gaps longer than max_prediction_step are split."""
        if self.t is None:
            self.t = t
            return
        if t > self.t:
            ekf_math.predict(self.x, self.P, t - self.t, self.config.max_prediction_step, self._command, self.model)
            self.t = t

    def transition(self, x: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The motion model over dt seconds: x_new = f(x, u), its Jacobian F = df/dx, and Q.

        Pose: the exact arc driven by the wheel speeds (replaces eq 8). Wheel speeds: a first-order
        lag towards the command u with the speed loop's time constant (replaces eq 9's v + u), or
        constant when no command is known. Q: slip noise on each wheel's distance, mapped onto the
        pose; random walks of the wheel speeds and the gyro bias. (ekf_math.transition.)
        """
        return ekf_math.transition(np.asarray(x, dtype=float), float(dt), self._command, self.model)

    # ----------------------------------------------------------------- the measurement door
    def observation_row(self, quantity: str) -> np.ndarray:
        """Row of H for one named quantity (all quantities are linear in the state)."""
        h = np.zeros(self.n)
        W = self.turn_track_width
        if quantity == 'v_right':
            h[VR] = 1.0
        elif quantity == 'v_left':
            h[VL] = 1.0
        elif quantity == 'v':
            h[VR] = h[VL] = 0.5
        elif quantity == 'omega':
            h[VR], h[VL] = 1.0 / W, -1.0 / W
        elif quantity == 'yaw_rate':
            h[VR], h[VL] = 1.0 / W, -1.0 / W
            if self.n == 6:
                h[BG] = 1.0
        elif quantity == 'yaw':
            h[TH] = 1.0
        else:
            raise ValueError(f'unknown quantity {quantity!r}')
        return h

    def observation(self, quantities: tuple) -> tuple[np.ndarray, np.ndarray]:
        """H (m, n) and the mask of the angular quantities, for a tuple of quantities; built once
        per tuple (every quantity is linear in the state, so H is constant)."""
        obs = self._observations.get(quantities)
        if obs is None:
            obs = (np.array([self.observation_row(q) for q in quantities]),
                   np.array([q in ANGULAR for q in quantities]))
            self._observations[quantities] = obs
        return obs

    def update(self, m: Measurement) -> bool:
        """Fuse one measurement; return False (and count why) when it is rejected.

        The textbook update (ekf_math.fuse): innovation y = z - H x (angles wrapped),
        S = H P H^T + R, gate on y^T S^-1 y, K = P H^T S^-1, x <- x + K y, Joseph's form for P.
        """
        if not self._advance_to(m):
            return False
        if 'yaw' in m.quantities and not self.yaw_initialised:
            self._initialise_yaw(m)
        H, angular = self.observation(m.quantities)
        outcome = ekf_math.fuse(self.x, self.P, H, m.z, m.R, angular, self.config.gate_sigma)
        if outcome != ekf_math.FUSED:
            self.rejected[f'{m.source}/{_REJECTION[outcome]}'] += 1
            return False
        self.updates += 1
        return True

    def _advance_to(self, m: Measurement) -> bool:
        """Predict to the measurement's stamp; handle stamps from the past."""
        if self.t is None:
            self.t = m.stamp
            return True
        lag = self.t - m.stamp
        if lag > self.config.clock_jump_back:
            self.resets += 1
            self.reset(m.stamp)
            return True
        if lag > self.config.reorder_tolerance:
            self.rejected[f'{m.source}/late'] += 1
            return False
        self.predict(m.stamp)
        return True

    def _initialise_yaw(self, m: Measurement) -> None:
        """The first absolute yaw sets the heading: the estimate then reports the IMU's heading."""
        i = m.quantities.index('yaw')
        self.x[TH] = m.z[i]
        self.P[TH, :] = 0.0
        self.P[:, TH] = 0.0
        self.P[TH, TH] = m.R[i, i]
        self.yaw_initialised = True

    # ----------------------------------------------------------------- output
    def estimate(self) -> Estimate:
        """The current estimate (pose in odom, twist in base_link) with covariances."""
        return estimate_from_state(self.t if self.t is not None else 0.0, self.x, self.P, self.turn_track_width,
                                   self.name)

    @property
    def gyro_bias(self) -> float:
        """Estimated gyro bias, rad/s (0 when the bias state is off)."""
        return float(self.x[BG]) if self.n == 6 else 0.0


def estimate_from_state(t: float, x: np.ndarray, P: np.ndarray, turn_track_width: float,
                        source: str = Ekf.name) -> Estimate:
    """The Estimate of the EKF's state x (n,) and covariance P (n, n) at time t (s): the pose,
    and the body twist (v, omega) of the wheel speeds with its covariance; turn_track_width: m."""
    px, py, th, v_r, v_l = x[:5].tolist()
    W = turn_track_width
    v, omega = body_from_wheels(v_r, v_l, W)
    (rr, rl), (lr, ll) = P[VR:VL + 1, VR:VL + 1].tolist()
    # J P_wheels J^T with J = d(v, omega)/d(v_r, v_l) = [[1/2, 1/2], [1/W, -1/W]]
    var_v = 0.25 * (rr + rl + lr + ll)
    cov_v_omega = 0.5 * (rr - rl + lr - ll) / W
    var_omega = (rr - rl - lr + ll) / (W * W)
    return Estimate(stamp=t, x=px, y=py, theta=th, v=v, omega=omega, pose_cov=P[:3, :3].copy(),
                    twist_cov=np.array([[var_v, cov_v_omega], [cov_v_omega, var_omega]]), source=source)
