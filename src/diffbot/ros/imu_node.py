"""The IMU node: a BNO055 or an MPU6050 on I2C, published as /imu/data (REP-145).

  publishes  imu/data      sensor_msgs/Imu in imu_link (the chip's axes; the mounting rotation
                           imu_link -> base_link is the URDF's TF and the estimators' imu_mount),
                           stamped when the chip was read: angular velocity (rad/s, gyro bias
                           removed), linear acceleration (m/s^2, specific force, gravity
                           included) and, from the BNO055, the fused orientation. Covariances
                           from config/hardware.yaml (imu.*_var), never zero;
                           orientation_covariance[0] = -1 for the MPU6050, which has none.
                           With /diffbot/ros/plant/imu_average N > 1, the mean of every N
                           samples (diffbot.drivers.imu.ImuAverage: a WiFi link's share).
             /diagnostics  'diffbot imu: <chip>': rate, age, I2C errors, failed reads, recoveries,
                           the gyro bias, the BNO055's calibration status and file, and
                           publish_dropped (messages the outbox had no room for)

Start-up (``diffbot.drivers.open_imu``): the chip is started through the Adafruit library; the
BNO055's calibration offsets are restored from imu.bno055.calibration_file if it exists; the gyro
bias is measured while the robot stands still (a batch in which it moved is rejected with a
warning saying what moved, and retried; the node gives up with one line after imu.bias.attempts
batches). Then the chip is polled at its rate (BNO055 100 Hz, MPU6050 250 Hz). I2C errors are
retried, counted and reported, never raised; a BNO055 that reports itself fully calibrated for
its mode saves its offsets when the node ends (save_calibration_on_close), so the calibration
survives a reboot. The read loop hands its messages to an ``outbox.Outbox`` (a thread that
publishes them), so that rospy's wait at every publication never delays the next read.

Configuration: the imu section of config/hardware.yaml (``~hardware_config`` names another file;
``~imu`` overrides imu.type, as plant.launch's imu:= does), /diffbot/plant_supervision/diagnostics.
"""
from __future__ import annotations

import math
import threading
import time
from typing import Callable, Optional

import numpy as np
import rospy
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import Imu

from diffbot.diagnostics import Health
from diffbot.drivers.bno055 import CalibrationFileError, load_offsets
from diffbot.drivers.config import ImuConfig
from diffbot.drivers.imu import ImuAverage, open_imu
from diffbot.kinematics import RobotGeometry
from diffbot.plant.health import DiagnosticsSchedule, calibration_health, imu_monitor
from diffbot.ros import params
from diffbot.ros.diagnostics import status_msg
from diffbot.ros.outbox import Outbox
from diffbot.ros.plant_common import load_hardware, load_supervision, run_hardware_node
from diffbot.ros.plant_convert import imu_msg_from_sample, sec_to_stamp
from diffbot.ros.watchdog import publisher

BNO055_FUSION_RANGE_DPS = 2000     # deg/s: the gyro range the BNO055's fusion modes set
JOIN_TIMEOUT = 0.5          # s of wall time the shutdown waits for the read loop
STATUS_PERIOD = 1.0         # s between reads of the BNO055's calibration status


