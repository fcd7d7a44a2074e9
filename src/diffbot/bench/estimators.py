"""The EKF step (diffbot's EKF, the same model written densely, the paper's filter, filterpy's EKF on
diffbot's model) and a control step of lqr and lqr_paper, in microseconds."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from diffbot.bench.dense_ekf import DenseEkf
from diffbot.bench.figures import BenchSize, Figure, Ratio, cpu
from diffbot.control import load_control_config, make_controller
from diffbot.estimation.config import PaperEkfConfig, load_estimation_config, load_geometry
from diffbot.estimation.ekf import Ekf, PaperEkf
from diffbot.estimation.measurement import Measurement
from diffbot.kinematics import RobotGeometry, wheels_from_body
from diffbot.trajectory import load_trajectory
from diffbot.types import BodyTwist, Estimate


def drive_measurements(steps: int, dt: float = 0.01):
    """Encoder and gyro measurements of a robot on a slow S-curve, every dt seconds."""
    geometry = RobotGeometry()
    enc, gyro, cmds = [], [], []
    rng = np.random.default_rng(3)
    for k in range(steps + 1):
        t = 10.0 + k * dt
        v, omega = 0.2, 0.8 * math.sin(0.5 * t)
        v_r, v_l = wheels_from_body(v, omega, geometry.track_width)
        enc.append(Measurement(t, 'encoders', ('v_right', 'v_left'),
                               [v_r + 0.005 * rng.standard_normal(), v_l + 0.005 * rng.standard_normal()],
                               [[1e-4, 0.0], [0.0, 1e-4]]))
        gyro.append(Measurement(t, 'gyro', ('yaw_rate',), [omega + 0.016 + 0.002 * rng.standard_normal()],
                                [[4e-4]]))
        cmds.append(BodyTwist(t, v, omega))
    return enc, gyro, cmds


class FilterpyEkf:
    """filterpy's ExtendedKalmanFilter on diffbot's model: F, Q and the predicted state from
    ``Ekf.transition``, H from ``Ekf.observation_row`` (filterpy has no gate)."""

    def __init__(self, model):
        self.model = model
        kf = ExtendedKalmanFilter(dim_x=model.n, dim_z=2)
        kf.x = model.x.reshape(-1, 1).copy()
        kf.P = model.P.copy()
        kf.predict_x = self._predict_x
        self.kf, self.t, self._next = kf, None, None
        self._H = {}

    def _predict_x(self, u=0):
        self.kf.x = self._next

    def step(self, t: float, enc, gyro) -> None:
        kf = self.kf
        if self.t is not None and t > self.t:
            x_new, kf.F, kf.Q = self.model.transition(kf.x.ravel(), t - self.t)
            self._next = x_new.reshape(-1, 1)
            kf.predict()
        self.t = t
        for m in (enc, gyro):
            H = self._H.get(m.quantities)
            if H is None:
                H = self._H[m.quantities] = np.array([self.model.observation_row(q) for q in m.quantities])
            kf.dim_z = len(m.quantities)
            kf.update(m.z.reshape(-1, 1), lambda x, H=H: H, lambda x, H=H: H @ x, R=m.R)


def bench_ekf(size: BenchSize) -> tuple[list, list]:
    """us per predict + encoder update + gyro update, for each implementation, run by run."""
    config, geometry = load_estimation_config(), load_geometry()
    enc, gyro, cmds = drive_measurements(size.ekf_steps)
    paper_period = 0.01                    # one paper step per measurement pair, like the others

    def run_filter(filt, predict=True):
        """predict: predict to each stamp first; the paper's filter predicts in its own fixed-period
        loop inside update (eqs 8-12), so it is only updated."""
        filt.set_command(cmds[0])
        filt.update(enc[0])
        filt.update(gyro[0])
        times = []
        for e, g, c in zip(enc[1:], gyro[1:], cmds[1:]):
            filt.set_command(c)
            t0 = cpu()
            if predict:
                filt.predict(e.stamp)
            filt.update(e)
            filt.update(g)
            times.append(cpu() - t0)
        return times

    def run_filterpy():
        model = Ekf(geometry, config.ekf)
        model.set_command(cmds[0])
        fp = FilterpyEkf(model)
        fp.step(enc[0].stamp, enc[0], gyro[0])
        times = []
        for e, g, c in zip(enc[1:], gyro[1:], cmds[1:]):
            model.set_command(c)
            t0 = cpu()
            fp.step(e.stamp, e, g)
            times.append(cpu() - t0)
        return times

    names = {'ekf': lambda: run_filter(Ekf(geometry, config.ekf)),
             'ekf_dense': lambda: run_filter(DenseEkf(geometry, config.ekf)),
             'ekf_paper': lambda: run_filter(PaperEkf(geometry, replace(PaperEkfConfig(), period=paper_period)),
                                             predict=False),
             'filterpy': run_filterpy}
    notes = {'ekf': "diffbot's EKF (6 states, Joseph form, gating)",
             'ekf_dense': 'the same model written densely as the original code (np.linalg.inv per update)',
             'ekf_paper': "the paper's filter as its code ran it (5 states, eqs 8-12, inv per update), its step compiled (estimation.paper)",
             'filterpy': "filterpy's ExtendedKalmanFilter on diffbot's model (no gate)"}
    figures = {n: Figure('EKF step', f'{n}: predict + encoder update + gyro update', 'us', note=notes[n])
               for n in names}
    ratios = [Ratio('ekf_dense / ekf (the same model, dense)', target=3.0),
              Ratio('ekf_paper / ekf (the paper\'s filter)'), Ratio('filterpy / ekf')]
    for _ in range(size.runs):
        medians = {}
        for n, run in names.items():
            times = [1e6 * t for t in run()]
            figures[n].samples.extend(times)
            medians[n] = float(np.median(times))
        for r, n in zip(ratios, ('ekf_dense', 'ekf_paper', 'filterpy')):
            r.samples.append(medians[n] / medians['ekf'])
    return list(figures.values()), ratios


def bench_controllers(size: BenchSize) -> tuple[list, list]:
    """us per control step of lqr and lqr_paper, the estimate riding along the paper's path."""
    config = load_control_config()
    trajectory = load_trajectory('paper')
    period = config.common.period
    estimates = []
    for k in range(size.controller_steps):
        t = k * period
        ref = trajectory.sample_at_time(t)
        estimates.append((t, Estimate(t, ref.x - 0.02 * math.sin(ref.theta), ref.y + 0.02 * math.cos(ref.theta),
                                      ref.theta + 0.05, ref.v, 0.0)))
    figures = {n: Figure('Controller step', f'{n}: one control step', 'us') for n in ('lqr', 'lqr_paper')}
    figures['lqr'].note = 'gains cached (gain-scheduled LQR on the error dynamics)'
    figures['lqr_paper'].note = 'the eq 17 Riccati iteration (150 passes) every step, as the paper'
    ratio = Ratio('lqr_paper / lqr', target=50.0)
    for _ in range(size.runs):
        medians = {}
        for n in figures:
            ctrl = make_controller(n, config)
            ctrl.reset(trajectory)
            times = []
            for t, e in estimates:
                t0 = cpu()
                ctrl.step(e, t)
                times.append(1e6 * (cpu() - t0))
            figures[n].samples.extend(times)
            medians[n] = float(np.median(times))
        ratio.samples.append(medians['lqr_paper'] / medians['lqr'])
    return list(figures.values()), [ratio]
