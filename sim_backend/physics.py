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

Friction (gearbox and bearings, referred to the joint), a smooth Stribeck curve:

    tau_f(omega) = (F_c + (F_s - F_c) * exp(-(omega / v_s)**2)) * tanh(omega / v_eps) + b_v * omega

F_c Coulomb, F_s stiction (only when F_s > F_c), v_s the Stribeck velocity, v_eps the smoothing velocity.
The tanh replaces the sign function so RK4 at 0.1 ms sees a Lipschitz right-hand side (no chatter); its cost
is a slow creep instead of true sticking when a load torque below F_s is held: the creep speed is at most
v_eps * atanh(tau_load / F_s), i.e. below v_eps (5e-3 rad/s by default, a fifth of one Present Velocity
LSB). `PhysicsParams` checks that step * (largest friction/back-EMF slope) / J stays well inside RK4's
stability region.

Backlash (0.33 deg on the datasheet; off by default): the MX-28's absolute encoder (AS5045) reads the
output shaft, so with backlash the model splits into two inertias. The gear side (reflected rotor J_m,
driven by the motor, with the gear friction) and the load side (J_load, gravity and damping; its angle is
theta, what Present Position reports) interact through a contact torque that is zero inside the play
|gear - theta| < backlash / 2 and a stiff, damped spring beyond it (gear_stiffness, gear_damping), pushing
only. The current then follows the gear-side speed. A bare inertia with no load-side damping coasts freely
inside the play, so it may run slightly ahead of the gear at steady speed.

Loads:
- `PendulumLoad`, the paper's rig (Sec. IV.B): point mass m at length l, J_load = m l**2, gravity torque
  m g l sin(theta - mount_angle) (mount_angle = servo angle at which the pendulum hangs straight down), and
  the paper's damping constant k [kg/s] taken as a viscous drag force k * (l * omega) at the bob, i.e. a
  joint torque k l**2 omega. The controller's model uses the same convention.
- `InertiaLoad`: a bare inertia (a disc on the horn, or nothing: inertia = 0 leaves the rotor alone).

Integration: fixed-step classical RK4 on (theta, omega) (plus the gear side with backlash) with a step of at
most 0.1 ms on a time grid anchored at construction, `set_state` or `set_supply_voltage`. The duty is a
zero-order hold per grid step, asked for once per step: a Goal PWM written mid-step acts from the next grid
point, at most 0.1 ms late, like a firmware that updates its PWM on its own tick. `advance_to(t)` integrates
whole grid steps and, if t falls between grid points, reports the state at t through a partial step from the
last grid point without committing it, so the trajectory does not depend on how the time axis is cut into
calls: the emulator integrates lazily to the clock's now() whenever a packet arrives, and lock-step
(virtual) and real-time emulation are one code path.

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
    "equations_of_motion",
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


