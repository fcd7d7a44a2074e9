"""Sensor faults provoked in the simulated robot, and what the EKF node makes of them.

Run 1 (closed loop on the 1 m square, config/scenarios/fault_sensors.yaml, in real time): a
BNO055-like IMU (rates and a fused orientation, an absolute heading) goes silent for 5 s, then the
encoders for 2 s (the simulator's sensor dropouts), then the IMU freezes for 1.5 s (a relay
between the plant and the estimators repeats its last message with new stamps, as a stuck driver
does). The EKF must go on with what is left, its heading covariance growing while the heading
sensor is missing, say so on /diagnostics (WARN, degraded), and be OK and re-converged after.

Run 2 (open loop): the robot turns in place at 3 rad/s with a gyro whose range is 125 deg/s
(2.18 rad/s; the relay clips the readings there, as the chip does): the clipped readings are
counted and reported.

Times below are simulated seconds since the plant's start (ROS time - clock_start).

Bounds:
- While the IMU is missing the heading has no absolute measurement, and the filter's own model
  says how its variance grows: each wheel's ground distance d carries slip variance k |d|
  (``wheel_slip_variance_per_metre``), and the heading turns by (d_r - d_l) / W_eff, so over the
  dropout the heading variance grows by at least k (D_r + D_l) / W_eff^2, D the distances the
  wheels rolled (from the ground truth). Half of that is required.
- When the IMU returns, its orientation (reported standard deviation 0.01 rad) is fused 250 times
  a second: within 1 s the heading variance is back within a factor 3 of where it was before the
  dropout (the value before is a balance of the same orientation updates and the slip noise).
- Estimates go on through every fault: with one sensor left, at least the publish rate's 50 per
  second, so no gap beyond 0.05 s (2.5 slots).
"""
from pathlib import Path

import numpy as np
import pytest

from diffbot.config import CONFIG_DIR, load_yaml
from diffbot.ros.launcher import Process, Roscore
from rosgraph_helpers import free_port, graph_environment, ros_environment
import reliability_probe as probe

pytestmark = pytest.mark.ros

CLOCK_START = 1.0            # config/ros.yaml plant.clock_start
EKF = '/robot_state_estimate/ekf'
IMU_LOST = (2.0, 7.0)        # config/scenarios/fault_sensors.yaml
ENCODERS_LOST = (9.0, 11.0)
IMU_FROZEN = (12.5, 14.0)    # the relay
SPIN_RATE = 3.0              # rad/s
GYRO_RANGE = 2.18            # rad/s, 125 deg/s

FAULTS_LAUNCH = '''<launch>
  <group>
    <remap from="/imu/data" to="/imu/raw"/>
    <include file="$(find diffbot)/launch/plant.launch">
      <arg name="scenario" value="{scenario}"/>
      <arg name="trajectory" value="square"/>
      <arg name="real_time_factor" value="1.0"/>
    </include>
  </group>
  {controller_side}
  <param name="/robot_state_estimate/ekf/imu_orientation" value="true"/>
  <param name="/diffbot/diagnostics/imu/clip_level" value="{clip_level}"/>
</launch>'''
CONTROLLER = '''<include file="$(find diffbot)/launch/controller.launch">
    <arg name="sim" value="true"/>
    <arg name="trajectory" value="square"/>
    <arg name="load_params" value="false"/>
    <arg name="exit_when_done" value="true"/>
  </include>'''
EKF_ALONE = '''<group ns="robot_state_estimate">
    <node name="ekf" pkg="diffbot" type="estimator" output="screen" required="true">
      <param name="estimator" value="ekf"/>
    </node>
  </group>'''
TOPICS = ['/diagnostics:diag', '/robot_controller/status:string', '/robot_pose_ekf:odom',
          '/ground_truth/odom:odom']


