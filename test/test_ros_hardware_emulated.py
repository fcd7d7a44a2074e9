"""The robot's hardware emulated: the simulator as the world behind emulated devices, the real
drivers, the real plant and IMU nodes.

Without a master: ``EmulatedRobot`` stepped by hand, read through the real driver classes (the
kernel, serial and gpio encoder backends, DRV8835Motors on mock pins, the Adafruit BNO055 and
MPU6050 libraries on the emulated bus).

With a master (each test its own roscore on a free port, stopped even on failure):
- ``plant.launch sim:=false hardware:=emulated`` + ``controller.launch`` drive the paper trajectory
  on the wall clock and meet the bounds of sim:=true (test_ros_graph.py): within 5 cm of the goal,
  RMS cross-track below 2 cm, judged on the ground truth. BNO055 with the kernel backend, MPU6050
  with the serial backend. The BNO055 run starts from a calibration file and must report it
  restored, and save the chip's offsets again when it ends.
- SIGTERM and SIGINT to the running plant: the emulated motor pins end at zero duty (the motor
  trace), after having driven.
- The encoders silent while the robot drives (the scenario's encoder dropout): the kernel device
  frozen -> an ERROR on /diagnostics within the configured frozen time, and the motors cut as
  stalled; the serial link without frames -> an ERROR within the encoder timeout, and the
  motors stopped.
"""
import dataclasses
import json
import os
import re
import signal
import textwrap
import time
import xmlrpc.client

import numpy as np
import pytest

from diffbot.cli.demo import read_run, to_world, tracking_metrics
from diffbot.drivers.bno055 import CalibrationOffsets, save_offsets
from diffbot.drivers.config import load_hardware_config
from diffbot.drivers.encoders import EncoderError, open_encoders
from diffbot.drivers.imu import open_imu
from diffbot.drivers.motors import DRV8835Motors
from diffbot.kinematics import RobotGeometry, TickUnwrapper
from diffbot.ros.emulated_hardware_node import EmulatedRobot
from diffbot.ros.launcher import Process, RosLaunch
from diffbot.plant.config import EncoderWatchConfig, StallConfig
from diffbot.sim.disturbances import SensorDropout
from diffbot.sim.scenario import load_scenario
from diffbot.trajectory import load_trajectory
from diffbot.wheel_loop import WheelLoopConfig
from rosgraph_helpers import ros_environment, ros_graph, wait_ended

pytestmark = pytest.mark.ros

GEOMETRY = RobotGeometry()
STEP = 0.002                        # s, the world's step


def robot(tmp_path, backend='kernel', imu='bno055', disturbances=()):
    scenario = dataclasses.replace(load_scenario('paper'), disturbances=tuple(disturbances))
    hw = load_hardware_config(None, GEOMETRY)
    hw = dataclasses.replace(hw, encoders=dataclasses.replace(hw.encoders, backend=backend),
                             imu=dataclasses.replace(hw.imu, type=imu))
    return EmulatedRobot(scenario, 1, scenario.initial_pose, hw, GEOMETRY, tmp_path)


def run_world(world, until, reader=None):
    """Step the world to ``until`` (s); read the encoders every 10 ms; the readings."""
    t, readings = world.sim.time, []
    while t < until:
        t += STEP
        world.step(t)
        if reader is not None and round(t / STEP) % 5 == 0:
            try:
                readings.append((t, reader.read()))
            except EncoderError:
                readings.append((t, None))
    return readings


