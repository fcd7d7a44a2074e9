"""``python -m diffbot check-imu | check-encoders | check-motors``: live readings from the hardware.

Each check opens its device from config/hardware.yaml (or ``--config FILE``), prints readings for
``--seconds`` and a summary. ``--emulated`` runs the same drivers against the emulated devices of
diffbot.drivers.emulated, so the checks run anywhere. An absent device or bus is one line on
stderr and exit code 2.
"""
from __future__ import annotations

import dataclasses
import logging
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from diffbot import config as cfg
from diffbot.drivers.config import ENCODER_BACKENDS, IMU_TYPES, load_hardware_config
from diffbot.drivers.errors import HardwareUnavailable
from diffbot.drivers.imu import BiasCalibrationError
from diffbot.kinematics import RobotGeometry, TickUnwrapper, WheelMotionTracker

#: Ground speed, m/s, of the emulated wheels in check-encoders --emulated.
EMULATED_WHEEL_SPEED = 0.1
#: m/s of a wheel at full command (480) in check-motors --emulated (the 120:1 motor at 6 V).
EMULATED_TOP_SPEED = 0.6


def add_parsers(sub) -> None:
    """Register check-imu, check-encoders and check-motors on an argparse subparsers object."""
    def common(p, seconds):
        p.add_argument('--config', type=Path, default=None,
                       help='hardware YAML (default: config/hardware.yaml, else built-in defaults)')
        p.add_argument('--seconds', type=float, default=seconds, help=f'how long (default {seconds})')
        p.add_argument('--print-rate', type=float, default=10.0, help='lines per second (default 10)')
        p.add_argument('--emulated', action='store_true',
                       help='use the emulated devices instead of the hardware')

    p = sub.add_parser('check-imu', help='print live IMU readings',
                       description='Start the IMU (gyro-bias calibration included), print its '
                                   'readings and the achieved sample rate.')
    common(p, 10.0)
    p.add_argument('--imu', choices=IMU_TYPES, default=None, help='override imu.type')
    p.add_argument('--no-bias', action='store_true', help='skip the gyro-bias calibration')
    p.add_argument('--save-calibration', action='store_true',
                   help='BNO055: save its calibration offsets at the end if fully calibrated '
                        '(move it through the calibration motions meanwhile)')
    p.set_defaults(func=check_imu)

    p = sub.add_parser('check-encoders', help='print live wheel-encoder readings',
                       description='Read the wheel encoders; print counts, wheel angles and speeds.')
    common(p, 10.0)
    p.add_argument('--backend', choices=ENCODER_BACKENDS, default=None, help='override encoders.backend')
    p.add_argument('--rate', type=float, default=100.0, help='reads per second (default 100)')
    p.add_argument('--robot', type=Path, default=None, help='robot geometry YAML (default config/robot.yaml)')
    p.set_defaults(func=check_encoders)

    p = sub.add_parser('check-motors', help='drive each motor both ways and print what happens',
                       description='Drive left forward, left backward, right forward, right backward '
                                   'in turn at --command; with --encoders, report which way each '
                                   'wheel turned.')
    common(p, 4.0)
    p.add_argument('--command', type=float, default=120.0, help='command, of +-480 (default 120)')
    p.add_argument('--encoders', action='store_true', help='read the encoders to check the signs')
    p.add_argument('--robot', type=Path, default=None, help='robot geometry YAML (default config/robot.yaml)')
    p.set_defaults(func=check_motors)


def _fail(command: str, message: str, code: int = 2) -> int:
    print(f'{command}: {message}', file=sys.stderr)
    return code


def _log_to_stderr(command: str) -> None:
    """The drivers' log messages (calibration, rejections) on stderr, prefixed by the command."""
    logger = logging.getLogger('diffbot')
    for handler in [h for h in logger.handlers if getattr(h, 'check_hw', False)]:
        logger.removeHandler(handler)
    handler = logging.StreamHandler(sys.stderr)
    handler.check_hw = True
    handler.setFormatter(logging.Formatter(f'{command}: %(message)s'))
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)


def _load(args, command: str):
    _log_to_stderr(command)
    hw = load_hardware_config(args.config)
    robot = getattr(args, 'robot', None)
    geometry = cfg.load(RobotGeometry, robot if robot else cfg.CONFIG_DIR / 'robot.yaml')
    return hw, geometry


