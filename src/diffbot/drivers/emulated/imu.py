"""The configured IMU chip emulated: its register model on an emulated I2C bus.

``emulated_imu(config, source)`` attaches a ``Bno055Model`` or ``Mpu6050Model`` (config.type)
fed by ``source`` at the configured address (the chip's default when None) of a new
``EmulatedI2C``; ``open_imu(config, bus=bus)`` then starts the real driver on it.
"""
from __future__ import annotations

from typing import Callable, NamedTuple

from diffbot.drivers import bno055, mpu6050
from diffbot.drivers.config import ImuConfig
from diffbot.drivers.emulated.bno055 import Bno055Model
from diffbot.drivers.emulated.i2c import EmulatedI2C, RegisterDevice
from diffbot.drivers.emulated.mpu6050 import Mpu6050Model
from diffbot.types import ImuSample


class EmulatedImu(NamedTuple):
    """bus: the EmulatedI2C. address: where the chip answers. chip: its register model."""
    bus: EmulatedI2C
    address: int
    chip: RegisterDevice


def emulated_imu(config: ImuConfig, source: Callable[[], ImuSample]) -> EmulatedImu:
    """The chip config.type names, fed by ``source`` (the current ImuSample in imu_link), on a
    new emulated bus at config.address (None: the chip's default, 0x28 or 0x68)."""
    if config.type == 'bno055':
        chip, default = Bno055Model(source), bno055.DEFAULT_ADDRESS
    else:
        chip, default = Mpu6050Model(source), mpu6050.DEFAULT_ADDRESS
    address = default if config.address is None else config.address
    bus = EmulatedI2C()
    bus.attach(address, chip)
    return EmulatedImu(bus, address, chip)