# ----------------------------------------------------------------------------- no master
@pytest.mark.parametrize('backend', ['kernel', 'serial', 'gpio'])
def test_motor_pins_drive_the_world_and_each_encoder_backend_reads_its_wheels(tmp_path, backend):
    world = robot(tmp_path, backend)
    reader = open_encoders(world.hardware.encoders, pin_factory=world.pin_factory)
    motors = DRV8835Motors(world.hardware.motors, pin_factory=world.pin_factory)
    try:
        motors.command(150.0, 100.0)                 # forward, right slower: a right turn
        readings = [r for _, r in run_world(world, 1.0, reader) if r is not None]
        assert world.sim.motor_commands == pytest.approx((150.0, 100.0))
        unwrapper = TickUnwrapper(GEOMETRY)
        angles = [unwrapper.update(r) for r in readings][-1]
        true_left, true_right = world.sim.wheel_rotation
        assert true_left > true_right > 0.3          # rad: both forward, left faster
        # The reading may be one read period (10 ms) plus one serial frame (5 ms) old; the
        # wheel at 150 of 480 rolls at most 150 / 320 x 0.6 m/s (config/sim.yaml: 0.6 m/s at
        # 320); plus the gpio backend's resolution, 4 counts.
        tolerance = 0.015 * 150 / 320 * 0.6 / GEOMETRY.wheel_radius + 4 * 2 * np.pi / 1440
        assert angles.left == pytest.approx(true_left, abs=tolerance)
        assert angles.right == pytest.approx(true_right, abs=tolerance)
    finally:
        motors.close()
        reader.close()
        world.close()
    assert world.pins.commands() == (0.0, 0.0)


@pytest.mark.parametrize('imu', ['bno055', 'mpu6050'])
def test_the_emulated_chip_reports_the_simulated_imu_through_the_adafruit_library(tmp_path, imu):
    world = robot(tmp_path, imu=imu)
    config = dataclasses.replace(world.hardware.imu, bno055=dataclasses.replace(
        world.hardware.imu.bno055, calibration_file=str(tmp_path / 'cal.json'), gyro_calibration_wait=0.0))
    reader = open_imu(config, bus=world.bus, sleep=lambda s: None, calibrate=False)
    try:
        run_world(world, 0.5)
        time.sleep(0.02)        # the chips refresh their data registers at most at 100 Hz of wall time
        sample = reader.read()
        truth = world.imu_sample()
        # the chip's resolution: 1/16 deg/s (BNO055), 1/65.5 deg/s (MPU6050 at 500 deg/s)
        assert sample.angular_velocity == pytest.approx(truth.angular_velocity, abs=np.radians(1 / 16))
        assert sample.linear_acceleration[2] == pytest.approx(-9.81, abs=0.2)   # upside down
        assert (sample.orientation is not None) == (imu == 'bno055')
    finally:
        reader.close()
        world.close()


def test_encoder_dropout_freezes_the_kernel_device_and_silences_the_serial_link(tmp_path):
    dropout = SensorDropout('encoders', 0.4, 0.3)
    for backend in ('kernel', 'serial'):
        (tmp_path / backend).mkdir()
        world = robot(tmp_path / backend, backend, disturbances=[dropout])
        reader = open_encoders(world.hardware.encoders, pin_factory=world.pin_factory)
        motors = DRV8835Motors(world.hardware.motors, pin_factory=world.pin_factory)
        try:
            motors.command(150.0, 150.0)
            readings = run_world(world, 1.0, reader)
            inside = [r for t, r in readings if 0.45 <= t < 0.7]
            after = [r for t, r in readings if t >= 0.8]
            if backend == 'kernel':
                assert len({(r.left, r.right) for r in inside}) == 1      # frozen
            else:
                assert all(r is None for r in inside)                     # nothing comes
            assert None not in after and after[-1].right > after[0].right   # and counting again
        finally:
            motors.close()
            reader.close()
            world.close()


def test_imu_dropout_takes_the_chip_off_the_bus(tmp_path):
    world = robot(tmp_path, imu='mpu6050', disturbances=[SensorDropout('imu', 0.3, 0.3)])
    reader = open_imu(world.hardware.imu, bus=world.bus, calibrate=False)
    try:
        run_world(world, 0.4)
        assert reader.read() is None and reader.stats.failed_reads == 1
        run_world(world, 0.7)
        assert reader.read() is not None
    finally:
        reader.close()
        world.close()


# ----------------------------------------------------------------------------- with a master
START_TIMEOUT = 40.0        # s of wall time for the emulated robot to start on a loaded machine
READY = 'world time 0 is ROS time'          # the emulated node's last start-up line
LAPTOP_READY = ('dead_reckoning estimator publishing', 'ekf estimator publishing',
                'controller on the', 'reference path')      # controller.launch's nodes are up
