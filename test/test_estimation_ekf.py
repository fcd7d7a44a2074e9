"""diffbot's EKF: Jacobians, consistency (NEES), gyro bias, gating, stamps; the paper's EKF drifts."""
import dataclasses
import math

import numpy as np
import pytest
from scipy.stats import chi2

from diffbot.estimation import make_pipeline
from diffbot.estimation.config import EkfConfig, EstimationConfig
from diffbot.estimation.ekf import BG, TH, VL, VR, Ekf
from diffbot.estimation.measurement import Measurement, MeasurementError
from diffbot.kinematics import wrap_angle
from diffbot.types import BodyTwist
from synthetic import GEOM, TOUR, commands, drive, gyro_samples, wheel_angles


@pytest.mark.parametrize('with_command', [False, True])
def test_transition_jacobian_matches_finite_differences(with_command):
    ekf = Ekf(GEOM)
    if with_command:
        ekf.set_command(BodyTwist(0.0, 0.15, 0.8))
    x = np.array([0.3, -0.2, 0.9, 0.21, 0.12, 0.01])
    dt, h = 0.02, 1e-6
    f0, F, _ = ekf.transition(x, dt)
    numeric = np.column_stack([(ekf.transition(x + h * e, dt)[0] - f0) / h for e in np.eye(6)])
    assert F == pytest.approx(numeric, abs=1e-6)


def test_observation_rows_are_the_derivatives_of_the_quantities():
    ekf = Ekf(GEOM)
    x = np.array([0.0, 0.0, 0.4, 0.3, 0.1, 0.02])
    W = GEOM.track_width
    assert ekf.observation_row('v') @ x == pytest.approx(0.2)
    assert ekf.observation_row('omega') @ x == pytest.approx(0.2 / W)
    assert ekf.observation_row('yaw_rate') @ x == pytest.approx(0.2 / W + 0.02)
    assert ekf.observation_row('yaw') @ x == pytest.approx(0.4)


def _monte_carlo_run(rng, config, steps=400, dt=0.01, r_enc=1e-4, r_gyro=4e-4):
    """Truth drawn from the filter's own process model; returns the pose NEES at each step."""
    ekf = Ekf(GEOM, config)
    ekf.set_command(BodyTwist(0.0, 0.2, 0.5))
    P0 = ekf.P.copy()
    x = rng.multivariate_normal(ekf.x, P0)
    ekf.t = 0.0
    nees = []
    for k in range(1, steps + 1):
        f, _, Q = ekf.transition(x, dt)
        x = f + rng.multivariate_normal(np.zeros(6), Q + 1e-18 * np.eye(6))
        t = k * dt
        z_enc = x[[VR, VL]] + rng.normal(0, math.sqrt(r_enc), 2)
        ekf.update(Measurement(t, 'encoders', ('v_right', 'v_left'), z_enc, r_enc * np.eye(2)))
        z_g = (x[VR] - x[VL]) / GEOM.track_width + x[BG] + rng.normal(0, math.sqrt(r_gyro))
        ekf.update(Measurement(t, 'gyro', ('yaw_rate',), [z_g], [[r_gyro]]))
        e = x[:3] - ekf.x[:3]
        e[2] = wrap_angle(e[2])
        nees.append(e @ np.linalg.solve(ekf.P[:3, :3], e))
    return np.array(nees)


def test_ekf_is_consistent_average_nees_in_95_percent_chi_square_band():
    runs = 50
    rng = np.random.default_rng(42)
    config = EkfConfig(gate_sigma=0.0)
    nees = np.array([_monte_carlo_run(rng, config) for _ in range(runs)])
    anees = nees.mean(axis=0)
    lo, hi = chi2.ppf([0.025, 0.975], 3 * runs) / runs
    checkpoints = anees[49::50]
    assert lo <= anees.mean() <= hi, (anees.mean(), lo, hi)
    assert np.mean((checkpoints >= lo) & (checkpoints <= hi)) >= 0.75, checkpoints


def _run_biased(name, bias=0.016, seconds=None, use_gyro_bias=True):
    config = EstimationConfig()
    config = dataclasses.replace(config, ekf=dataclasses.replace(config.ekf, use_gyro_bias=use_gyro_bias))
    d = drive(TOUR)
    p = make_pipeline(name, GEOM, config)
    events = [(w.stamp, 'w', w) for w in wheel_angles(d)] + \
             [(s.stamp, 'i', s) for s in gyro_samples(d, bias=bias, noise=0.002)] + \
             [(c.stamp, 'c', c) for c in commands(TOUR)]
    for _, kind, r in sorted(events, key=lambda e: e[0]):
        {'w': p.wheels, 'i': p.imu, 'c': p.command}[kind](r)
    return p, d


def test_gyro_bias_state_converges_on_a_biased_gyro():
    p, d = _run_biased('ekf')
    assert p.gyro_bias == pytest.approx(0.016, abs=0.004)
    assert abs(wrap_angle(p.latest().theta - d.truth[-1, 2])) < 0.02


