"""The hardware plant's wheel drive: encoder counts -> wheel angles and ground speeds -> one
wheel-speed loop per wheel (diffbot.wheel_loop) -> the DRV8835's motor commands.

The raw counts are unwrapped and glitches rejected (``TickUnwrapper``, ``WheelMotionTracker``),
each wheel's ground speed is measured from the count difference, and each motor is driven
through its ``WheelSpeedLoop``. Any exception raised while reading or driving stops the motors
before it propagates. No ROS, no clock of its own: the plant node gives it the time.
"""
from __future__ import annotations

from typing import Optional

from diffbot.drivers.encoders import EncoderError, EncoderReader
from diffbot.drivers.motors import DRV8835Motors
from diffbot.kinematics import RobotGeometry, TickUnwrapper, WheelMotionTracker
from diffbot.types import WheelAngles
from diffbot.wheel_loop import WheelLoopConfig, WheelSpeedLoop


class WheelDrive:
    """Encoders -> wheel angles and ground speeds -> one WheelSpeedLoop per wheel -> the motors.

    encoders: an EncoderReader (raw counts). motors: DRV8835Motors (commands +-480, forward
    positive). geometry: RobotGeometry (signs, counts, wrap-around, glitch limit). loop: the
    wheel loop's gains and rate. Any exception raised through ``read`` or ``drive`` stops the
    motors before it propagates. No ROS, no clock of its own: ``drive`` is given the time.
    """

    def __init__(self, encoders: EncoderReader, motors: DRV8835Motors, geometry: RobotGeometry,
                 loop: WheelLoopConfig):
        self.encoders = encoders
        self.motors = motors
        self.geometry = geometry
        self.period = 1.0 / loop.rate
        self.unwrapper = TickUnwrapper(geometry)
        self.tracker = WheelMotionTracker(geometry)
        self.loops = (WheelSpeedLoop(loop), WheelSpeedLoop(loop))
        self.angles: Optional[WheelAngles] = None
        self.speeds = (0.0, 0.0)           # m/s, from the last accepted encoder motion
        self.commands = (0.0, 0.0)         # driver units, as applied
        self.read_errors = 0
        self.last_error = ''
        self._driven_at: Optional[float] = None

    def read(self) -> Optional[WheelAngles]:
        """Both wheels' angles now (rad, forward positive), or None when the encoders gave no
        reading this time (EncoderError: counted in read_errors, the reader stays usable)."""
        try:
            ticks = self.encoders.read()
        except EncoderError as exc:
            self.read_errors += 1
            self.last_error = str(exc)
            return None
        except BaseException:
            self.cut()
            raise
        angles = self.unwrapper.update(ticks)
        motion = self.tracker.update(angles)
        if motion is not None:
            self.speeds = (motion.v_left, motion.v_right)
        self.angles = angles
        return angles

    def drive(self, v_left: float, v_right: float, now: float) -> tuple[float, float]:
        """One tick of both wheel loops towards the target ground speeds (m/s) at time now (s);
        returns the motor commands applied."""
        dt = self.period if self._driven_at is None else now - self._driven_at
        if not 0.0 < dt < 10.0 * self.period:    # first tick after a stop, or a clock step
            dt = self.period
        self._driven_at = now
        try:
            left = self.loops[0].update(v_left, self.speeds[0], dt)
            right = self.loops[1].update(v_right, self.speeds[1], dt)
            self.commands = self.motors.command(left, right)
        except BaseException:
            self.cut()
            raise
        return self.commands

    def cut(self) -> None:
        """Motors off (enable low, the DRV8835 brakes), loops reset."""
        try:
            self.motors.stop()
        finally:
            for loop in self.loops:
                loop.reset()
            self.commands = (0.0, 0.0)
            self._driven_at = None

    def close(self) -> None:
        """Stop the motors, release their pins and the encoders; safe to call more than once."""
        try:
            self.cut()
        finally:
            try:
                self.motors.close()
            finally:
                self.encoders.close()