class ImuNode:
    """See the module docstring.

    config: the IMU's configuration (default: plant_common.load_hardware's). bus: an I2C bus object
    (default: the one the config names; the emulated robot passes its emulated bus).
    hardware_id: for the diagnostics.
    """

    def __init__(self, config: Optional[ImuConfig] = None, bus=None, hardware_id: str = 'robot'):
        ros = params.load_ros_config()
        if config is None:
            config = load_hardware(params.load(RobotGeometry, 'robot')).imu
        self.config = config
        self.frame = ros.frames.imu
        self.hardware_id = hardware_id
        supervision = load_supervision()
        self.clock: Callable[[], float] = rospy.get_time
        self.calibration_file = self._calibration_file(config)
        saved = self._saved_offsets()
        rospy.loginfo(f'{config.type.upper()}: starting; keep the robot still for the gyro-bias '
                      f'calibration')
        self.reader = open_imu(config, bus=bus, clock=self.clock)
        self.chip = self.reader.chip
        self.restored = saved is not None and self._offsets_now() == saved
        self.monitor = imu_monitor(supervision, self.chip.name, config.rate,
                                   self._gyro_full_scale(config))
        self.schedule = DiagnosticsSchedule(supervision.diagnostics.period)
        self.calibration = None
        self._acc_cov = list((np.eye(3) * config.linear_acceleration_var).reshape(9))
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._shut_down = False
        q = ros.plant.queue_size
        self.pub = publisher(ros.topics.imu, Imu, queue_size=q)
        self.average = ImuAverage(params.private('imu_average', ros.plant.imu_average, int))
        self.diag_pub = publisher('/diagnostics', DiagnosticArray, queue_size=10)
        self.outbox = Outbox('imu-publish', capacity=max(1, round(config.rate)))   # 1 s of samples
        rospy.on_shutdown(self.shutdown)
        self._thread = threading.Thread(target=self._run, name='imu-loop', daemon=True)
        self._thread.start()
        bias = ', '.join(f'{b:+.5f}' for b in self.reader.bias)
        rospy.loginfo(f'{self.chip.name}: publishing {ros.topics.imu} in {self.frame} at '
                      f'{config.rate:g} Hz; gyro bias ({bias}) rad/s'
                      + (f'; calibration restored from {self.calibration_file}' if self.restored else ''))

    @staticmethod
    def _gyro_full_scale(config: ImuConfig) -> float:
        """rad/s: the MPU6050's configured range; the BNO055's fusion modes fix 2000 deg/s."""
        dps = config.mpu6050.gyro_range_dps if config.type == 'mpu6050' else BNO055_FUSION_RANGE_DPS
        return math.radians(dps)

    @staticmethod
    def _calibration_file(config: ImuConfig) -> str:
        return config.bno055.calibration_file if config.type == 'bno055' else ''

    def _saved_offsets(self):
        """The offsets in the BNO055's calibration file, or None (no file, unreadable, MPU6050)."""
        if not self.calibration_file:
            return None
        try:
            return load_offsets(self.calibration_file)
        except CalibrationFileError:
            return None

    def _offsets_now(self):
        try:
            return self.chip.read_offsets()
        except OSError:
            return None

    # -------------------------------------------------------------------- the loop
    def _run(self) -> None:
        period = 1.0 / self.config.rate
        next_tick = time.monotonic()
        next_status = next_tick
        while not self._stop.is_set() and not rospy.is_shutdown():
            sample = self.reader.read()           # I2C errors: retried and counted, None if lost
            now = self.clock()
            if sample is not None:
                w = tuple(sample.angular_velocity)
                accel = () if sample.linear_acceleration is None else tuple(sample.linear_acceleration)
                self.monitor.reading(now, sample.stamp, w + accel, ranged=w)
                sent = self.average.push(sample)
                if sent is not None:
                    msg = imu_msg_from_sample(sent, self.frame)
                    msg.linear_acceleration_covariance = self._acc_cov
                    self.outbox.put(self.pub, msg)
            else:
                self.monitor.rejected('i2c', now)      # every retry failed: no sample this time
            if time.monotonic() >= next_status:
                next_status += STATUS_PERIOD
                self._read_calibration_status()
            self._publish_diagnostics(now)
            next_tick += period
            delay = next_tick - time.monotonic()
            if delay > 0.0:
                self._stop.wait(delay)
            elif delay < -period:                 # fell behind: no burst to catch up
                next_tick = time.monotonic()

    def _read_calibration_status(self) -> None:
        status = getattr(self.chip, 'calibration_status', None)
        if status is None:
            return
        try:
            self.calibration = status()
        except OSError:
            self.reader.stats.i2c_errors += 1

    # -------------------------------------------------------------------- diagnostics
    def status(self, now: float) -> Health:
        """The IMU's health ('diffbot imu: <chip>'): its stream (rate, age, frozen or clipped
        samples), the BNO055's calibration, and the reader's and outbox's counters."""
        health = calibration_health(self.monitor.health(now), self.chip.name, self.calibration,
                                    self.config.bno055.mode)
        stats = self.reader.stats
        calibration = self.calibration
        values = dict(health.values)
        values.update({'i2c_errors': stats.i2c_errors, 'failed_reads': stats.failed_reads,
                       'bias_rejections': stats.bias_rejections,
                       'recoveries': getattr(self.chip, 'recoveries', 0),
                       'publish_dropped': self.outbox.dropped,
                       'gyro_bias': ' '.join(f'{b:.5f}' for b in self.reader.bias)})
        if calibration is not None:
            values.update({'calibration/system': calibration.system, 'calibration/gyro': calibration.gyro,
                           'calibration/accel': calibration.accel, 'calibration/mag': calibration.mag})
        if self.calibration_file:
            values.update({'calibration_file': self.calibration_file,
                           'calibration_restored': 'true' if self.restored else 'false'})
        return Health(f'diffbot imu: {self.chip.name}', health.level, health.message,
                      tuple((k, str(v)) for k, v in values.items()))

    def _publish_diagnostics(self, now: float, force: bool = False) -> None:
        health = self.status(now)
        if self.schedule.due(now, (health.level,)) or force:
            msg = DiagnosticArray()
            msg.header.stamp = sec_to_stamp(now)
            msg.status = [status_msg(health, hardware_id=self.hardware_id)]
            self.outbox.put(self.diag_pub, msg)

    # -------------------------------------------------------------------- shutdown
    def shutdown(self) -> None:
        """End the read loop and send what it left, then release the chip (the BNO055 saves its
        calibration here)."""
        with self._lock:
            if self._shut_down:
                return
            self._shut_down = True
        self._stop.set()
        if threading.current_thread() is not self._thread:
            self._thread.join(JOIN_TIMEOUT)
        self.outbox.close()
        self.reader.close()


def main() -> None:
    run_hardware_node('imu', ImuNode)