def test_paper_variant_heading_drifts_on_a_biased_gyro():
    paper, d = _run_biased('ekf_paper')
    ours, _ = _run_biased('ekf')
    err_paper = abs(wrap_angle(paper.latest().theta - d.truth[-1, 2]))
    err_ours = abs(wrap_angle(ours.latest().theta - d.truth[-1, 2]))
    # Eq 12 equates the rate (with its bias) to dt/l times the wheel-speed difference: the bias
    # is read as a turn ten times (1/dt) too large, so the heading runs away within seconds.
    assert err_paper > 0.3
    assert err_paper > 10 * err_ours


def test_without_bias_state_heading_error_grows_with_the_bias():
    no_bias, d = _run_biased('ekf', use_gyro_bias=False)
    with_bias, _ = _run_biased('ekf')
    e_no = abs(wrap_angle(no_bias.latest().theta - d.truth[-1, 2]))
    e_with = abs(wrap_angle(with_bias.latest().theta - d.truth[-1, 2]))
    assert e_no > 2 * e_with


def test_outlier_is_gated_and_counted():
    ekf = Ekf(GEOM)
    ekf.update(Measurement(1.0, 'encoders', ('v_right', 'v_left'), [0.0, 0.0], 1e-4 * np.eye(2)))
    assert not ekf.update(Measurement(1.01, 'encoders', ('v_right', 'v_left'), [5.0, 5.0], 1e-4 * np.eye(2)))
    assert ekf.rejected['encoders/gate'] == 1


def test_one_bad_quantity_is_gated_alone_and_the_good_one_is_fused():
    partly, whole = Ekf(GEOM), Ekf(GEOM)
    for ekf in (partly, whole):
        ekf.update(Measurement(1.0, 'encoders', ('v_right', 'v_left'), [0.0, 0.0], 1e-4 * np.eye(2)))
    assert partly.update(Measurement(1.01, 'encoders', ('v_right', 'v_left'), [0.0, 5.0], 1e-4 * np.eye(2)))
    assert not whole.update(Measurement(1.01, 'encoders', ('v_right', 'v_left'), [5.0, 5.0], 1e-4 * np.eye(2)))
    assert partly.rejected['encoders/gate'] == whole.rejected['encoders/gate'] == 1
    assert np.trace(partly.P) < np.trace(whole.P) - 1e-5   # the good wheel's speed was fused
    assert abs(partly.estimate().v) < 0.05                 # and the bad one's 5 m/s was not


def test_covariance_stays_symmetric_positive_definite():
    p, _ = _run_biased('ekf')
    P = p.P
    assert np.allclose(P, P.T)
    assert np.all(np.linalg.eigvalsh(P) > 0)


def test_late_measurement_rejected_and_clock_jump_back_resets():
    ekf = Ekf(GEOM)
    z = Measurement(10.0, 'gyro', ('yaw_rate',), [0.0], [[1e-4]])
    ekf.update(z)
    assert not ekf.update(Measurement(9.8, 'gyro', ('yaw_rate',), [0.0], [[1e-4]]))
    assert ekf.rejected['gyro/late'] == 1
    ekf.x[0] = 3.0
    assert ekf.update(Measurement(2.0, 'gyro', ('yaw_rate',), [0.0], [[1e-4]]))
    assert ekf.resets == 1 and ekf.x[0] == 0.0 and ekf.t == 2.0


def test_first_absolute_yaw_sets_the_heading_and_innovations_wrap():
    ekf = Ekf(GEOM)
    ekf.update(Measurement(1.0, 'imu_orientation', ('yaw',), [3.1], [[1e-3]]))
    assert ekf.x[TH] == pytest.approx(3.1)
    ekf.predict(1.1)
    gain = ekf.P[TH, TH] / (ekf.P[TH, TH] + 1e-3)
    ekf.update(Measurement(1.1, 'imu_orientation', ('yaw',), [-3.1], [[1e-3]]))
    step = 2 * math.pi - 6.2                                  # -3.1 is 0.083 rad past +pi from 3.1
    assert wrap_angle(ekf.x[TH] - 3.1) == pytest.approx(gain * step, rel=1e-6)


def test_bad_measurements_are_refused_with_a_reason():
    with pytest.raises(MeasurementError, match='non-finite'):
        Measurement(1.0, 'gyro', ('yaw_rate',), [math.nan], [[1e-4]])
    with pytest.raises(MeasurementError, match='positive definite'):
        Measurement(1.0, 'gyro', ('yaw_rate',), [0.0], [[0.0]])
    with pytest.raises(MeasurementError, match='unknown quantity'):
        Measurement(1.0, 'gyro', ('pitch',), [0.0], [[1e-4]])


def test_ekf_tracks_the_tour_better_than_dead_reckoning_when_turns_scrub():
    d = drive(TOUR, scrub=1.08)
    results = {}
    for name in ('ekf', 'dead_reckoning'):
        p = make_pipeline(name, GEOM)
        events = [(w.stamp, 'w', w) for w in wheel_angles(d, quantise=True)] + \
                 [(s.stamp, 'i', s) for s in gyro_samples(d, bias=0.0, noise=0.002)] + \
                 [(c.stamp, 'c', c) for c in commands(TOUR)]
        for _, kind, r in sorted(events, key=lambda e: e[0]):
            {'w': p.wheels, 'i': p.imu, 'c': p.command}[kind](r)
        e = p.latest()
        results[name] = math.hypot(e.x - d.truth[-1, 0], e.y - d.truth[-1, 1])
    assert results['ekf'] < results['dead_reckoning'] / 3
