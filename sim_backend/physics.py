"""Physics of the emulated MX-28T: DC motor behind a 193:1 gearbox, gear friction, a pendulum or inertia load,
a first-order winding temperature, and the encoder / velocity quantization of the control table.

Model (joint side, SI units; theta is the servo's own angle before the driver's Homing Offset):

    J * domega/dt = tau_m - tau_f(omega) - tau_load(theta, omega)
    J             = rotor_inertia * gear_ratio**2 + J_load
    tau_m         = k_t * i,   i = (d * V - k_e * omega) / R          (bridge driven at duty d in [-1, 1])
                    i = 0                                             (bridge open: torque off)

Electrical dynamics are neglected: for a small coreless motor L/R is a few tens of microseconds, far below
the 0.1 ms integration step and the 1 ms control period, so the current follows the voltage algebraically.
k_t, k_e and R are the joint-side values derived from the datasheet (facts/dynamixel-mx28.md): stall torque
k_t V / R = 2.5 N m and no-load speed V / k_e = 55 rpm at 12 V.

Duty semantics (what the H-bridge does):
- duty d (a float): the bridge applies the average voltage d * V. d = 0 therefore shorts the winding through
  the low-side switches and brakes through back-EMF (i = -k_e omega / R): this is what an MX-28 in PWM mode
  does with Goal PWM = 0.
- duty None: the bridge is open (Torque Enable = 0, or a hardware-error shutdown): no current at all. The
  freewheel diodes would conduct only if the back-EMF exceeded the supply (|omega| > V / k_e, about 5.8
  rad/s at 12 V); this is not modelled.

Friction (gearbox and bearings, referred to the joint): a budget, the family BAM measured on real Dynamixel
servos (Coulomb-viscous, Stribeck, load-dependent, directional, quadratic: M1-M6, `sim_backend.friction`),
applied with exact sticking: a joint at rest stays exactly at rest while the net torque is within the
budget (`sim_backend.stepper`; no tanh creep), plus viscous friction K_v omega. Named parameter sets from
the published fits are in `sim_backend.presets`.

Backlash (0.33 deg on the datasheet; the single joint's default through the servo model's row in
`sim_backend.firmware_models`, FrictionParams itself being rigid): the MX-28's absolute encoder (AS5045)
reads the output shaft, so with backlash the model splits into two inertias. The gear side (reflected rotor
J_m, driven by the motor, with the gear friction) and the load side (J_load, gravity and damping; its angle
is theta, what Present Position reports) interact through a contact torque that is zero inside the play
|gear - theta| < backlash / 2 and a stiff, damped spring beyond it (gear_stiffness, gear_damping), pushing
only. The current then follows the gear-side speed, and the friction acts on the gear side. A bare inertia
with no load-side damping coasts freely inside the play, so it may run slightly ahead of the gear at steady
speed.

Loads:
- `PendulumLoad`, the paper's rig (Sec. IV.B): point mass m at length l, J_load = m l**2, gravity torque
  m g l sin(theta - mount_angle) (mount_angle = servo angle at which the pendulum hangs straight down), and
  the paper's damping constant k [kg/s] taken as a viscous drag force k * (l * omega) at the bob, i.e. a
  joint torque k l**2 omega. The controller's model uses the same convention.
- `InertiaLoad`: a bare inertia (a disc on the horn, or nothing: inertia = 0 leaves the rotor alone).

Integration: fixed steps of at most 0.1 ms (`sim_backend.stepper`: classical RK4 between stops, a step
split at a predicted stop) on a time grid anchored at construction, `set_state` or `set_supply_voltage`. The
duty is a zero-order hold per grid step. A duty callable (a firmware loop) is asked once per grid step, on
the grid; a held duty or a change of source acts from the instant it is given: if the last call ended
between grid points and the next brings another duty, that grid step is split at the instant, so a Goal PWM
written at any time acts from that time. `advance_to(t)` integrates whole grid steps and, if t falls between
grid points, reports the state at t through a partial step from the last grid point without committing it
(unless the duty then changes), so with an unchanged duty the trajectory does not depend on how the time
axis is cut into calls: the emulator integrates lazily to the clock's now() whenever a packet arrives, and
lock-step (virtual) and real-time emulation are one code path.

Temperature: one lumped first-order node driven by the copper loss I^2 R,
tau_th dT/dt = (T_amb - T) + R_th I^2 R, integrated exactly per step (exponential decay) with the step's
current held. The winding resistance is taken as temperature independent.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sim_backend.plant import FrictionParams, InertiaLoad, MotorParams, PendulumLoad, PhysicsParams
from sim_backend.stepper import Coefficients, backlash_stepper, contact_torque, rigid_stepper

__all__ = [
    "RAD_PER_TICK",
    "RAD_S_PER_VELOCITY_UNIT",
    "RPM_PER_VELOCITY_UNIT",
    "TICKS_PER_REV",
    "DutySource",
    "FrictionParams",
    "InertiaLoad",
    "MotorParams",
    "PendulumLoad",
    "PhysicsParams",
    "PhysicsState",
    "ServoPhysics",
    "clip_duty",
    "equations_of_motion",
    "new_state",
    "position_ticks",
    "velocity_units",
]

TICKS_PER_REV = 4096
RAD_PER_TICK = 2.0 * math.pi / TICKS_PER_REV
RPM_PER_VELOCITY_UNIT = 0.229
# 0.229 rpm exactly, as the e-manual's Present Velocity unit (= 0.02398082 rad/s).
RAD_S_PER_VELOCITY_UNIT = RPM_PER_VELOCITY_UNIT * 2.0 * math.pi / 60.0

# Requests closer than this fraction of a step to a grid point are taken as on the grid, so that
# t = 1e-3 after ten 1e-4 steps does not leave a 1e-19 s partial step behind.
_GRID_SNAP = 1e-9

DutySource = Callable[["PhysicsState"], float | None] | float | None


def clip_duty(d: float | None) -> float | None:
    """A duty as the bridge applies it: a float clipped to [-1, 1], or None (open); NaN is refused."""
    if d is None:
        return None
    d = float(d)
    if not -1.0 <= d <= 1.0:
        if math.isnan(d):
            raise ValueError("duty is NaN")
        d = 1.0 if d > 0.0 else -1.0
    return d


def position_ticks(theta: float) -> int:
    """Present Position for a joint angle: the nearest point of the 4096 ticks/rev grid, halves away from
    zero, signed and unbounded (multi-turn; wrapping to the operating mode's range is the control table's
    job). e-manual MX-28(2.0) "Present Position (132)": 1 tick = 360/4096 deg = 0.088 deg."""
    x = theta / RAD_PER_TICK
    return math.floor(x + 0.5) if x >= 0.0 else -math.floor(-x + 0.5)


def velocity_units(omega: float) -> int:
    """Present Velocity for a joint speed, in 0.229 rpm units (e-manual MX-28(2.0) "Present Velocity
    (128)"), truncated toward zero as the firmware's integer conversion does: |reported| <= |true|, and any
    speed below one unit (0.024 rad/s) reads 0, in both directions."""
    return int(omega / RAD_S_PER_VELOCITY_UNIT)


@dataclass(frozen=True, slots=True)
class PhysicsState:
    """The plant at time t. theta [rad] is the servo's own angle (before Homing Offset and Drive Mode),
    omega [rad/s] the output shaft's (what the encoder on it reads: Present Position and Velocity);
    current [A] and torque_motor = k_t * current [N m at the joint, before friction] follow the duty in force
    at t (0 with the bridge open); voltage is the supply [V]; temperature the winding [deg C]; motor_speed
    [rad/s] the gear side's speed referred to the joint, the speed the winding turns at and so the one its
    back-EMF k_e * motor_speed follows: omega itself for a rigid gear train, the gear speed with backlash
    (inside the play the gear moves while the load may stand still)."""

    t: float
    theta: float
    omega: float
    current: float
    torque_motor: float
    voltage: float
    temperature: float
    motor_speed: float


_SET_T, _SET_THETA, _SET_OMEGA, _SET_I, _SET_TAU, _SET_V, _SET_TEMP, _SET_WM = (
    PhysicsState.__dict__[name].__set__ for name in PhysicsState.__slots__
)


def new_state(
    t: float, th: float, om: float, i: float, tau: float, v: float, temp: float, wm: float | None = None
) -> PhysicsState:
    """PhysicsState(...) at half the cost: the frozen __init__ pays object.__setattr__ per field, and a duty
    callback needs one state per 0.1 ms step. Writes the slots directly; the result is identical. wm, the
    motor (gear-side) speed, defaults to om: a rigid gear train."""
    obj = object.__new__(PhysicsState)
    _SET_T(obj, t)
    _SET_THETA(obj, th)
    _SET_OMEGA(obj, om)
    _SET_I(obj, i)
    _SET_TAU(obj, tau)
    _SET_V(obj, v)
    _SET_TEMP(obj, temp)
    _SET_WM(obj, om if wm is None else wm)
    return obj


def _friction(c: Coefficients, omega: float) -> float:
    """The smoothed Coulomb-Stribeck friction of `equations_of_motion` (no viscous term: that is in c.b)."""
    level = c.fc + c.fs_extra * math.exp(-((omega * c.inv_vs) ** 2)) if c.fs_extra else c.fc
    return level * math.tanh(omega * c.inv_eps)


def equations_of_motion(params: PhysicsParams) -> Callable[[float, np.ndarray, float | None], np.ndarray]:
    """f(t, x, volts) -> dx/dt for x = (theta, omega): the plant's Coulomb-viscous model (coulomb, stiction
    with a Gaussian Stribeck curve, viscous) with the sign of the Coulomb friction smoothed by
    tanh(omega / smoothing_velocity), a smooth right-hand side for `scipy.integrate.solve_ivp` (the model
    identify fits). With backlash, x = (theta, omega, gear angle, gear speed) (the two-inertia model of the
    module docstring). volts is the applied winding voltage d * V, or None for an open bridge.

    Not the integrator's friction: `ServoPhysics` sticks exactly (`sim_backend.stepper`) and takes the whole
    BAM budget (`sim_backend.friction`); this function ignores the load-dependent and quadratic terms."""
    c = Coefficients(params)
    if params.friction.backlash > 0.0:

        def f_backlash(t: float, x: np.ndarray, volts: float | None) -> np.ndarray:
            th, om, tg, wg = (float(v) for v in x)
            tau_m = 0.0 if volts is None else c.kt * (volts - c.ke * wg) * c.inv_r
            tc = contact_torque(c, tg - th, wg - om)
            a_load = (tc - c.bl * om - c.mgl * math.sin(th - c.mount)) * c.inv_jl
            a_gear = (tau_m - _friction(c, wg) - c.visc * wg - tc) * c.inv_jm
            return np.array([om, a_load, wg, a_gear])

        return f_backlash

    def f(t: float, x: np.ndarray, volts: float | None) -> np.ndarray:
        theta, omega = float(x[0]), float(x[1])
        tau_m = 0.0 if volts is None else c.kt * (volts - c.ke * omega) * c.inv_r
        tau = tau_m - _friction(c, omega) - c.b * omega - c.mgl * math.sin(theta - c.mount)
        return np.array([omega, tau * c.inv_j])

    return f


class ServoPhysics:
    """The plant of one emulated servo, integrated lazily on a fixed grid (see the module docstring).

    The integrated vector is x = (theta, omega, temperature) for the rigid gear train, and
    (theta, omega, temperature, gear_angle, gear_speed) when the gear train has backlash."""

    def __init__(self, params: PhysicsParams, t0: float = 0.0, theta0: float = 0.0, omega0: float = 0.0):
        self._p = params
        self._c = Coefficients(params)
        self._h = params.step
        self._decay = math.exp(-params.step / params.thermal_time_constant)
        self._voltage = params.motor.supply_voltage
        self._backlash = params.friction.backlash > 0.0
        self._run = self._run_backlash if self._backlash else self._run_rigid
        self._step = backlash_stepper(self._c) if self._backlash else rigid_stepper(self._c)
        self._duty_step: float | None = None  # the held duty of the current grid step
        self._duty_known = False  # whether _duty_step was already asked for this step
        self._duty_prev: float | None = None  # the duty of the previous step, for the state given to duty()
        self._anchor(float(t0), self._initial(float(theta0), float(omega0), params.ambient_temperature))

    # -- public API -------------------------------------------------------------------------------------

    @property
    def params(self) -> PhysicsParams:
        return self._p

    @property
    def state(self) -> PhysicsState:
        """The state at the last time advanced to (or set)."""
        return self._last

    @property
    def gear_angle(self) -> float:
        """The gear train's output-side angle [rad] at the last time: theta itself unless there is backlash,
        then theta plus the play taken up (within +-backlash/2 when not loaded)."""
        return self._x_last[3] if self._backlash else self._x_last[0]

    def advance_to(self, t: float, duty: DutySource) -> PhysicsState:
        """Integrate from the last time to t and return the state at t; t <= last time is a no-op.

        duty is a callable given the state at the start of each grid step (asked once per step, held for
        the step, clipped to [-1, 1]; None = bridge open), or a constant float, or None (torque off) for
        the whole interval. A constant skips building a PhysicsState per step, the cheap path for PWM mode.

        The duty acts from the last time advanced to: if that fell between grid points and the duty is not
        the one already held over that grid step (another value, or another source), the step is split
        there, so a Goal PWM written at any instant acts from that instant (module docstring).
        """
        if t <= self._last.t:
            return self._last
        if self._last.t > self._t_c and not self._same_source(duty):
            self._commit_partial()
        h = self._h
        n_target = math.floor((t - self._t_anchor) / h + _GRID_SNAP)
        run = self._run
        if self._k < n_target and self._t_c > self._t_anchor + self._k * h:
            # The rest of a split grid step, with the duty that acts from the split on.
            d = self._step_duty(duty)
            dt = self._t_anchor + (self._k + 1) * h - self._t_c
            self._x = run(self._x, 1, dt, math.exp(-dt / self._p.thermal_time_constant), d)
            self._k += 1
            self._t_c = self._t_anchor + self._k * h
            self._duty_prev, self._duty_known = d, False
        if self._k < n_target:
            x = self._x
            d = self._step_duty(duty)
            if callable(duty):
                # The source sees the state at every grid point: one step at a time.
                k = self._k
                while True:
                    x = run(x, 1, h, self._decay, d)
                    k += 1
                    self._duty_prev = d
                    if k >= n_target:
                        break
                    self._k, self._x, self._duty_known = k, x, False
                    self._t_c = self._t_anchor + k * h
                    d = self._step_duty(duty)
            else:
                # A held duty: all whole steps in one tight loop.
                x = run(x, n_target - self._k, h, self._decay, d)
                self._duty_prev = d
            self._k, self._x, self._duty_known = n_target, x, False
            self._t_c = self._t_anchor + n_target * h
        dt = t - self._t_c
        if dt > _GRID_SNAP * h:
            d = self._step_duty(duty)
            x = run(self._x, 1, dt, math.exp(-dt / self._p.thermal_time_constant), d)
        else:
            x = self._x
            d = self._duty_step if self._duty_known else self._duty_prev
        self._x_last = x
        self._last = self._make_state(t, x, d)
        return self._last

    def set_state(self, theta: float, omega: float) -> None:
        """Put the joint at (theta, omega) at the current time (a test's initial condition, or a hand moving
        the pendulum), with any backlash play centred. Restarts the step grid there; temperature and supply
        are kept."""
        self._anchor(self._last.t, self._initial(float(theta), float(omega), self._last.temperature))

    def set_supply_voltage(self, v: float) -> None:
        """Change the supply from the current time on (a brown-out, a sagging battery)."""
        if not (math.isfinite(v) and v >= 0.0):
            raise ValueError(f"supply voltage {v!r}: use a finite value >= 0")
        self._voltage = float(v)
        self._anchor(self._last.t, self._x_last)

    # -- internals --------------------------------------------------------------------------------------

    def _initial(self, theta: float, omega: float, temp: float) -> tuple[float, ...]:
        return (theta, omega, temp, theta, omega) if self._backlash else (theta, omega, temp)

    def _anchor(self, t: float, x: tuple[float, ...]) -> None:
        self._t_anchor = t
        self._k = 0
        self._t_c = t  # the time of the committed state _x: grid point k, or a split inside step k
        self._x = x
        self._x_last = x
        self._duty_known = False
        self._source: DutySource = None  # what _duty_step came from
        self._last = self._make_state(t, x, self._duty_prev)

    def _same_source(self, duty: DutySource) -> bool:
        """Whether `duty` is what the current grid step already holds: the same callable, or the same
        value (as clipped)."""
        if not self._duty_known:
            return True
        if callable(duty) or callable(self._source):
            return duty == self._source
        return clip_duty(duty) == self._duty_step

    def _commit_partial(self) -> None:
        """Make the state last reported (inside grid step k) the start of the rest of that step."""
        self._x, self._t_c = self._x_last, self._last.t
        self._duty_prev, self._duty_known = self._duty_step, False

    def _step_duty(self, duty: DutySource) -> float | None:
        """The duty held over the current grid step: asked for once, then reused by partial steps."""
        if self._duty_known:
            return self._duty_step
        if callable(duty):
            d = clip_duty(duty(self._make_state(self._t_c, self._x, self._duty_prev)))
        else:
            d = clip_duty(duty)
        self._duty_step, self._source = d, duty
        self._duty_known = True
        return d

    def _make_state(self, t: float, x: tuple[float, ...], d: float | None) -> PhysicsState:
        c = self._c
        motor_speed = x[4] if self._backlash else x[1]
        i = 0.0 if d is None else (d * self._voltage - c.ke * motor_speed) * c.inv_r
        return new_state(t, x[0], x[1], i, c.kt * i, self._voltage, x[2], motor_speed)

    def _run_rigid(
        self, x: tuple[float, ...], n: int, h: float, decay: float, d: float | None
    ) -> tuple[float, ...]:
        """n steps of (theta, omega) with the duty held (`sim_backend.stepper`), each with the exact thermal
        update at the step's starting current."""
        th, om, temp = x
        c = self._c
        v = self._voltage
        step = self._step
        u, kb = (0.0, 0.0) if d is None else (c.kt * d * v * c.inv_r, c.kb)
        dv = None if d is None else d * v
        ke, inv_r, r = c.ke, c.inv_r, c.r
        t_amb, r_th = self._p.ambient_temperature, self._p.thermal_resistance
        for _ in range(n):
            if dv is None:
                t_ss = t_amb
            else:
                i = (dv - ke * om) * inv_r
                t_ss = t_amb + r_th * i * i * r
            th, om = step(th, om, h, u, kb)
            temp = t_ss + (temp - t_ss) * decay
        return th, om, temp

    def _run_backlash(
        self, x: tuple[float, ...], n: int, h: float, decay: float, d: float | None
    ) -> tuple[float, ...]:
        """n steps of the two-inertia model (load side theta, omega; gear side angle, speed)."""
        c = self._c
        v = self._voltage
        step = self._step
        u, kb = (0.0, 0.0) if d is None else (c.kt * d * v * c.inv_r, c.kb)
        dv = None if d is None else d * v
        ke, inv_r, r = c.ke, c.inv_r, c.r
        t_amb, r_th = self._p.ambient_temperature, self._p.thermal_resistance
        th, om, temp, tg, wg = x
        for _ in range(n):
            if dv is None:
                t_ss = t_amb
            else:
                i = (dv - ke * wg) * inv_r
                t_ss = t_amb + r_th * i * i * r
            th, om, tg, wg = step(th, om, tg, wg, h, u, kb)
            temp = t_ss + (temp - t_ss) * decay
        return th, om, temp, tg, wg
