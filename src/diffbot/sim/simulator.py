"""The simulated robot as a plant: commands in, sensor readings out, ground truth on the side.

    sim = Simulator(load_sim_config(), RobotGeometry(), seed=1)
    sim.set_command(BodyTwist(0.0, 0.2, 0.0))       # a cmd_vel
    for delivery in sim.advance(1.0):               # readings delivered in (0, 1] s
        ...                                         # delivery.reading: WheelAngles | ImuSample
    sim.truth                                       # GroundTruth now

Timeline: physics steps every 1 / physics_rate s. At each step's instant, in this order: the
scheduled disturbances act, the wheel-speed loops tick (wheel_loop.rate), the encoders and the
IMU sample (their rates). A rate that does not divide physics_rate ticks at the first step at
or after each nominal time. The plant's inputs change only at wheel-loop ticks and
disturbances, so the physics runs from one of those to the next in one call, and the sensors
then measure the states it noted at their ticks. Everything random comes from numpy Generators
seeded by ``seed``: the same seed gives the same run, bit for bit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from diffbot.kinematics import RobotGeometry, wheels_from_body
from diffbot.sim.config import SimConfig
from diffbot.sim.disturbances import (Disturbance, GyroBiasStep, Push, SensorDropout, SlipPatch,
                                      WheelStall)
from diffbot.sim.plant import Plant
from diffbot.sim.sensors import Delivery, EncoderSensor, ImuSensor
from diffbot.types import BodyTwist, GroundTruth, Pose2D
from diffbot.wheel_loop import WheelSpeedLoop


@dataclass(frozen=True)
class WheelDrive:
    """What the drive is doing, for logs: per wheel the loop's target ground speed (m/s, NaN
    when driven open loop by motor commands), the motor command (driver units, forward
    positive) and the motor current (A)."""
    stamp: float
    target_left: float
    target_right: float
    command_left: float
    command_right: float
    current_left: float
    current_right: float


SENSORS = ('encoders', 'imu')


class _Ticker:
    """The physics step of each tick of a periodic process of the given rate (never, when not
    active)."""

    def __init__(self, rate: float, physics_rate: float, active: bool = True):
        self._steps_per_tick = physics_rate / rate
        self.count = 0
        self.step = 0 if active else math.inf

    def next(self) -> None:
        self.count += 1
        self.step = math.ceil(self.count * self._steps_per_tick - 1e-6)

    def ticks_before(self, stop: int) -> list[int]:
        """The steps of the ticks before step ``stop``, which are then past."""
        steps = []
        while self.step < stop:
            steps.append(self.step)
            self.next()
        return steps


class Simulator:
    """A differential-drive robot with its wheel-speed loops, sensors and disturbances.

    config: the simulator's parameters. geometry: wheels, track and encoders. seed: of every
    random draw. initial_pose: in odom. disturbances: scheduled events (diffbot.sim.disturbances).
    sensors: the sensors whose readings are simulated and delivered (of SENSORS). Leaving one
    out saves its work and changes nothing else, bit for bit: each sensor draws from its own
    random stream, and the wheel-speed loops read the encoder counter without the sensor.
    """

    def __init__(self, config: SimConfig, geometry: RobotGeometry, seed: int,
                 initial_pose: Pose2D = Pose2D(0.0, 0.0, 0.0),
                 disturbances: Sequence[Disturbance] = (), sensors: Sequence[str] = SENSORS):
        unknown = set(sensors) - set(SENSORS)
        if unknown:
            raise ValueError(f'unknown sensor {sorted(unknown)[0]!r} (known: {", ".join(SENSORS)})')
        self.config = config
        self.geometry = geometry
        self.seed = seed
        self._rate = config.physics_rate
        self._dt = 1.0 / config.physics_rate
        streams = np.random.SeedSequence(seed).spawn(2)
        self.plant = Plant(config, geometry, initial_pose)
        self.encoders = EncoderSensor(config.encoders, geometry, np.random.Generator(np.random.PCG64(streams[0])))
        self.imu = ImuSensor(config.imu, np.random.Generator(np.random.PCG64(streams[1])))
        self.loops = (WheelSpeedLoop(config.wheel_loop), WheelSpeedLoop(config.wheel_loop))
        self._targets = (0.0, 0.0)
        self._commands = (0.0, 0.0)
        self._open_loop = False
        self._loop_counts = (0, 0)
        self._loop_tick = _Ticker(config.wheel_loop.rate, self._rate)
        self._encoder_tick = _Ticker(config.encoders.rate, self._rate, 'encoders' in sensors)
        self._imu_tick = _Ticker(config.imu.rate, self._rate, 'imu' in sensors)
        self._events: list[tuple[int, int, Callable[[], None]]] = []
        self._time_patches: list[SlipPatch] = []
        self._region_patches: list[SlipPatch] = []
        self._stalled = [False, False]
        for disturbance in disturbances:
            self._schedule(disturbance)
        self._events.sort(key=lambda e: (e[0], e[1]))
        self._next_event = 0
        self._step = 0
        self._time = 0.0
        self._instant()

    @classmethod
    def from_scenario(cls, scenario, seed: int | None = None) -> 'Simulator':
        """A simulator set up as a Scenario says (its seed unless one is given)."""
        return cls(scenario.sim, scenario.geometry, scenario.seed if seed is None else seed,
                   scenario.initial_pose, scenario.disturbances)

    # Inputs -------------------------------------------------------------------------------

    def set_command(self, cmd: BodyTwist) -> None:
        """A cmd_vel: body speed cmd.v (m/s) and turn rate cmd.omega (rad/s), turned into the
        wheel-speed loops' targets with the geometric track width, as the real plant does."""
        v_right, v_left = wheels_from_body(cmd.v, cmd.omega, self.geometry.track_width)
        self.set_wheel_targets(v_left, v_right)

    def set_wheel_targets(self, v_left: float, v_right: float) -> None:
        """The wheel-speed loops' target ground speeds, m/s, forward positive."""
        if not (math.isfinite(v_left) and math.isfinite(v_right)):
            raise ValueError(f'wheel targets must be finite, got {v_left!r}, {v_right!r}')
        if self._open_loop:
            for loop in self.loops:
                loop.reset()
            self._open_loop = False
        self._targets = (float(v_left), float(v_right))

    def set_motor_commands(self, left: float, right: float) -> None:
        """Drive the motors directly (driver units, forward positive, clipped to the driver's
        full scale), bypassing the wheel-speed loops until the next wheel target or command."""
        if not (math.isfinite(left) and math.isfinite(right)):
            raise ValueError(f'motor commands must be finite, got {left!r}, {right!r}')
        full = self.config.motor.command_full_scale
        self._open_loop = True
        self._apply_commands(min(max(left, -full), full), min(max(right, -full), full))

    # Time ---------------------------------------------------------------------------------

    @property
    def time(self) -> float:
        """Simulated time, s: the t of the last advance."""
        return self._time

    def advance(self, t: float) -> list[Delivery]:
        """Advance simulated time to t (s), physics to the last step at or before t.

        Returns the readings delivered in (previous t, t], sorted by delivery time (encoder
        readings before IMU samples on a tie).
        """
        if not (t >= self._time and math.isfinite(t)):
            raise ValueError(f'advance: t must be >= the present time {self._time} s, got {t!r}')
        end = math.floor(t * self._rate + 1e-6)
        plant, dt = self.plant, self._dt
        while self._step < end:
            # The plant's inputs change only at wheel-loop ticks and events: the physics runs
            # to the next of those at once, noting what the sensors see at their ticks on the way.
            start, stop = self._step, min(self._next_input_change, end)
            encoder_steps = self._encoder_tick.ticks_before(stop)
            imu_steps = self._imu_tick.ticks_before(stop)
            steps = sorted(set(encoder_steps).union(imu_steps))
            sensed = dict(zip(steps, plant.integrate(stop - start, [s - start for s in steps])))
            for step in encoder_steps:
                self._sample_encoders(step * dt, sensed[step])
            for step in imu_steps:
                self._sample_imu(step * dt, sensed[step])
            self._step = stop
            self._instant()
        self._time = t
        encoders = self.encoders.transport.take(t)
        imu = self.imu.transport.take(t)
        if not encoders:
            return imu
        if not imu:
            return encoders
        return sorted(encoders + imu, key=lambda d: d.delivered_at)

    # Outputs ------------------------------------------------------------------------------

    @property
    def truth(self) -> GroundTruth:
        """The true state at the last physics step: pose in odom (theta continuous, not
        wrapped), body v and omega, and the ground speeds of the wheel centres (m/s)."""
        p = self.plant
        omega = p.w + p.push_theta
        half = 0.5 * self.geometry.track_width * omega
        return GroundTruth(self._step * self._dt, Pose2D(p.x, p.y, p.theta), p.v, omega,
                           p.v - half, p.v + half)

    @property
    def wheel_rotation(self) -> tuple[float, float]:
        """True accumulated rotation of the left and right wheels, rad, forward positive."""
        return self.plant.phi_left, self.plant.phi_right

    @property
    def motor_commands(self) -> tuple[float, float]:
        """Left and right motor commands now, driver units, forward positive."""
        return self._commands

    @property
    def motor_currents(self) -> tuple[float, float]:
        """Left and right motor currents now, A."""
        return self.plant.current_left, self.plant.current_right

    @property
    def drive(self) -> WheelDrive:
        """Targets, commands and currents of both wheels now."""
        nan = math.nan
        tl, tr = (nan, nan) if self._open_loop else self._targets
        return WheelDrive(self._step * self._dt, tl, tr, self._commands[0], self._commands[1],
                          self.plant.current_left, self.plant.current_right)

    # Internals ----------------------------------------------------------------------------

    def _apply_commands(self, left: float, right: float) -> None:
        self._commands = (left, right)
        k = self.plant.volts_per_command
        self.plant.set_voltages(left * k, right * k)

    def _instant(self) -> None:
        """Everything that happens at the present physics step, after the physics reached it;
        then the step at which the plant's inputs may change next."""
        step, plant = self._step, self.plant
        stamp = step * self._dt
        events = self._events
        while self._next_event < len(events) and events[self._next_event][0] <= step:
            events[self._next_event][2]()
            self._next_event += 1
        if self._loop_tick.step == step:
            counts = self.encoders.counts(plant.phi_left, plant.phi_right)
            if step > 0 and not self._open_loop:
                dt = (step - self._loop_step) * self._dt
                per_count = self.encoders.rad_per_count * self.geometry.wheel_radius / dt
                left = self.loops[0].update(self._targets[0], (counts[0] - self._loop_counts[0]) * per_count, dt)
                right = self.loops[1].update(self._targets[1], (counts[1] - self._loop_counts[1]) * per_count, dt)
                self._apply_commands(left, right)
            self._loop_counts, self._loop_step = counts, step
            self._loop_tick.next()
        if self._encoder_tick.step == step:
            self._sample_encoders(stamp, plant.sensed())
            self._encoder_tick.next()
        if self._imu_tick.step == step:
            self._sample_imu(stamp, plant.sensed())
            self._imu_tick.next()
        upcoming = self._loop_tick.step
        if self._next_event < len(events):
            upcoming = min(upcoming, events[self._next_event][0])
        self._next_input_change = upcoming

    def _sample_encoders(self, stamp: float, sensed) -> None:
        """The encoders measure at stamp (s); sensed: the plant's SENSED values then."""
        self.encoders.sample(stamp, sensed[0], sensed[1])

    def _sample_imu(self, stamp: float, sensed) -> None:
        """The IMU measures at stamp (s); sensed: the plant's SENSED values then."""
        _, _, w, accel, v, u_left, u_right, theta = sensed
        speed = 0.5 * (abs(u_left) + abs(u_right))
        self.imu.sample(stamp, w + self.plant.push_theta, accel, v, speed, theta)

    def _at(self, t: float, action: Callable[[], None]) -> None:
        step = math.ceil(t * self._rate - 1e-6)
        self._events.append((step, len(self._events), action))

    def _schedule(self, d: Disturbance) -> None:
        plant = self.plant
        if isinstance(d, Push):
            n = round(d.duration * self._rate)
            if n == 0:
                self._at(d.t, lambda: plant.kick(d.dx, d.dy, d.dtheta))
            else:
                T = n * self._dt
                self._at(d.t, lambda: self._add_push(d.dx / T, d.dy / T, d.dtheta / T))
                self._events.append((math.ceil(d.t * self._rate - 1e-6) + n, len(self._events),
                                     lambda: self._add_push(-d.dx / T, -d.dy / T, -d.dtheta / T)))
        elif isinstance(d, SlipPatch):
            active = self._region_patches if d.region is not None else self._time_patches
            self._at(d.t, lambda: (active.append(d), self._update_patches()))
            if math.isfinite(d.duration):
                self._at(d.t + d.duration, lambda: (active.remove(d), self._update_patches()))
        elif isinstance(d, GyroBiasStep):
            self._at(d.t, lambda: self.imu.add_bias(d.delta))
        elif isinstance(d, SensorDropout):
            sensor = self.encoders if d.sensor == 'encoders' else self.imu
            sensor.transport.dropout_windows.append((d.t, d.t + d.duration))
        elif isinstance(d, WheelStall):
            side = 0 if d.wheel == 'left' else 1
            self._at(d.t, lambda: self._set_stalled(side, True))
            self._at(d.t + d.duration, lambda: self._set_stalled(side, False))
        else:
            raise TypeError(f'not a disturbance: {d!r}')

    def _add_push(self, vx: float, vy: float, omega: float) -> None:
        self.plant.push_x += vx
        self.plant.push_y += vy
        self.plant.push_theta += omega

    def _set_stalled(self, side: int, stalled: bool) -> None:
        self._stalled[side] = stalled
        self.plant.set_stalled(*self._stalled)

    def _update_patches(self) -> None:
        kl = kr = 1.0
        for p in self._time_patches:
            if p.wheels in ('both', 'left'):
                kl *= p.friction_factor
            if p.wheels in ('both', 'right'):
                kr *= p.friction_factor
        self.plant.friction_factor_left, self.plant.friction_factor_right = kl, kr
        self.plant.set_region_patches([(*p.region, p.friction_factor, p.wheels in ('both', 'left'),
                                        p.wheels in ('both', 'right')) for p in self._region_patches])