ERROR = 2                   # diagnostic_msgs/DiagnosticStatus.ERROR


def wait_for(launch, text, timeout=START_TIMEOUT):
    deadline = time.monotonic() + timeout
    while text not in launch.output():
        assert launch.running() and time.monotonic() < deadline, launch.output()[-4000:]
        time.sleep(0.1)


def emulated_plant(tmp, env, **args):
    return RosLaunch('plant.launch', {'sim': False, 'hardware': 'emulated', **args}, env,
                     tmp / 'plant.log')


@pytest.mark.parametrize('imu, encoders', [('bno055', 'kernel'), ('mpu6050', 'serial')])
def test_the_paper_trajectory_through_the_real_drivers_meets_the_simulated_bounds(tmp_path, imu,
                                                                                   encoders):
    trajectory = load_trajectory('paper')
    bag = tmp_path / 'run.bag'
    calibration = tmp_path / 'ros_home' / 'diffbot' / 'emulated' / 'bno055_calibration.json'
    offsets = CalibrationOffsets((12, -7, 3), (140, -52, 310), (-2, 1, 0), 1000, 640)
    if imu == 'bno055':                    # a calibration saved by an earlier run
        save_offsets(calibration, offsets)
        before = calibration.stat().st_mtime_ns
    diagnostics_bag = tmp_path / 'diagnostics.bag'
    ros_environment()
    with ros_graph(tmp_path) as env:
        record = Process(['rosbag', 'record', '-O', str(diagnostics_bag), '/diagnostics',
                          '__name:=record_diagnostics'], env, tmp_path / 'record.log')
        controller = plant = None
        try:
            # The laptop's side first, waiting for the robot: on the robot it has a machine of its
            # own, here its start-up (five Python processes, about 7 s of both cores) would starve
            # the plant's 250 Hz IMU loop in its first seconds (docs/hardware.md).
            controller = RosLaunch('controller.launch', {'record': True, 'bag': bag,
                                                         'exit_when_done': True},
                                   env, tmp_path / 'controller.log')
            for line in LAPTOP_READY:
                wait_for(controller, line)
            plant = emulated_plant(tmp_path, env, imu=imu, encoders=encoders,
                                   allowed_publishers='/robot_controller/lqr_DR')
            wait_for(plant, READY)         # the robot stood still while the IMU calibrated
            wait_ended(controller, trajectory.duration + 40.0)
        finally:
            if controller is not None:
                controller.stop()
            record.stop()                  # first: the bag holds the run, not the shutdown
            if plant is not None:
                plant.stop()
    assert not plant.died_nodes(), plant.output()[-4000:]
    check_imu_messages(bag, imu)
    run = read_run(bag)
    done_at = next(t for t, status in run.status if status.startswith('done'))
    # Judged up to the goal: after it the laptop's side shuts down on the same two cores, which
    # slows the plant's loops too (CI: the encoders at 79.5 Hz for a moment, 2.7 s after the goal).
    diagnostics = read_diagnostics(diagnostics_bag)
    during = [d for d in diagnostics if d[0] <= done_at]
    # OK throughout: from the chip's second status (the first may come before its rate window
    # is full).
    chip = [d for d in diagnostics if d[1] == f'diffbot imu: {imu.upper()}']
    chip_during = [d for d in chip[1:] if d[0] <= done_at]
    assert chip_during and all(d[2] == 0 for d in chip_during), [d[3] for d in chip_during if d[2]]
    for name in ('diffbot wheels', 'diffbot encoders', 'diffbot cmd_vel: publishers'):
        assert all(d[2] == 0 for d in during if d[1] == name), name   # no false alarm
    if imu == 'bno055':
        last = chip[-1][4]
        assert last['calibration_restored'] == 'true'
        assert [last[f'calibration/{k}'] for k in ('system', 'gyro', 'accel', 'mag')] == ['3'] * 4
    metrics = tracking_metrics(trajectory, to_world(trajectory.start_pose(), run.truth))
    assert run.end_reason == 'goal_reached'
    assert metrics.goal_distance <= 0.05
    assert metrics.rms_cross_track < 0.02
    if imu == 'bno055':
        assert f'calibration restored from {calibration}' in plant.output()
        saved = json.loads(calibration.read_text())
        assert calibration.stat().st_mtime_ns > before          # saved again at the end
        assert saved['status_when_saved'] == {'system': 3, 'gyro': 3, 'accel': 3, 'mag': 3}
        assert saved['offsets']['magnetometer'] == list(offsets.magnetometer)