def run_graph(tmp: Path, launch_xml: str, relay_args, driver=None, timeout=120.0) -> Path:
    """roscore, the fault relay, the probe and the launch file; until the launch ends by itself
    (or the driver, when given, is done). Returns the probe's record file."""
    ros_environment()
    port = free_port()
    env = graph_environment(port, '127.0.0.1', tmp / 'ros_home')
    out = tmp / 'probe.jsonl'
    launch_file = tmp / 'faults.launch'
    launch_file.write_text(launch_xml)
    core = Roscore(port, env, tmp / 'roscore.log')
    started = []
    try:
        core.wait_online()
        started.append(probe.start('record', [out, *TOPICS], env, tmp / 'probe.log'))
        started.append(probe.start('relay', [CLOCK_START, *relay_args], env, tmp / 'relay.log'))
        launch = Process(['roslaunch', '--wait', str(launch_file)], env, tmp / 'launch.log')
        started.append(launch)
        if driver is None:
            assert launch.wait(timeout) is not None, launch.output()[-3000:]
        else:
            command = probe.start(*driver, env, tmp / 'driver.log')
            started.append(command)
            assert command.wait(timeout) == 0, command.output()[-3000:] + launch.output()[-3000:]
        died = [line for line in launch.output().splitlines()
                if 'process has died' in line and 'exit code 0,' not in line]
        assert not died, launch.output()[-3000:]
    finally:
        for p in reversed(started):
            p.stop()
        core.stop()
    return out


