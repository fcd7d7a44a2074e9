"""The simulated robot's physics: two DC gearmotors, their wheels, tyre traction and the body.

State (SI; pose in odom, velocities in base_link, REP-103):
  I_l, I_r    motor currents, A
  u_l, u_r    wheel surface speeds r * omega_wheel, m/s (what the encoders see)
  v, w        body forward speed (m/s) and yaw rate (rad/s)
  x, y, theta pose; phi_l, phi_r accumulated wheel rotation, rad, forward positive

Each physics step (dt = 1 / physics_rate):
  1. Motor current, paper eq 1 (V = R I + k_t omega_m + L dI/dt) with omega_m = N u / r held over
     the step and solved exactly: I -> I_ss + (I - I_ss) exp(-R dt / L). The electrical time
     constant L / R (~0.3 ms) is shorter than dt, so explicit Euler would be unstable here.
  2. Drive force of each wheel at the ground, f = (eta N (k_t I - tau_c - b omega_m)) / r.
  3. Contact forces F_l, F_r from a stick-slip tyre model. The wheels touch the floor at +-a
     from the centre, a = effective_track_factor * W / 2 (tyre scrub, see TractionConfig); a
     sticking wheel rolls without slip, u = v -+ a w, and needs the force that keeps it so; if
     that exceeds friction_static * load it slips and transmits friction_kinetic * load, until
     its slip speed u - (v -+ a w) passes through zero. With M = J_wheel / r^2 the equivalent
     mass of a wheel's rotating parts (rotor reflected through the gearbox: N^2 J_rotor):
         M u'  = f - F                      (wheel)
         m v'  = F_l + F_r - D_v            (body, D_v rolling resistance)
         I w'  = a (F_r - F_l) - D_w        (D_w caster and tyre drag against turning)
  4. Euler step of the velocities, exact arc (diffbot.kinematics.arc_step) of the pose with the
     step's mean speeds, trapezoidal wheel angles.

A stalled wheel has infinite M: u stays 0, and its tyre sticks (the robot pivots about it) or
skids. The steps run about a thousand times per simulated second, so they are compiled with
numba (``_physics_steps``: plain float arithmetic, the same operations in the same order as
Python's, so the same results bit for bit); numba compiles them on first use and caches the
result beside this file. ``Plant`` holds the parameters, inputs and state between calls.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from diffbot.jit import njit

from diffbot.kinematics import RobotGeometry, arc_step
from diffbot.sim.config import SimConfig
from diffbot.types import Pose2D

GRAVITY = 9.80665   # m/s^2

#: What the sensors see of the state, in the order ``Plant.integrate`` records it.
SENSED = ('phi_left', 'phi_right', 'w', 'accel', 'v', 'u_left', 'u_right', 'theta')

_N_SENSED = len(SENSED)
_NO_STEPS = np.zeros(0, dtype=np.int64)
_NO_PATCHES = np.zeros((0, 7))


@njit
def _friction_factors(x, y, theta, kl, kr, half_track, patches):
    """Friction factors under the left and right wheels at pose (x, y, theta): kl, kr times the
    factor of each patch (rows x_min, y_min, x_max, y_max, factor, left, right) the wheel's
    contact point is in."""
    s, c = math.sin(theta), math.cos(theta)
    xl, yl = x - s * half_track, y + c * half_track
    xr, yr = x + s * half_track, y - c * half_track
    for i in range(patches.shape[0]):
        x0, y0, x1, y1, factor, left, right = patches[i]
        if left != 0.0 and x0 <= xl <= x1 and y0 <= yl <= y1:
            kl *= factor
        if right != 0.0 and x0 <= xr <= x1 and y0 <= yr <= y1:
            kr *= factor
    return kl, kr


@njit
def _physics_steps(n, parameters, inputs, patches, state, record_at):
    """n physics steps (the module docstring's 1-4) from ``state``; returns the new state and,
    for each step number in record_at (1..n, increasing), the SENSED values after it."""
    (dt, alpha, beta, back_emf, inv_R, fI, fc, fv, inv_us, inv_m, inv_I, gs, gd, a, rolling,
     yaw_drag, inv_ws, stick_force, slip_force, half_dt_r, half_track, inv_M) = parameters
    Vl, Vr, stalled_l, stalled_r, kl0, kr0, push_vx, push_vy, push_w = inputs
    Il, Ir, ul, ur, v, w, x, y, theta, phil, phir, stick_l, stick_r, dv = state
    wl = 0.0 if stalled_l else inv_M            # 1 / M of each wheel: 0 when blocked
    wr = 0.0 if stalled_r else inv_M
    push_x, push_y, push_theta = push_vx * dt, push_vy * dt, push_w * dt
    kl, kr = kl0, kr0
    A11, A22 = gs + wl, gs + wr                 # (G + diag(1/M)), step 3
    det = A11 * A22 - gd * gd
    Ll, Lr = stick_force * kl, stick_force * kr
    records = np.empty((record_at.shape[0], _N_SENSED))
    recorded = 0
    for step in range(1, n + 1):
        # 1. Currents (paper eq 1), exact for the speed held over the step; mean over the step.
        iss = (Vl - back_emf * ul) * inv_R
        il = iss + (Il - iss) * beta
        Il = iss + (Il - iss) * alpha
        iss = (Vr - back_emf * ur) * inv_R
        ir = iss + (Ir - iss) * beta
        Ir = iss + (Ir - iss) * alpha
        # 2. Drive forces at the ground; dry friction ramps to zero below the smoothing speed.
        q = ul * inv_us
        fl = fI * il - fv * ul - fc * (1.0 if q > 1.0 else -1.0 if q < -1.0 else q)
        q = ur * inv_us
        fr = fI * ir - fv * ur - fc * (1.0 if q > 1.0 else -1.0 if q < -1.0 else q)
        q = v * inv_us
        Dv = rolling * (1.0 if q > 1.0 else -1.0 if q < -1.0 else q)
        q = w * inv_ws
        Dw = yaw_drag * (1.0 if q > 1.0 else -1.0 if q < -1.0 else q)
        # Contact accelerations with no tyre force: c' = G F + g0.
        g0_v, g0_w = -Dv * inv_m, a * Dw * inv_I
        g0l, g0r = g0_v + g0_w, g0_v - g0_w
        # 3. Tyre forces: sticking wheels need (G + diag(1/M)) F = f/M - g0; slipping ones
        # transmit the kinetic friction force along their slip.
        if patches.shape[0] > 0:
            kl, kr = _friction_factors(x, y, theta, kl0, kr0, half_track, patches)
            Ll, Lr = stick_force * kl, stick_force * kr
        rl, rr = wl * fl - g0l, wr * fr - g0r
        if stick_l and stick_r:
            Fl = (A22 * rl - gd * rr) / det
            Fr = (A11 * rr - gd * rl) / det
            if Fl > Ll or Fl < -Ll or Fr > Lr or Fr < -Lr:
                if abs(Fl) * Lr >= abs(Fr) * Ll:        # left is further beyond its limit
                    stick_l = False
                    Fl = math.copysign(slip_force * kl, Fl)
                    Fr = (rr - gd * Fl) / A22
                    if Fr > Lr or Fr < -Lr:
                        stick_r = False
                        Fr = math.copysign(slip_force * kr, Fr)
                else:
                    stick_r = False
                    Fr = math.copysign(slip_force * kr, Fr)
                    Fl = (rl - gd * Fr) / A11
                    if Fl > Ll or Fl < -Ll:
                        stick_l = False
                        Fl = math.copysign(slip_force * kl, Fl)
        elif stick_l:
            Fr = math.copysign(slip_force * kr, ur - (v + a * w))
            Fl = (rl - gd * Fr) / A11
            if Fl > Ll or Fl < -Ll:
                stick_l = False
                Fl = math.copysign(slip_force * kl, Fl)
        elif stick_r:
            Fl = math.copysign(slip_force * kl, ul - (v - a * w))
            Fr = (rr - gd * Fl) / A22
            if Fr > Lr or Fr < -Lr:
                stick_r = False
                Fr = math.copysign(slip_force * kr, Fr)
        else:
            Fl = math.copysign(slip_force * kl, ul - (v - a * w))
            Fr = math.copysign(slip_force * kr, ur - (v + a * w))
        # 4. Integrate.
        dv = (Fl + Fr - Dv) * inv_m
        v_new = v + dv * dt
        w_new = w + (a * (Fr - Fl) - Dw) * inv_I * dt
        cl, cr = v_new - a * w_new, v_new + a * w_new
        if stick_l:
            ul_new = 0.0 if stalled_l else cl
        else:
            ul_new = ul + wl * (fl - Fl) * dt
            if (ul_new - cl) * Fl <= 0.0:       # slip speed passed through zero: grip again
                stick_l = True
                ul_new = 0.0 if stalled_l else cl
        if stick_r:
            ur_new = 0.0 if stalled_r else cr
        else:
            ur_new = ur + wr * (fr - Fr) * dt
            if (ur_new - cr) * Fr <= 0.0:
                stick_r = True
                ur_new = 0.0 if stalled_r else cr
        ds = 0.5 * (v + v_new) * dt
        x, y, theta = arc_step(x, y, theta, ds, 0.5 * (w + w_new) * dt + push_theta)
        x, y = x + push_x, y + push_y
        phil += (ul + ul_new) * half_dt_r
        phir += (ur + ur_new) * half_dt_r
        v, w, ul, ur = v_new, w_new, ul_new, ur_new
        if recorded < record_at.shape[0] and record_at[recorded] == step:
            sensed = (phil, phir, w, dv, v, ul, ur, theta)          # SENSED
            for i in range(_N_SENSED):
                records[recorded, i] = sensed[i]
            recorded += 1
    return (Il, Ir, ul, ur, v, w, x, y, theta, phil, phir, stick_l, stick_r, dv), records


class Plant:
    """Motors, wheels, tyres and body of a differential-drive robot, integrated at physics_rate.

    The driver voltages (``set_voltages``), stalled wheels, pushes and slip patches are inputs
    held between calls; ``integrate(n)`` runs n physics steps.
    """

    def __init__(self, config: SimConfig, geometry: RobotGeometry, pose: Pose2D):
        motor, body, traction = config.motor, config.body, config.traction
        N, r = geometry.gear_ratio, geometry.wheel_radius
        self.dt = dt = 1.0 / config.physics_rate
        self.geometry = geometry
        self.half_track = 0.5 * geometry.track_width                # geometric, m
        self.a = 0.5 * geometry.track_width * traction.effective_track_factor
        self.wheel_radius = r
        self.volts_per_command = motor.battery_voltage / motor.command_full_scale
        # Motor, in terms of wheel surface speed u (m/s) and force at the ground (N).
        tau_e = motor.inductance / motor.resistance
        self._alpha = math.exp(-dt / tau_e)                          # current decay per step
        self._beta = (1.0 - self._alpha) * tau_e / dt                # mean of that decay over a step
        self._back_emf = motor.torque_constant * N / r               # V per (m/s)
        self._inv_R = 1.0 / motor.resistance
        eta = motor.gearbox_efficiency
        self._force_per_amp = eta * N * motor.torque_constant / r    # N/A
        self._coulomb = eta * N * motor.coulomb_friction / r         # N
        self._viscous = eta * N * N * motor.viscous_friction / (r * r)   # N per (m/s)
        self.wheel_mass = (N * N * motor.rotor_inertia + body.wheel_inertia) / (r * r)   # kg
        self._inv_smoothing = 1.0 / body.smoothing_speed
        # Body and tyres.
        a = self.a
        self._inv_m = 1.0 / body.mass
        self._inv_I = 1.0 / body.yaw_inertia
        self._gs = self._inv_m + a * a * self._inv_I     # contact mobility: same-side term
        self._gd = self._inv_m - a * a * self._inv_I     # cross term
        self._rolling = body.rolling_resistance * body.mass * GRAVITY
        self._yaw_drag = body.yaw_resistance
        self._inv_w_smoothing = a / body.smoothing_speed
        load = 0.5 * body.drive_load_fraction * body.mass * GRAVITY  # N per drive wheel
        self._stick_force = traction.friction_static * load
        self._slip_force = traction.friction_kinetic * load
        self._parameters = (dt, self._alpha, self._beta, self._back_emf, self._inv_R, self._force_per_amp,
                            self._coulomb, self._viscous, self._inv_smoothing, self._inv_m, self._inv_I,
                            self._gs, self._gd, a, self._rolling, self._yaw_drag, self._inv_w_smoothing,
                            self._stick_force, self._slip_force, 0.5 * dt / r, self.half_track,
                            1.0 / self.wheel_mass)
        # Inputs.
        self.voltage_left = self.voltage_right = 0.0
        self.friction_factor_left = self.friction_factor_right = 1.0
        self.region_patches: list[tuple] = []   # (x_min, y_min, x_max, y_max, factor, left, right)
        self._patches = _NO_PATCHES             # the same as rows of floats
        self.stalled_left = self.stalled_right = False
        self.push_x = self.push_y = self.push_theta = 0.0   # m/s, m/s, rad/s in odom
        # State.
        self.current_left = self.current_right = 0.0
        self.u_left = self.u_right = 0.0
        self.v = self.w = 0.0
        self.accel = 0.0                       # v' of the last step, m/s^2
        self.x, self.y, self.theta = float(pose.x), float(pose.y), float(pose.theta)
        self.phi_left = self.phi_right = 0.0
        self.stick_left = self.stick_right = True

    @property
    def slipping(self) -> tuple[bool, bool]:
        """Whether the left and right tyres are slipping on the floor."""
        return not self.stick_left, not self.stick_right

    def set_voltages(self, left: float, right: float) -> None:
        """Driver output voltages, V, forward positive."""
        self.voltage_left, self.voltage_right = left, right

    def set_stalled(self, left: bool, right: bool) -> None:
        """Block (True) or free a wheel; a blocked wheel stops at once, its tyre may skid."""
        if left and not self.stalled_left:
            self.u_left = 0.0
            self.stick_left = abs(self.v - self.a * self.w) < 1e-9
        if right and not self.stalled_right:
            self.u_right = 0.0
            self.stick_right = abs(self.v + self.a * self.w) < 1e-9
        self.stalled_left, self.stalled_right = left, right

    def kick(self, dx: float, dy: float, dtheta: float) -> None:
        """Move the robot at once by dx, dy (m, odom) and dtheta (rad): nothing senses it."""
        self.x += dx
        self.y += dy
        self.theta += dtheta

    def set_region_patches(self, patches: Sequence[tuple]) -> None:
        """Slip patches on the floor: (x_min, y_min, x_max, y_max (m, odom), friction factor, acts
        on the left wheel, acts on the right wheel) each."""
        self.region_patches = list(patches)
        self._patches = np.array(self.region_patches, dtype=float).reshape(-1, 7)

    def sensed(self) -> tuple[float, ...]:
        """The SENSED values now."""
        return (self.phi_left, self.phi_right, self.w, self.accel, self.v, self.u_left, self.u_right,
                self.theta)

    def integrate(self, n: int, record: Sequence[int] = ()) -> list[list[float]]:
        """Run n physics steps with the present inputs; returns the SENSED values after each
        step numbered in ``record`` (1..n, increasing), one list per step."""
        inputs = (self.voltage_left, self.voltage_right, self.stalled_left, self.stalled_right,
                  self.friction_factor_left, self.friction_factor_right,
                  self.push_x, self.push_y, self.push_theta)
        state = (self.current_left, self.current_right, self.u_left, self.u_right, self.v, self.w,
                 self.x, self.y, self.theta, self.phi_left, self.phi_right, self.stick_left,
                 self.stick_right, self.accel)
        record_at = np.array(record, dtype=np.int64) if record else _NO_STEPS
        state, records = _physics_steps(n, self._parameters, inputs, self._patches, state, record_at)
        (self.current_left, self.current_right, self.u_left, self.u_right, self.v, self.w,
         self.x, self.y, self.theta, self.phi_left, self.phi_right, self.stick_left,
         self.stick_right, self.accel) = state
        return records.tolist()


def compile_all() -> None:
    """Compile (or load from numba's cache) the physics kernel."""
    Plant(SimConfig(), RobotGeometry(), Pose2D(0.0, 0.0, 0.0)).integrate(2, [1])