class _Pacer:
    """Paces a loop at ``rate`` Hz for ``seconds``; ``due_print`` is True at ``print_rate``."""

    def __init__(self, seconds: float, rate: float, print_rate: float):
        self.start = time.monotonic()
        self.end = self.start + seconds
        self.period = 1.0 / rate
        self.print_period = 1.0 / print_rate
        self._next = self.start
        self._next_print = self.start

    def tick(self) -> bool:
        """Wait for the next period; False when the time is up."""
        self._next += self.period
        delay = self._next - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        elif delay < -self.period:      # fell behind (a slow read): do not burst to catch up
            self._next = time.monotonic()
        return time.monotonic() < self.end

    @property
    def elapsed(self) -> float:
        return time.monotonic() - self.start

    def due_print(self) -> bool:
        if time.monotonic() >= self._next_print:
            self._next_print += self.print_period
            return True
        return False


# check-imu ------------------------------------------------------------------------------------
def check_imu(args) -> int:
    """Print live IMU readings for args.seconds; exit 2 if the IMU or its bus is absent."""
    from diffbot.drivers.imu import open_imu
    try:
        hw, _ = _load(args, 'check-imu')
    except cfg.ConfigError as exc:
        return _fail('check-imu', str(exc))
    imu_cfg = hw.imu if args.imu is None else dataclasses.replace(hw.imu, type=args.imu)
    with tempfile.TemporaryDirectory(prefix='diffbot-emulated-') as scratch:
        bus, source = None, None
        if args.emulated:
            imu_cfg, bus, source = _emulated_imu(imu_cfg, Path(scratch))
        try:
            reader = open_imu(imu_cfg, bus=bus, calibrate=not args.no_bias)
        except HardwareUnavailable as exc:
            return _fail('check-imu', str(exc))
        except BiasCalibrationError as exc:
            return _fail('check-imu', str(exc), code=1)
        return _run_imu(args, imu_cfg, reader, source)


def _run_imu(args, imu_cfg, reader, source) -> int:
    chip = reader.chip
    if source is not None:
        source.yaw_rate = 0.3      # the emulated robot starts turning once calibrated
    status = getattr(chip, 'calibration_status', None)
    print(f'check-imu: {chip.name}, polled at {imu_cfg.rate:.0f} Hz; gyro bias '
          f'({", ".join(f"{b:+.5f}" for b in reader.bias)}) rad/s')
    pacer = _Pacer(args.seconds, imu_cfg.rate, args.print_rate)
    try:
        while pacer.tick():
            sample = reader.read()
            if sample is None or not pacer.due_print():
                continue
            print(_imu_line(pacer.elapsed, sample, _status(status), reader.stats))
        elapsed = pacer.elapsed
        s = reader.stats
        print(f'check-imu: {s.reads} samples in {elapsed:.1f} s ({s.reads / elapsed:.1f} Hz), '
              f'{s.i2c_errors} I2C errors, {s.failed_reads} failed reads')
        return _save_calibration(chip) if args.save_calibration else 0
    finally:
        reader.close()


