"""Emulated devices for the real drivers in diffbot.drivers, when no robot is attached.

The drivers run unchanged against these; only what they are handed differs:

- IMU: ``bus = EmulatedI2C(); bus.attach(0x28, Bno055Model(source))`` (or ``Mpu6050Model`` at
  0x68; ``emulated_imu(config, source)`` does this for the configured chip and address), then
  ``open_imu(config, bus=bus)``. ``source`` is any callable returning the current
  ImuSample in imu_link (the simulator's IMU model, with its noise, bias and mount; or
  ``sources.SteadyImu``).
- Encoders, kernel backend: ``KernelEncoderDevice(path)``; call ``write(left, right)`` with the
  simulated raw counts and point ``encoders.kernel.device`` at ``path``.
- Encoders, serial backend: ``SerialEncoderEmulator(counts)``; ``start()`` streams frames on a
  pseudo-terminal whose ``port`` goes in ``encoders.serial.port``.
- Encoders, gpio backend: ``factory = mock_pin_factory()``; ``QuadratureSignal(factory, a, b)``
  per wheel, ``move_to(count)``; the reader is built with ``pin_factory=factory``.
- Motors: ``DRV8835Motors(config, pin_factory=factory)`` and ``MotorPins(factory, config)``,
  whose ``commands()`` gives the (left, right) commands, +-480 forward positive, for the
  simulated motors.
"""
from diffbot.drivers.emulated.bno055 import Bno055Model
from diffbot.drivers.emulated.encoders import KernelEncoderDevice, QuadratureSignal, SerialEncoderEmulator
from diffbot.drivers.emulated.i2c import EmulatedI2C, RegisterDevice
from diffbot.drivers.emulated.imu import EmulatedImu, emulated_imu
from diffbot.drivers.emulated.motors import MotorPins, mock_pin_factory
from diffbot.drivers.emulated.mpu6050 import Mpu6050Model
from diffbot.drivers.emulated.sources import SteadyImu

__all__ = ['Bno055Model', 'EmulatedI2C', 'EmulatedImu', 'KernelEncoderDevice', 'MotorPins',
           'Mpu6050Model', 'QuadratureSignal', 'RegisterDevice', 'SerialEncoderEmulator', 'SteadyImu',
           'emulated_imu', 'mock_pin_factory']
