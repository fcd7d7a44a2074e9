"""The closed loop without ROS: simulator -> estimator -> controller -> simulator, at the real rates.

The simulator runs its plant loop (100 Hz) and sensors as configured; the estimator takes every
sensor reading when it is delivered (those of one control period together); the controller runs
at its own rate (control.yaml) on the latest estimate, and its command reaches the plant and the
estimator's input at once. The same pieces run in the ROS nodes; here they are wired directly,
much faster than real time.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from diffbot.control import ControlConfig, load_control_config, make_controller
from diffbot.estimation import SENSORS_USED as pipeline_sensors
from diffbot.estimation import EstimationConfig, make_pipeline
from diffbot.estimation.records import COMMAND, readings_of
from diffbot.kinematics import wheels_from_body
from diffbot.metrics import estimation_metrics
from diffbot.sim.scenario import Scenario
from diffbot.sim.simulator import Simulator
from diffbot.trajectory import ProgressTracker, Trajectory, load_trajectory
from diffbot.types import Estimate

RUN_HEADER = ['t', 'true_x', 'true_y', 'true_theta', 'est_x', 'est_y', 'est_theta', 'ref_x', 'ref_y',
              'ref_theta', 'cross_track', 'v_cmd', 'omega_cmd', 'v_left', 'v_right']
REFERENCE_HEADER = ['s', 'x', 'y', 'theta', 'kappa', 'v']
ESTIMATOR_CHOICES = ('ekf', 'dead_reckoning', 'ekf_paper', 'gyro_odometry', 'truth')
# The sensors each estimator takes readings from; the simulator skips the others, which leaves
# the run unchanged (diffbot.sim.simulator.Simulator) and saves their cost: 'truth' reads none.
SENSORS_USED = {**pipeline_sensors, 'truth': ()}
SETTLE_TIME = 1.0   # s the run goes on after the controller is done, to show that it stays stopped
STANDSTILL = 2.0    # s the robot stands still at the start, as on the real robot while the gyro
                    # bias is calibrated; the estimator learns the bias, the controller waits


@dataclass
class ClosedLoopRun:
    """What one closed-loop run produced.

    rows: (k, len(RUN_HEADER)) array, one row per control step (cross_track: of the true pose,
    m, left of the path positive; v_left, v_right: the wheels' true ground speeds, m/s).
    reference: the trajectory sampled every 1 cm, REFERENCE_HEADER columns. metrics: see
    ``tracking_metrics``. reason: why the run ended ('goal_reached', ..., or 'duration').
    """
    scenario: str
    controller: str
    estimator: str
    seed: int
    rows: np.ndarray
    reference: np.ndarray
    metrics: dict
    reason: str


def scenario_trajectory(scenario: Scenario, waypoints: Optional[str] = None,
                        default: str = 'paper') -> Trajectory:
    """The scenario's trajectory: its named trajectory file's profile with its waypoints, or the
    given waypoints; an open-loop scenario (a command script) drives ``default`` instead."""
    name = scenario.trajectory or default
    if waypoints is not None:
        return load_trajectory(name, waypoints)
    if not scenario.waypoints:
        return load_trajectory(name)
    return load_trajectory(name, ' '.join(f'{x},{y}' for x, y in scenario.waypoints))


def _truth_estimate(sim: Simulator) -> Estimate:
    t = sim.truth
    return Estimate(t.stamp, t.pose.x, t.pose.y, t.pose.theta, t.v, t.omega, source='truth')


def run_closed_loop(scenario: Scenario, controller: str = 'lqr', estimator: str = 'ekf',
                    seed: Optional[int] = None, control_config: Optional[ControlConfig] = None,
                    estimation_config: Optional[EstimationConfig] = None,
                    waypoints: Optional[str] = None, standstill: float = STANDSTILL,
                    trajectory: Optional[Trajectory] = None) -> ClosedLoopRun:
    """Run ``scenario`` in closed loop with ``controller`` on ``estimator`` ('truth': the true pose).

    A scenario written as a command script (slip, gyro_bias, ...) keeps its robot, sensors and
    disturbances (at their times from the start of the simulation, standstill included) and
    drives the paper's trajectory instead of its script, for long enough to finish it.
    The robot first stands still for ``standstill`` seconds with the estimator running; then
    the controller starts (its time and the run.csv rows count from then).
    ``trajectory``: ``scenario_trajectory(scenario, waypoints)`` when the caller has built it
    already (compare builds one per scenario for all its runs); a run only reads it.
    """
    if estimator not in ESTIMATOR_CHOICES:
        raise ValueError(f'unknown estimator {estimator!r} (known: {", ".join(ESTIMATOR_CHOICES)})')
    if trajectory is None:
        trajectory = scenario_trajectory(scenario, waypoints)
    elif waypoints is not None:
        raise ValueError('run_closed_loop: give waypoints or a trajectory, not both')
    start = trajectory.start_pose()
    sim = Simulator(scenario.sim, scenario.geometry, scenario.seed if seed is None else seed, start,
                    scenario.disturbances, SENSORS_USED[estimator])
    control_config = load_control_config() if control_config is None else control_config
    ctrl = make_controller(controller, control_config, scenario.geometry)
    ctrl.reset(trajectory)
    pipeline = None if estimator == 'truth' else make_pipeline(estimator, scenario.geometry,
                                                               estimation_config, initial_pose=start)
    truth_tracker = ProgressTracker(trajectory, control_config.common.progress_window)
    period = control_config.common.period
    rows, est_rows, reason, t_done = [], [], 'duration', math.nan
    duration = scenario.duration
    if not scenario.closed_loop:   # a script's duration fits its script, not the trajectory
        duration = max(duration, 1.5 * trajectory.duration + 5.0)
    steps = int(math.floor(duration / period + 1e-9))
    estimate = Estimate(0.0, start.x, start.y, start.theta, 0.0, 0.0, source=estimator)

    command = []                     # the last command, fed before the next period's readings

    def feed(t_sim):
        deliveries = sim.advance(t_sim)
        if pipeline is None:
            return
        made = pipeline.feed(readings_of(command + [d.reading for d in deliveries],
                                         [COMMAND] * len(command) + [None] * len(deliveries)))
        command.clear()
        if t_sim > standstill:
            est_rows.extend(zip((made['stamp'] - standstill).tolist(), made['x'].tolist(), made['y'].tolist(),
                                made['theta'].tolist()))

    for k in range(int(round(standstill / period))):
        feed(k * period)
    for k in range(steps + 1):
        t = k * period
        feed(t + standstill)
        if pipeline is None:
            estimate = _truth_estimate(sim)
        elif pipeline.latest() is not None:
            estimate = pipeline.latest()
        out = ctrl.step(estimate, t)
        sim.set_command(out.cmd)
        command.append(out.cmd)
        truth = sim.truth
        pose = truth.pose
        closest = truth_tracker.update(pose.x, pose.y)
        cross = closest.error_of(pose.x, pose.y, pose.theta).cross
        rows.append((t, pose.x, pose.y, pose.theta, estimate.x, estimate.y, estimate.theta,
                     out.reference.x, out.reference.y, out.reference.theta, cross, out.cmd.v, out.cmd.omega,
                     truth.v_left, truth.v_right))
        if out.done and math.isnan(t_done):
            t_done, reason = t, out.reason
        if not math.isnan(t_done) and t >= t_done + SETTLE_TIME:
            break
    rows = np.array(rows, dtype=float)
    ref = trajectory.sampled(0.01).as_array()
    metrics = tracking_metrics(rows, trajectory, t_done, scenario.geometry.track_width, period)
    if est_rows:
        est = np.array(est_rows)
        truth_t = rows[:, 0]
        em = estimation_metrics(est[:, 0], est[:, 1:4], truth_t, rows[:, 1:4])
        metrics['estimation_rmse'] = em.position_rmse
        metrics['heading_rmse'] = em.heading_rmse
    else:
        metrics['estimation_rmse'] = 0.0 if estimator == 'truth' else math.nan
        metrics['heading_rmse'] = 0.0 if estimator == 'truth' else math.nan
    metrics['reason'] = reason
    return ClosedLoopRun(scenario.name, controller, estimator, sim.seed, rows, ref, metrics, reason)


def tracking_metrics(rows: np.ndarray, trajectory: Trajectory, t_done: float, track_width: float,
                     period: float) -> dict:
    """Tracking quality of the true pose.

    rms_cross_track, max_cross_track: m, over the run. final_distance_to_goal: m, at the end.
    completion_time: s until the controller was done (NaN if it never was). control_effort:
    integral of the commanded wheel speeds squared, m^2/s.
    """
    col = {name: i for i, name in enumerate(RUN_HEADER)}
    cross = rows[:, col['cross_track']]
    goal = trajectory.goal
    v_r, v_l = wheels_from_body(rows[:, col['v_cmd']], rows[:, col['omega_cmd']], track_width)
    return {
        'rms_cross_track': float(np.sqrt(np.mean(cross ** 2))),
        'max_cross_track': float(np.max(np.abs(cross))),
        'final_distance_to_goal': float(math.hypot(rows[-1, col['true_x']] - goal.x,
                                                   rows[-1, col['true_y']] - goal.y)),
        'completion_time': float(t_done),
        'control_effort': float(np.sum(v_r ** 2 + v_l ** 2) * period),
    }