def check_imu_messages(bag, imu):
    """/imu/data per REP-145 at the chip's rate: imu_link, covariances from config/hardware.yaml
    (never zero), orientation_covariance[0] = -1 without orientation (MPU6050), a unit quaternion
    with one (BNO055); /joint_states at the plant loop's 100 Hz."""
    from rosbags.rosbag1 import Reader
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS1_NOETIC)
    config = load_hardware_config(None, GEOMETRY).imu
    nominal = {'bno055': config.bno055.rate, 'mpu6050': config.mpu6050.rate}[imu]
    stamps = {'/imu/data': [], '/joint_states': []}
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic in stamps]
        for conn, _, raw in reader.messages(connections=conns):
            msg = store.deserialize_ros1(raw, conn.msgtype)
            stamps[conn.topic].append(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)
            if conn.topic != '/imu/data':
                continue
            assert msg.header.frame_id == 'imu_link'
            assert np.allclose(np.diag(msg.angular_velocity_covariance.reshape(3, 3)),
                               config.angular_velocity_var)
            assert np.allclose(np.diag(msg.linear_acceleration_covariance.reshape(3, 3)),
                               config.linear_acceleration_var)
            o = msg.orientation
            if imu == 'mpu6050':
                assert msg.orientation_covariance[0] == -1.0
            else:
                assert np.allclose(np.diag(msg.orientation_covariance.reshape(3, 3)), config.orientation_var)
                assert np.hypot.reduce([o.x, o.y, o.z, o.w]) == pytest.approx(1.0, abs=0.01)
    for topic, rate in (('/imu/data', nominal), ('/joint_states', 100.0)):
        t = np.array(stamps[topic])
        assert len(t) > 100 and (len(t) - 1) / (t[-1] - t[0]) >= 0.8 * rate, topic   # timer jitter


def read_diagnostics(bag):
    """[(t, name, level, message, values)] of every status on /diagnostics in a bag."""
    from rosbags.rosbag1 import Reader
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS1_NOETIC)
    rows = []
    with Reader(bag) as reader:
        for conn, _, raw in reader.messages():
            msg = store.deserialize_ros1(raw, conn.msgtype)
            t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            rows += [(t, s.name, int(s.level), s.message, {kv.key: kv.value for kv in s.values})
                     for s in msg.status]
    return rows


def node_pid(env, node):
    master = xmlrpc.client.ServerProxy(env['ROS_MASTER_URI'])
    _, _, uri = master.lookupNode('/test', node)
    return xmlrpc.client.ServerProxy(uri).getPid('/test')[2]


def read_trace(path):
    """[(wall time, left, right)] of the motor pins, and whether the node wrote its last line."""
    rows, ended = [], False
    for line in path.read_text().splitlines():
        fields = line.split()
        rows.append(tuple(float(f) for f in fields[:3]))
        ended = ended or fields[-1] == 'end'
    return rows, ended


def world_zero(launch) -> float:
    """ROS time of the emulated world's t = 0, from the node's start-up line."""
    match = re.search(READY + r' ([0-9.]+)', launch.output())
    assert match, launch.output()[-3000:]
    return float(match.group(1))


