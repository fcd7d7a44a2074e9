"""A filter alone, fed measurements: diffbot's EKF (``Ekf``) or the paper's (``PaperEkf``).

A facade over the compiled code every estimator runs (diffbot.estimation.step, model): it holds
the filter's settings and state records and takes one ``Measurement`` at a time, for tests and
benchmarks that work on the filter itself. The pipeline (diffbot.estimation.pipeline) is what
turns sensor readings into measurements.
"""
from __future__ import annotations

from collections import Counter
from typing import Optional

import numpy as np

from diffbot.estimation import model, records, step
from diffbot.estimation.config import EkfConfig, EstimationConfig, PaperEkfConfig
from diffbot.estimation.measurement import Measurement
from diffbot.estimation.mount import ImuMount
from diffbot.estimation.settings import initial_state, settings
from diffbot.kinematics import RobotGeometry
from diffbot.types import BodyTwist, Estimate, Pose2D

X, Y, TH, VR, VL, BG = model.X, model.Y, model.TH, model.VR, model.VL, model.BG


class _Filter:
    """An estimator's settings and state, fed Measurements."""

    name = ''

    def __init__(self, geometry: RobotGeometry, config: EstimationConfig, initial_pose: Pose2D):
        self.geometry = geometry
        self.settings = settings(self.name, geometry, config, initial_pose)
        self.state = initial_state(self.settings, ImuMount())
        self.n = int(self.settings[0]['n'])
        self._observations: dict = {}

    @property
    def x(self) -> np.ndarray:
        """The state (a view)."""
        return self.state[0]['x'][:self.n]

    @property
    def P(self) -> np.ndarray:
        """Its covariance (a view)."""
        return self.state[0]['P'][:self.n, :self.n]

    @property
    def t(self) -> Optional[float]:
        """s, the time x and P refer to; None before the first measurement."""
        return float(self.state[0]['t']) if self.state[0]['has_t'] else None

    @t.setter
    def t(self, t: float) -> None:
        self.state[0]['t'], self.state[0]['has_t'] = t, True

    @property
    def rejected(self) -> Counter:
        """Rejected measurements by 'source/reason'."""
        return Counter(records.rejection_counts(self.state[0]['rejected']))

    @property
    def resets(self) -> int:
        return int(self.state[0]['resets'])

    @property
    def updates(self) -> int:
        """Measurements fused."""
        return int(self.state[0]['updates'])

    def set_command(self, cmd: BodyTwist) -> None:
        """A body velocity command (cmd_vel) as the input u = (v_r, v_l) of paper eq 7."""
        step.set_command(self.settings, self.state, cmd.v, cmd.omega)

    def observation(self, quantities: tuple) -> tuple[np.ndarray, np.ndarray]:
        """H (m, n) and the mask of the angular quantities of a tuple of quantity names."""
        obs = self._observations.get(quantities)
        if obs is None:
            codes = np.array([model.QUANTITIES.index(q) for q in quantities], np.int64)
            obs = (step.observation_rows(self.settings, codes), np.array([q in model.ANGULAR for q in quantities]))
            self._observations[quantities] = obs
        return obs

    def observation_row(self, quantity: str) -> np.ndarray:
        """Row of H for one named quantity (all quantities are linear in the state)."""
        return self.observation((quantity,))[0][0]

    def update(self, m: Measurement) -> bool:
        """Fuse one measurement; False (and the reason counted) when it is rejected."""
        H, angular = self.observation(m.quantities)
        return bool(step.update(self.settings, self.state, records.SOURCES.index(m.source), m.stamp, m.z, m.R,
                                H, angular))

    def estimate(self) -> Estimate:
        """The current estimate (pose in odom, twist in base_link) with covariances."""
        out = np.zeros(1, records.ESTIMATE)
        step.write_estimate_of(self.settings, self.state, out)
        return records.estimate_of(out[0], self.name)


class Ekf(_Filter):
    """diffbot's EKF (diffbot.estimation.model): ``predict(t)``, ``update(measurement)``."""

    name = 'ekf'

    def __init__(self, geometry: RobotGeometry = RobotGeometry(), config: EkfConfig = EkfConfig(),
                 initial_pose: Pose2D = Pose2D(0.0, 0.0, 0.0)):
        self.config = config
        super().__init__(geometry, EstimationConfig(ekf=config), initial_pose)

    def predict(self, t: float) -> None:
        """Propagate x and P to time t (s); gaps longer than max_prediction_step are split."""
        step.predict_to(self.settings, self.state, t)

    def transition(self, x: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The motion model over dt seconds: x_new = f(x, u), its Jacobian F = df/dx, and Q
        (model.transition)."""
        return step.transition(self.settings, self.state, np.asarray(x, dtype=float), float(dt))

    @property
    def gyro_bias(self) -> float:
        """Estimated gyro bias, rad/s (0 when the bias state is off)."""
        return float(self.x[BG]) if self.n == 6 else 0.0


class PaperEkf(_Filter):
    """The paper's filter (diffbot.estimation.paper): ``update`` keeps the measurement for its
    fixed-period steps and runs those that are due."""

    name = 'ekf_paper'

    def __init__(self, geometry: RobotGeometry = RobotGeometry(), config: PaperEkfConfig = PaperEkfConfig(),
                 initial_pose: Pose2D = Pose2D(0.0, 0.0, 0.0)):
        self.config = config
        super().__init__(geometry, EstimationConfig(ekf_paper=config), initial_pose)