def _imu_line(t, sample, status, stats) -> str:
    g = sample.angular_velocity
    line = f't={t:6.2f} s  gyro {g[0]:+.4f} {g[1]:+.4f} {g[2]:+.4f} rad/s'
    if sample.linear_acceleration is not None:
        a = sample.linear_acceleration
        line += f'  accel {a[0]:+6.2f} {a[1]:+6.2f} {a[2]:+6.2f} m/s^2'
    if sample.orientation is not None:
        x, y, z, w = sample.orientation
        yaw = math.degrees(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
        line += f'  yaw {yaw:+7.2f} deg'
    if status is not None:
        line += f'  calib {status}'
    if stats.i2c_errors:
        line += f'  I2C errors {stats.i2c_errors}'
    return line


def _status(calibration_status):
    """The BNO055's calibration status, or None (MPU6050, or the bus failed this time)."""
    if calibration_status is None:
        return None
    try:
        return calibration_status()
    except OSError:
        return None


def _save_calibration(chip) -> int:
    if not hasattr(chip, 'save_calibration'):
        print(f'check-imu: {chip.name} has no calibration to save')
        return 1
    status = chip.calibration_status()
    if not status.complete_for(chip.config.mode):
        print(f'check-imu: not fully calibrated ({status}); offsets not saved')
        return 1
    print(f'check-imu: calibration saved to {chip.save_calibration()}')
    return 0


def _emulated_imu(imu_cfg, scratch: Path):
    """The configured chip on an emulated bus, fed by a still (then turning) level IMU; the
    BNO055's calibration file goes in ``scratch``, never over the real robot's."""
    from diffbot.drivers.emulated import SteadyImu, emulated_imu
    source = SteadyImu(gyro_bias=(0.002, -0.001, 0.004))
    if imu_cfg.type == 'bno055':
        calib = str(scratch / 'bno055_calibration.json')
        imu_cfg = dataclasses.replace(imu_cfg, bno055=dataclasses.replace(imu_cfg.bno055,
                                                                           calibration_file=calib))
    return imu_cfg, emulated_imu(imu_cfg, source).bus, source


# Emulated wheels for check-encoders and check-motors --------------------------------------------
class _EmulatedWheels:
    """Emulated encoder hardware of the configured backend, driven by wheel ground speeds.

    ``speeds`` (left, right), m/s forward; ``update()`` advances the counts to now and pushes them
    to the device; ``reader`` is the real backend reading it.
    """

    def __init__(self, enc_cfg, geometry: RobotGeometry, pin_factory=None):
        from diffbot.drivers import emulated
        from diffbot.drivers.encoders import open_encoders
        self.geometry = geometry
        self.speeds = (0.0, 0.0)
        self._distance = np.zeros(2)
        self._t = time.monotonic()
        self._closers = []
        backend = enc_cfg.backend
        if backend == 'kernel':
            scratch = tempfile.TemporaryDirectory(prefix='diffbot-emulated-')
            path = Path(scratch.name) / 'encoders'
            device = emulated.KernelEncoderDevice(path, enc_cfg.kernel.layout)
            self._push = device.write
            self._closers += [device.close, scratch.cleanup]
            enc_cfg = dataclasses.replace(enc_cfg, kernel=dataclasses.replace(enc_cfg.kernel, device=str(path)))
        elif backend == 'serial':
            mcu = emulated.SerialEncoderEmulator(counts=self._counts, rate=200.0)
            self._push = lambda left, right: None     # the emulator streams on its own
            self._closers.append(mcu.close)
            enc_cfg = dataclasses.replace(enc_cfg, serial=dataclasses.replace(enc_cfg.serial, port=mcu.port))
        else:
            pin_factory = pin_factory or emulated.mock_pin_factory()
            g = enc_cfg.gpio
            signals = (emulated.QuadratureSignal(pin_factory, g.left_a, g.left_b),
                       emulated.QuadratureSignal(pin_factory, g.right_a, g.right_b))
            self._push = lambda left, right: (signals[0].move_to(left), signals[1].move_to(right))
        self.reader = open_encoders(enc_cfg, pin_factory=pin_factory)
        self._closers.insert(0, self.reader.close)
        if backend == 'serial':
            mcu.start()

    def _counts(self) -> tuple[int, int]:
        g = self.geometry
        now = time.monotonic()
        self._distance += np.asarray(self.speeds) * (now - self._t)
        self._t = now
        left, right = self._distance / g.metres_per_count
        return int(g.left_encoder_sign * left), int(g.right_encoder_sign * right)

    def update(self) -> None:
        self._push(*self._counts())

    def close(self) -> None:
        for close in self._closers:
            close()


# check-encoders -------------------------------------------------------------------------------
def check_encoders(args) -> int:
    """Print live encoder readings for args.seconds; exit 2 if the device is absent."""
    from diffbot.drivers.encoders import EncoderError, open_encoders
    try:
        hw, geometry = _load(args, 'check-encoders')
    except cfg.ConfigError as exc:
        return _fail('check-encoders', str(exc))
    enc_cfg = hw.encoders if args.backend is None else dataclasses.replace(hw.encoders, backend=args.backend)
    wheels = None
    try:
        if args.emulated:
            wheels = _EmulatedWheels(enc_cfg, geometry)
            wheels.speeds = (EMULATED_WHEEL_SPEED, EMULATED_WHEEL_SPEED)
            reader = wheels.reader
        else:
            reader = open_encoders(enc_cfg)
    except HardwareUnavailable as exc:
        return _fail('check-encoders', str(exc))
    unwrapper, tracker = TickUnwrapper(geometry), WheelMotionTracker(geometry)
    print(f'check-encoders: backend {enc_cfg.backend}, {geometry.counts_per_wheel_rev:.0f} counts per '
          'wheel revolution; angles and speeds forward positive')
    pacer = _Pacer(args.seconds, args.rate, args.print_rate)
    reads = errors = 0
    last_motion = None
    try:
        while pacer.tick():
            if wheels is not None:
                wheels.update()
            try:
                ticks = reader.read()
            except EncoderError as exc:
                errors += 1
                print(f'check-encoders: {exc}')
                continue
            reads += 1
            angles = unwrapper.update(ticks)
            last_motion = tracker.update(angles) or last_motion
            if pacer.due_print():
                line = (f't={pacer.elapsed:6.2f} s  counts L {ticks.left:+9d} R {ticks.right:+9d}  '
                        f'wheels L {angles.left:+8.3f} R {angles.right:+8.3f} rad')
                if last_motion is not None:
                    line += f'  speed L {last_motion.v_left:+.3f} R {last_motion.v_right:+.3f} m/s'
                print(line)
    finally:
        (wheels or reader).close()
    print(f'check-encoders: {reads} reads in {pacer.elapsed:.1f} s, {errors} failed, '
          f'{tracker.rejections} rejected as glitches{_backend_counters(reader)}')
    return 0


def _backend_counters(reader) -> str:
    names = ('frames', 'checksum_errors', 'garbage', 'lost', 'short_reads')
    found = [f'{n.replace("_", " ")} {getattr(reader, n)}' for n in names if hasattr(reader, n)]
    return (', ' + ', '.join(found)) if found else ''


# check-motors ---------------------------------------------------------------------------------
def check_motors(args) -> int:
    """Drive each motor forward and backward in turn at args.command; exit 2 if the pins are absent.

    With --encoders, report whether each wheel turned the way its command says (a wrong sign
    in motors.*_sign or the robot's encoder signs shows here).
    """
    from diffbot.drivers.encoders import EncoderError, open_encoders
    from diffbot.drivers.motors import MAX_COMMAND, DRV8835Motors
    try:
        hw, geometry = _load(args, 'check-motors')
    except cfg.ConfigError as exc:
        return _fail('check-motors', str(exc))
    if not 0 < abs(args.command) <= MAX_COMMAND:
        return _fail('check-motors', f'--command must be within +-{MAX_COMMAND} and not 0')
    factory = pins = wheels = encoders = None
    if args.emulated:
        from diffbot.drivers.emulated import MotorPins, mock_pin_factory
        factory = mock_pin_factory()
        pins = MotorPins(factory, hw.motors)
    try:
        motors = DRV8835Motors(hw.motors, pin_factory=factory)
    except HardwareUnavailable as exc:
        return _fail('check-motors', str(exc))
    code = 0
    with motors:
        try:
            if args.encoders and args.emulated:
                wheels = _EmulatedWheels(hw.encoders, geometry, pin_factory=factory)
                encoders = wheels.reader
            elif args.encoders:
                encoders = open_encoders(hw.encoders)
        except HardwareUnavailable as exc:
            return _fail('check-motors', str(exc))
        unwrapper = TickUnwrapper(geometry)
        steps = [('left', args.command, 0.0), ('left', -args.command, 0.0),
                 ('right', 0.0, args.command), ('right', 0.0, -args.command)]
        step_time = args.seconds / len(steps)
        try:
            for wheel, left, right in steps:
                start = _angles(encoders, wheels, unwrapper)
                motors.command(left, right)
                pacer = _Pacer(step_time, 100.0, args.print_rate)
                while pacer.tick():
                    if pins is not None and wheels is not None:
                        wheels.speeds = tuple(c / MAX_COMMAND * EMULATED_TOP_SPEED for c in pins.commands())
                    if pacer.due_print():
                        print(f'check-motors: {wheel:5s} {left + right:+6.0f}  {_pin_text(hw.motors, pins)}')
                    _angles(encoders, wheels, unwrapper)
                motors.stop()
                end = _angles(encoders, wheels, unwrapper)
                if start is not None and end is not None:
                    ok = _report_turn(wheel, left + right, start, end)
                    code = code or (0 if ok else 1)
        except EncoderError as exc:
            code = _fail('check-motors', str(exc), code=1)
        finally:
            if wheels is not None:
                wheels.close()
            elif encoders is not None:
                encoders.close()
    print(f'check-motors: done, motors stopped ({motors.clamped} commands clamped)')
    return code


def _angles(encoders, wheels, unwrapper):
    if encoders is None:
        return None
    if wheels is not None:
        wheels.update()
    return unwrapper.update(encoders.read())


def _pin_text(motors_cfg, pins) -> str:
    if pins is None:
        return 'commanded'
    left, right = pins.raw()
    return (f'pins: motor 1 (GPIO {motors_cfg.left_enable}/{motors_cfg.left_phase}) {left:+6.1f}, '
            f'motor 2 (GPIO {motors_cfg.right_enable}/{motors_cfg.right_phase}) {right:+6.1f} of 480')


def _report_turn(wheel: str, command: float, start, end) -> bool:
    moved = {'left': end.left - start.left, 'right': end.right - start.right}
    turned = moved[wheel]
    other = moved['right' if wheel == 'left' else 'left']
    ok = turned * command > 0 and abs(other) < abs(turned) / 4
    verdict = 'ok' if ok else 'WRONG: check motors.*_sign, the wiring and the encoder signs'
    print(f'check-motors: {wheel} {command:+.0f} turned the {wheel} wheel {turned:+.3f} rad '
          f'(other wheel {other:+.3f} rad): {verdict}')
    return ok