@pytest.mark.parametrize('signum, encoders', [(signal.SIGTERM, 'kernel'), (signal.SIGINT, 'serial')])
def test_silent_encoders_are_reported_and_a_signal_leaves_the_motors_stopped(tmp_path, signum,
                                                                             encoders):
    watch, stall = EncoderWatchConfig(), StallConfig()
    frozen_time = watch.frozen_time
    rise = stall.min_command / WheelLoopConfig().rate_limit     # s for the command to pass it
    freeze_at, freeze_for = 10.0, 1.0      # s of world time (the world starts with the node)
    scenario = tmp_path / 'frozen.yaml'
    scenario.write_text(textwrap.dedent(f'''\
        name: frozen
        duration: 60.0
        seed: 5
        initial_pose: [0.0, 0.0, 0.0]
        waypoints: [[0.0, 0.0], [5.0, 0.0]]
        disturbances:
          - {{kind: sensor_dropout, sensor: encoders, t: {freeze_at}, duration: {freeze_for}}}
        '''))
    trace = tmp_path / 'motors.trace'
    bag = tmp_path / 'diagnostics.bag'
    ros_environment()
    processes = []
    with ros_graph(tmp_path) as env:
        try:
            record = Process(['rosbag', 'record', '-O', str(bag), '/diagnostics', '__name:=record'],
                             env, tmp_path / 'record.log')
            processes.append(record)
            plant = emulated_plant(tmp_path, env, imu='mpu6050', encoders=encoders,
                                   scenario=scenario, initial_pose='scenario', motor_trace=trace)
            processes.append(plant)
            wait_for(plant, READY)
            zero = world_zero(plant)
            processes.append(Process(['rostopic', 'pub', '-r', '20', '/cmd_vel', 'geometry_msgs/Twist',
                                      '{linear: {x: 0.1}}', '__name:=driver'], env,
                                     tmp_path / 'driver.log'))
            while time.time() < zero + freeze_at + freeze_for + stall.cooldown + 2.0:
                assert plant.running(), plant.output()[-3000:]
                time.sleep(0.1)
            rows, _ = read_trace(trace)
            assert rows and rows[0][0] < zero + freeze_at - 1.0, 'not driving well before the freeze'
            assert rows[-1][1] > 0.0 and rows[-1][2] > 0.0, 'not driving again before the signal'
            signalled = time.time()
            os.kill(node_pid(env, '/plant'), signum)
            assert plant.wait(15.0) is not None, 'roslaunch did not end after its plant did'
        finally:
            for process in reversed(processes):
                process.stop()
    rows, ended = read_trace(trace)
    assert ended and rows[-1][1:] == (0.0, 0.0) and rows[-1][0] >= signalled   # duty 0 at the end

    diagnostics = read_diagnostics(bag)
    t_freeze = zero + freeze_at
    errors = [d for d in diagnostics if d[1] == 'diffbot encoders' and d[2] == ERROR
              and d[0] >= t_freeze - 0.5]
    assert errors, 'the silent encoders were not reported'
    # Loop ticks every 10 ms, which a loaded machine delays by up to about 0.1 s (docs/ros.md),
    # the world's last device update too.
    jitter = 0.1
    if encoders == 'kernel':
        # The device keeps its record: readings frozen. Frozen counts once a motor command
        # passes min_command (the wheel loop, seeing no motion, raises it within ``rise`` s),
        # for frozen_time s; then the stall watch cuts the motors.
        assert frozen_time - jitter <= errors[0][0] - t_freeze <= frozen_time + rise + jitter
        assert 'same reading' in errors[0][3]
        stopped = [d for d in diagnostics if d[1] == 'diffbot wheels' and d[2] == ERROR
                   and d[0] >= t_freeze]
        assert stopped and stall.time - jitter <= stopped[0][0] - t_freeze <= stall.time + rise + jitter
    else:
        # No frames: lost after encoders.timeout; a read waits up to the serial timeout for a
        # frame, so the loop sees it that much later; the motors stop at the same tick.
        serial_timeout = load_hardware_config(None, GEOMETRY).encoders.serial.timeout
        lost = errors[0][0] - t_freeze
        assert watch.timeout - jitter <= lost <= watch.timeout + serial_timeout + jitter
        assert 'no wheel encoder reading' in errors[0][3] and 'motors are stopped' in errors[0][3]
        stopped = [d for d in diagnostics if d[1] == 'diffbot plant: command guard'
                   and d[4]['reason'] == 'no encoder readings' and d[0] >= t_freeze]
        assert stopped and stopped[0][0] - errors[0][0] <= 0.05
    cut = [r for r in rows if stopped[0][0] < r[0] < stopped[0][0] + 0.5]
    assert cut and cut[-1][1:] == (0.0, 0.0)                  # both motors cut