def _clip_duty(d: float | None) -> float | None:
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
    omega [rad/s]; current [A] and torque_motor = k_t * current [N m at the joint, before friction] follow
    the duty in force at t (0 with the bridge open); voltage is the supply [V]; temperature the winding
    [deg C]."""

    t: float
    theta: float
    omega: float
    current: float
    torque_motor: float
    voltage: float
    temperature: float


_SET_T, _SET_THETA, _SET_OMEGA, _SET_I, _SET_TAU, _SET_V, _SET_TEMP = (
    PhysicsState.__dict__[name].__set__ for name in PhysicsState.__slots__
)


def _new_state(t: float, th: float, om: float, i: float, tau: float, v: float, temp: float) -> PhysicsState:
    """PhysicsState(...) at half the cost: the frozen __init__ pays object.__setattr__ per field, and a duty
    callback needs one state per 0.1 ms step. Writes the slots directly; the result is identical."""
    obj = object.__new__(PhysicsState)
    _SET_T(obj, t)
    _SET_THETA(obj, th)
    _SET_OMEGA(obj, om)
    _SET_I(obj, i)
    _SET_TAU(obj, tau)
    _SET_V(obj, v)
    _SET_TEMP(obj, temp)
    return obj


class _Coefficients:
    """Plain floats for the hot loop, derived once from PhysicsParams."""

    def __init__(self, p: PhysicsParams) -> None:
        m, f, load = p.motor, p.friction, p.load
        self.inv_j = 1.0 / p.total_inertia
        self.kt = m.k_t
        self.ke = m.k_e
        self.inv_r = 1.0 / m.resistance
        self.r = m.resistance
        self.kb = m.back_emf_damping
        self.fc = f.coulomb
        self.fs_extra = f.stiction - f.coulomb if f.stiction > f.coulomb else 0.0
        self.inv_eps = 1.0 / f.smoothing_velocity
        self.inv_vs = 1.0 / f.stribeck_velocity
        pendulum = isinstance(load, PendulumLoad)
        self.visc = f.viscous
        self.bl = load.joint_damping if pendulum else 0.0
        self.b = self.visc + self.bl
        self.mgl = load.gravity_torque_max if pendulum else 0.0
        self.mount = load.mount_angle if pendulum else 0.0
        # The two-inertia split, used only with backlash: gear side = reflected rotor, load side = load.
        self.inv_jm = 1.0 / m.reflected_inertia if m.reflected_inertia > 0.0 else math.inf
        self.inv_jl = 1.0 / load.inertia if load.inertia > 0.0 else math.inf
        self.hb = 0.5 * f.backlash
        self.kg = f.gear_stiffness
        self.cg = f.gear_damping


def _friction(c: _Coefficients, omega: float) -> float:
    """tau_f(omega) without the viscous term (that one is folded into c.b)."""
    level = c.fc + c.fs_extra * math.exp(-((omega * c.inv_vs) ** 2)) if c.fs_extra else c.fc
    return level * math.tanh(omega * c.inv_eps)


def _contact_torque(c: _Coefficients, delta: float, rel_speed: float) -> float:
    """Torque the gear train passes to the load across the backlash gap delta = gear - load angle: zero in
    the gap, a stiff damped spring in contact that only pushes (contacts do not pull)."""
    if delta > c.hb:
        return max(c.kg * (delta - c.hb) + c.cg * rel_speed, 0.0)
    if delta < -c.hb:
        return min(c.kg * (delta + c.hb) + c.cg * rel_speed, 0.0)
    return 0.0


def _backlash_rhs(c: _Coefficients, u: float, bm: float) -> Callable[[float, float, float, float], tuple]:
    """(theta, omega, gear angle, gear speed) -> (load acceleration, gear acceleration) at a held drive
    torque u and gear-side damping bm (back-EMF + viscous)."""
    fc, fs, inv_eps, inv_vs = c.fc, c.fs_extra, c.inv_eps, c.inv_vs
    bl, mgl, mount, inv_jl, inv_jm = c.bl, c.mgl, c.mount, c.inv_jl, c.inv_jm
    tanh, sin, exp = math.tanh, math.sin, math.exp

    def f(th: float, om: float, tg: float, wg: float) -> tuple[float, float]:
        tc = _contact_torque(c, tg - th, wg - om)
        level = fc + fs * exp(-((wg * inv_vs) ** 2)) if fs else fc
        a_load = (tc - bl * om - mgl * sin(th - mount)) * inv_jl
        a_gear = (u - bm * wg - level * tanh(wg * inv_eps) - tc) * inv_jm
        return a_load, a_gear

    return f


def equations_of_motion(params: PhysicsParams) -> Callable[[float, np.ndarray, float | None], np.ndarray]:
    """f(t, x, volts) -> dx/dt for x = (theta, omega), for `scipy.integrate.solve_ivp` references; with
    backlash, x = (theta, omega, gear angle, gear speed) (the two-inertia model of the module docstring).

    volts is the applied winding voltage d * V, or None for an open bridge (no current). Written
    independently of the RK4 loops in `ServoPhysics` (same model, separate code), so comparing the two
    tests the integrator and its bookkeeping."""
    c = _Coefficients(params)
    if params.friction.backlash > 0.0:

        def f_backlash(t: float, x: np.ndarray, volts: float | None) -> np.ndarray:
            th, om, tg, wg = (float(v) for v in x)
            tau_m = 0.0 if volts is None else c.kt * (volts - c.ke * wg) * c.inv_r
            tc = _contact_torque(c, tg - th, wg - om)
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
        self._c = _Coefficients(params)
        self._h = params.step
        self._decay = math.exp(-params.step / params.thermal_time_constant)
        self._voltage = params.motor.supply_voltage
        self._backlash = params.friction.backlash > 0.0
        self._run = self._run_backlash if self._backlash else self._run_rigid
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
        return _clip_duty(duty) == self._duty_step

    def _commit_partial(self) -> None:
        """Make the state last reported (inside grid step k) the start of the rest of that step."""
        self._x, self._t_c = self._x_last, self._last.t
        self._duty_prev, self._duty_known = self._duty_step, False

    def _step_duty(self, duty: DutySource) -> float | None:
        """The duty held over the current grid step: asked for once, then reused by partial steps."""
        if self._duty_known:
            return self._duty_step
        if callable(duty):
            d = _clip_duty(duty(self._make_state(self._t_c, self._x, self._duty_prev)))
        else:
            d = _clip_duty(duty)
        self._duty_step, self._source = d, duty
        self._duty_known = True
        return d

    def _make_state(self, t: float, x: tuple[float, ...], d: float | None) -> PhysicsState:
        c = self._c
        motor_speed = x[4] if self._backlash else x[1]
        i = 0.0 if d is None else (d * self._voltage - c.ke * motor_speed) * c.inv_r
        return _new_state(t, x[0], x[1], i, c.kt * i, self._voltage, x[2])

    def _run_rigid(
        self, x: tuple[float, ...], n: int, h: float, decay: float, d: float | None
    ) -> tuple[float, ...]:
        """n classical RK4 steps of (theta, omega) with the duty held, each with the exact thermal update."""
        th, om, temp = x
        c = self._c
        v = self._voltage
        if d is None:
            u, kb, dv = 0.0, 0.0, None
        else:
            u, kb, dv = c.kt * d * v * c.inv_r, c.kb, d * v
        b = kb + c.b
        ke, inv_r, r = c.ke, c.inv_r, c.r
        fc, fs, inv_eps, inv_vs = c.fc, c.fs_extra, c.inv_eps, c.inv_vs
        mgl, mount, inv_j = c.mgl, c.mount, c.inv_j
        t_amb, r_th = self._p.ambient_temperature, self._p.thermal_resistance
        tanh, sin, exp = math.tanh, math.sin, math.exp
        hh = 0.5 * h
        h6 = h / 6.0
        for _ in range(n):
            if dv is None:
                t_ss = t_amb
            else:
                i = (dv - ke * om) * inv_r
                t_ss = t_amb + r_th * i * i * r
            # Four inlined evaluations of domega/dt = (u - b om - tau_c(om) - mgl sin(th - mount)) / J: a
            # local function call per stage would cost a third of the step. Inlined, the pendulum costs
            # about 9 us per emulated ms (benchmarks/bench_physics.py), which keeps a 1 kHz virtual-time run
            # and the pty server's catch-up integration cheap; this is why this loop is long.
            if fs:
                a1 = (
                    u
                    - b * om
                    - (fc + fs * exp(-((om * inv_vs) ** 2))) * tanh(om * inv_eps)
                    - mgl * sin(th - mount)
                ) * inv_j
                om2 = om + hh * a1
                th2 = th + hh * om
                a2 = (
                    u
                    - b * om2
                    - (fc + fs * exp(-((om2 * inv_vs) ** 2))) * tanh(om2 * inv_eps)
                    - mgl * sin(th2 - mount)
                ) * inv_j
                om3 = om + hh * a2
                th3 = th + hh * om2
                a3 = (
                    u
                    - b * om3
                    - (fc + fs * exp(-((om3 * inv_vs) ** 2))) * tanh(om3 * inv_eps)
                    - mgl * sin(th3 - mount)
                ) * inv_j
                om4 = om + h * a3
                th4 = th + h * om3
                a4 = (
                    u
                    - b * om4
                    - (fc + fs * exp(-((om4 * inv_vs) ** 2))) * tanh(om4 * inv_eps)
                    - mgl * sin(th4 - mount)
                ) * inv_j
            else:
                a1 = (u - b * om - fc * tanh(om * inv_eps) - mgl * sin(th - mount)) * inv_j
                om2 = om + hh * a1
                th2 = th + hh * om
                a2 = (u - b * om2 - fc * tanh(om2 * inv_eps) - mgl * sin(th2 - mount)) * inv_j
                om3 = om + hh * a2
                th3 = th + hh * om2
                a3 = (u - b * om3 - fc * tanh(om3 * inv_eps) - mgl * sin(th3 - mount)) * inv_j
                om4 = om + h * a3
                th4 = th + h * om3
                a4 = (u - b * om4 - fc * tanh(om4 * inv_eps) - mgl * sin(th4 - mount)) * inv_j
            th = th + h6 * (om + 2.0 * om2 + 2.0 * om3 + om4)
            om = om + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            temp = t_ss + (temp - t_ss) * decay
        return th, om, temp

    def _run_backlash(
        self, x: tuple[float, ...], n: int, h: float, decay: float, d: float | None
    ) -> tuple[float, ...]:
        """n RK4 steps of the two-inertia model (load side theta, omega; gear side angle, speed)."""
        c = self._c
        v = self._voltage
        if d is None:
            u, kb, dv = 0.0, 0.0, None
        else:
            u, kb, dv = c.kt * d * v * c.inv_r, c.kb, d * v
        bm = kb + c.visc
        ke, inv_r, r = c.ke, c.inv_r, c.r
        t_amb, r_th = self._p.ambient_temperature, self._p.thermal_resistance
        f = _backlash_rhs(c, u, bm)
        th, om, temp, tg, wg = x
        hh = 0.5 * h
        h6 = h / 6.0
        for _ in range(n):
            if dv is None:
                t_ss = t_amb
            else:
                i = (dv - ke * wg) * inv_r
                t_ss = t_amb + r_th * i * i * r
            a1, g1 = f(th, om, tg, wg)
            a2, g2 = f(th + hh * om, om + hh * a1, tg + hh * wg, wg + hh * g1)
            om2, wg2 = om + hh * a1, wg + hh * g1
            a3, g3 = f(th + hh * om2, om + hh * a2, tg + hh * wg2, wg + hh * g2)
            om3, wg3 = om + hh * a2, wg + hh * g2
            a4, g4 = f(th + h * om3, om + h * a3, tg + h * wg3, wg + h * g3)
            om4, wg4 = om + h * a3, wg + h * g3
            th = th + h6 * (om + 2.0 * om2 + 2.0 * om3 + om4)
            tg = tg + h6 * (wg + 2.0 * wg2 + 2.0 * wg3 + wg4)
            om = om + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            wg = wg + h6 * (g1 + 2.0 * g2 + 2.0 * g3 + g4)
            temp = t_ss + (temp - t_ss) * decay
        return th, om, temp, tg, wg