@pytest.fixture(scope='module')
def faults(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('sensor_faults')
    xml = FAULTS_LAUNCH.format(scenario='fault_sensors', controller_side=CONTROLLER, clip_level=8.7)
    return run_graph(tmp, xml, [*IMU_FROZEN, 0.0, 0.0, 'inf'])


@pytest.fixture(scope='module')
def spin(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('gyro_saturation')
    xml = FAULTS_LAUNCH.format(scenario='paper', controller_side=EKF_ALONE, clip_level=GYRO_RANGE)
    return run_graph(tmp, xml, [0.0, 0.0, 0.0, 1e9, GYRO_RANGE], driver=('spin', [4.0, SPIN_RATE]),
                     timeout=90.0)


# ------------------------------------------------------------------------------ reading the run
def estimates(out: Path) -> dict:
    recs = probe.records(out, '/robot_pose_ekf')
    return {'t': np.array([r['stamp'] - CLOCK_START for r in recs]),
            'var_yaw': np.array([r['var_yaw'] for r in recs])}


def timeline(out: Path, component: str) -> list[tuple[float, int, str, dict]]:
    """(simulated time, level, message, values) of every status of an EKF node component."""
    return [(s['stamp'] - CLOCK_START, s['level'], s['message'], s['values'])
            for s in probe.statuses(out, f'{EKF}: {component}')]


def seen(states, t0, t1, level, text=''):
    """Whether some status in [t0, t1) had ``level`` and a message containing ``text``."""
    return any(t0 <= t < t1 and lv == level and text in msg for t, lv, msg, _ in states)


def var_yaw_at(est: dict, t: float) -> float:
    """The heading variance of the last estimate at or before t."""
    return float(est['var_yaw'][np.searchsorted(est['t'], t, side='right') - 1])


def max_gap(est: dict, t0: float, t1: float) -> float:
    t = est['t'][(est['t'] >= t0 - 0.05) & (est['t'] <= t1 + 0.05)]
    return float(np.max(np.diff(t)))


def wheel_distances(out: Path, t0: float, t1: float) -> float:
    """D_r + D_l (m): what both wheels rolled in [t0, t1), from the true body twist."""
    geometry = load_yaml(CONFIG_DIR / 'robot.yaml')
    track = geometry['track_width'] * load_yaml(CONFIG_DIR / 'estimation.yaml')['ekf']['track_width_multiplier']
    truth = probe.records(out, '/ground_truth/odom')
    t = np.array([r['stamp'] - CLOCK_START for r in truth])
    v = np.array([r['v'] for r in truth])
    omega = np.array([r['omega'] for r in truth])
    inside = (t >= t0) & (t < t1)
    speeds = np.abs(v + 0.5 * track * omega) + np.abs(v - 0.5 * track * omega)
    t, speeds = t[inside], speeds[inside]
    return float(np.sum(0.5 * (speeds[1:] + speeds[:-1]) * np.diff(t)))


def slip_growth(out: Path, t0: float, t1: float) -> float:
    """The EKF model's least heading-variance growth over [t0, t1) (module docstring), rad^2."""
    ekf = load_yaml(CONFIG_DIR / 'estimation.yaml')['ekf']
    track = load_yaml(CONFIG_DIR / 'robot.yaml')['track_width'] * ekf['track_width_multiplier']
    return ekf['wheel_slip_variance_per_metre'] * wheel_distances(out, t0, t1) / track ** 2


# ------------------------------------------------------------------------------ IMU dropout
def test_ekf_goes_on_through_an_imu_dropout_with_its_heading_covariance_growing(faults):
    est = estimates(faults)
    start, end = IMU_LOST
    assert max_gap(est, start, end) <= 0.05
    grown = var_yaw_at(est, end - 0.01) - var_yaw_at(est, start)
    assert grown >= 0.5 * slip_growth(faults, start, end), (grown, slip_growth(faults, start, end))


def test_imu_dropout_is_reported_degraded_then_ok_with_the_heading_reconverged(faults):
    start, end = IMU_LOST
    estimate, imu = timeline(faults, 'estimate'), timeline(faults, '/imu/data')
    assert seen(imu, start, end, 2, 'no /imu/data reading for')
    assert seen(estimate, start, end, 1, 'degraded: imu not usable')
    assert seen(estimate, end, end + 2.0, 0) and seen(imu, end, end + 2.0, 0)
    est = estimates(faults)
    before, during, after = (var_yaw_at(est, start - 0.1), var_yaw_at(est, end - 0.01),
                             var_yaw_at(est, end + 1.0))
    assert after <= 3.0 * before and after < 0.1 * during, (before, during, after)


# ------------------------------------------------------------------------------ encoder dropout
def test_encoder_dropout_leaves_the_ekf_on_the_imu_degraded_then_ok(faults):
    start, end = ENCODERS_LOST
    est = estimates(faults)
    assert max_gap(est, start, end) <= 0.05
    estimate, joints = timeline(faults, 'estimate'), timeline(faults, '/joint_states')
    assert seen(joints, start, end, 2, 'no /joint_states reading for')
    assert seen(estimate, start, end, 1, 'degraded: joint_states not usable; going on with imu')
    assert seen(joints, end, end + 1.5, 0)
    assert seen(estimate, end, end + 1.5, 0)


# ------------------------------------------------------------------------------ frozen IMU
def test_a_frozen_imu_is_found_out_not_fused_and_reported(faults):
    start, end = IMU_FROZEN
    estimate, imu = timeline(faults, 'estimate'), timeline(faults, '/imu/data')
    assert seen(imu, start, end, 2, 'repeated exactly the same reading')
    assert seen(estimate, start, end, 1, 'degraded: imu not usable')
    assert seen(imu, end, end + 2.0, 0) and seen(estimate, end, end + 2.0, 0)
    frozen = max(int(values.get('rejected/imu/frozen', 0)) for _, _, _, values in estimate)
    # 250 Hz for 1.5 s, less the 0.25 s it takes to see the readings are frozen
    assert frozen >= 0.8 * 250 * (end - start - 0.25)
    est = estimates(faults)
    assert var_yaw_at(est, end - 0.01) > 3.0 * var_yaw_at(est, start)     # no heading meanwhile


def test_the_run_ends_at_the_goal_despite_the_faults(faults):
    statuses = [r['data'] for r in probe.records(faults, '/robot_controller/status')]
    assert statuses[-1] in ('done: goal_reached', 'done: end_of_path'), statuses


def test_each_sensor_status_gives_its_rate_age_rejections_level_and_a_sentence(faults):
    for component, rate in (('/imu/data', 250.0), ('/joint_states', 100.0)):
        states = [s for s in timeline(faults, component)        # when no fault is going on
                  if 0.5 < s[0] < IMU_LOST[0] or IMU_FROZEN[1] + 1.0 < s[0] < 20.0]
        assert states and all(level == 0 for _, level, _, _ in states), states
        _, _, message, values = states[-1]
        assert component in message
        assert float(values['rate_hz']) == pytest.approx(rate, rel=0.1)
        assert float(values['age_s']) < 0.05
        assert {'delay_s', 'received', 'rejected', 'frozen', 'saturated'} <= set(values)


# ------------------------------------------------------------------------------ saturation
def test_gyro_readings_clipped_at_the_range_in_a_fast_spin_are_reported(spin):
    imu = [s for s in probe.statuses(spin, f'{EKF}: /imu/data')]
    clipped = [s for s in imu if s['level'] == 1 and f'range (+-{GYRO_RANGE:g})' in s['message']]
    assert clipped, [s['message'] for s in imu]
    saturated = max(int(s['values']['saturated']) for s in imu)
    # 250 readings a second while the robot turns faster than the range (most of the 4 s spin)
    assert saturated >= 250 * 2.0
    estimate = probe.statuses(spin, f'{EKF}: estimate')
    assert any(s['level'] == 1 and 'imu degraded' in s['message'] for s in estimate)
