"""The IMU node on an emulated chip of a robot standing still: nodes/imu where there is no Pi.

    python -m diffbot.ros.emulated_imu_node [__name:=imu] [_imu:=bno055|mpu6050]
                                            [_hardware_config:=FILE] [_calibration_dir:=DIR]

The real ``ImuNode`` and the real Adafruit driver, given an in-process emulated I2C bus
(diffbot.drivers.emulated) with the configured chip's register model at its address, as the
emulated robot (diffbot.ros.emulated_hardware_node) gives them, but without the simulator: the
chip reports a level IMU at rest (``SteadyImu``) with a real gyro's and accelerometer's noise at
rest, so that the gyro-bias calibration passes at once and the readings are never frozen.
``python -m diffbot bench`` measures nodes/imu's memory and start-up with it
(diffbot.ros.bench_robot); beyond the node's own code this process holds only the chip's
register model.

Private parameters as nodes/imu's (``~imu``, ``~hardware_config``), and ``~calibration_dir``:
where the emulated BNO055 keeps its calibration file (default $ROS_HOME/diffbot/emulated, never
the real robot's file).
"""
from __future__ import annotations

import dataclasses
import os
from pathlib import Path

from diffbot.drivers.config import HardwareConfig
from diffbot.drivers.emulated import SteadyImu, emulated_imu
from diffbot.kinematics import RobotGeometry
from diffbot.ros import params
from diffbot.ros.imu_node import ImuNode
from diffbot.ros.plant_common import load_hardware, run_hardware_node

GYRO_NOISE = 0.002          # rad/s, standard deviation at rest (config/hardware.yaml)
ACCEL_NOISE = 0.02          # m/s^2


def emulated_calibration(hardware: HardwareConfig) -> HardwareConfig:
    """``hardware`` with the BNO055's calibration file in ``~calibration_dir`` (default
    $ROS_HOME/diffbot/emulated), so that an emulated chip never overwrites the robot's."""
    ros_home = os.environ.get('ROS_HOME', os.path.expanduser('~/.ros'))
    folder = Path(params.private('calibration_dir', os.path.join(ros_home, 'diffbot', 'emulated'), str))
    return dataclasses.replace(hardware, imu=dataclasses.replace(hardware.imu, bno055=dataclasses.replace(
        hardware.imu.bno055, calibration_file=str(folder / 'bno055_calibration.json'))))


def build() -> ImuNode:
    """The IMU node on the configured chip, emulated, fed by a still level IMU."""
    config = emulated_calibration(load_hardware(params.load(RobotGeometry, 'robot'))).imu
    source = SteadyImu(gyro_noise=GYRO_NOISE, accel_noise=ACCEL_NOISE)
    return ImuNode(config, bus=emulated_imu(config, source).bus, hardware_id='emulated')


def main() -> None:
    run_hardware_node('imu', build)


if __name__ == '__main__':
    main()
