"""One coupled plant behind several emulated servos: a planar two-link arm hanging in gravity, each joint
driven by its own MX-28 (DC motor behind 193:1, gear friction, thermal node; sim_backend.physics).

Rigid-body part, the closed form of the planar elbow manipulator (Spong, Hutchinson and Vidyasagar, "Robot
Modeling and Control", 2006, Sec. 7.4.2, eqs. (7.85)-(7.87)), with the angles measured from the downward
vertical (Spong measures q1 from the horizontal: his cos q1 is our sin q1) and q2 relative to link 1:

    b11 = m1 lc1^2 + m2 (l1^2 + lc2^2 + 2 l1 lc2 cos q2) + I1 + I2
    b12 = b21 = m2 (lc2^2 + l1 lc2 cos q2) + I2,        b22 = m2 lc2^2 + I2
    h   = -m2 l1 lc2 sin q2
    C(q, q') q' = [h (2 q1' q2' + q2'^2),  -h q1'^2]
    g(q) = [(m1 lc1 + m2 l1) g sin q1 + m2 lc2 g sin(q1 + q2),  m2 lc2 g sin(q1 + q2)]

m_k, lc_k and I_k are link k's mass, the distance of its centre of mass from its joint, and its inertia about
that centre (about the joint axis); l1 is the shoulder-elbow distance.

Motors (as ServoPhysics does for one joint, per joint k): the reflected rotor inertia J_m = rotor_inertia *
gear_ratio^2 adds to b_kk (the rotors' gyroscopic coupling to the links, of order J_rotor N, not N^2, is
neglected, Spong Sec. 7.5); the motor torque k_t (d_k V_k - k_e q_k') / R with the bridge driven at duty d_k
(0 when open); the gear friction tau_f(q_k') of sim_backend.physics. Together

    (B(q) + diag(J_m)) q'' = tau_m - tau_f(q') - C(q, q') q' - g(q).

Integration: fixed-step classical RK4 on (q1, q1', q2, q2') with the duties held per grid step, on a grid
anchored at construction, `set_state` or `set_supply_voltage`, exactly like ServoPhysics: whichever servo's
packet brings the plant to the clock's now, both joints advance together, each joint's duty asked of its
own servo's firmware (`bind`) once per grid step. A request between grid points reports a partial step
without committing it. Backlash is not modelled here (a ValueError if the plant params ask for it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from sim_backend.grid_plant import GridPlant
from sim_backend.physics import PhysicsParams, PhysicsState, new_state
from sim_backend.stepper import Coefficients

_MAX_STEP_STIFFNESS = 1.4  # as sim_backend.plant: half RK4's real-axis stability limit


@dataclass(frozen=True)
class TwoLinkParams:
    """`[emulator.arm]`: the true links of the two-link arm (module docstring), SI units. Joint 1 is the
    first of `[emulator] ids`, joint 2 the second."""

    mass1: float = field(default=0.0963, metadata={"lo": 0.0, "unit": "kg"})
    length1: float = field(default=0.150, metadata={"lo": 0.0, "lo_open": True, "unit": "m"})
    com1: float = field(default=0.1311, metadata={"lo": 0.0, "unit": "m"})
    inertia1: float = field(default=1.707e-4, metadata={"lo": 0.0, "unit": "kg m^2"})
    mass2: float = field(default=0.06944, metadata={"lo": 0.0, "unit": "kg"})
    com2: float = field(default=0.1032, metadata={"lo": 0.0, "unit": "m"})
    inertia2: float = field(default=7.66e-5, metadata={"lo": 0.0, "unit": "kg m^2"})
    gravity: float = field(default=9.80665, metadata={"lo": 0.0, "unit": "m/s^2"})

    def terms(self, q1: float, q2: float, w1: float, w2: float) -> tuple[float, ...]:
        """(b11, b12, b22, c1, c2, g1, g2): B(q), C(q, q') q' and g(q) of the module docstring."""
        m1, l1, lc1, i1 = self.mass1, self.length1, self.com1, self.inertia1
        m2, lc2, i2, g = self.mass2, self.com2, self.inertia2, self.gravity
        c2, s2 = math.cos(q2), math.sin(q2)
        b11 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2) + i1 + i2
        b12 = m2 * (lc2**2 + l1 * lc2 * c2) + i2
        b22 = m2 * lc2**2 + i2
        h = -m2 * l1 * lc2 * s2
        s12 = math.sin(q1 + q2)
        g1 = (m1 * lc1 + m2 * l1) * g * math.sin(q1) + m2 * lc2 * g * s12
        return b11, b12, b22, h * (2 * w1 * w2 + w2 * w2), -h * w1 * w1, g1, m2 * lc2 * g * s12


class CoupledArm(GridPlant):
    """The two-link plant (module docstring); `joint(k)` is servo k's physics (the ServoPhysics API)."""

    def __init__(
        self, arm: TwoLinkParams, params: PhysicsParams, t0: float = 0.0, theta0: tuple[float, ...] = (0, 0)
    ) -> None:
        if params.friction.backlash > 0.0:
            raise ValueError("plant: backlash is not modelled in the coupled arm; set friction.backlash = 0")
        if not params.friction.coulomb_viscous_only:
            raise ValueError(
                "plant: the coupled arm's friction is Coulomb-viscous (coulomb, stiction, viscous); set the "
                "load_*, quadratic_* terms to 0 and stribeck_exponent to 2, or use an M1 preset"
            )
        self.arm, self.params = arm, params
        self._c = Coefficients(params)
        self._jm = params.motor.reflected_inertia
        lowest = self._jm + arm.mass2 * arm.com2**2 + arm.inertia2 - arm.mass2 * arm.length1 * arm.com2
        floor = max(self._jm, lowest, 1e-12)  # a lower bound on the inertia a joint sees
        c = self._c
        slope = c.kb + c.visc + params.friction.peak / params.friction.smoothing_velocity
        if params.step * slope / floor > _MAX_STEP_STIFFNESS:
            raise ValueError(
                "plant: step * friction slope / joint inertia is too stiff for RK4: raise "
                "motor.rotor_inertia or friction.smoothing_velocity, or lower step"
            )
        self._init_grid(2, params.step, math.exp(-params.step / params.thermal_time_constant))
        self._v = [params.motor.supply_voltage] * 2
        temp = params.ambient_temperature
        th = (float(theta0[0]), float(theta0[1]))
        self._anchor(float(t0), (th[0], 0.0, th[1], 0.0, temp, temp))

    # -- the dynamics behind the grid protocol (sim_backend.grid_plant) ---------------------------------
    def joint_params(self, k: int) -> PhysicsParams:
        return self.params

    def _split_decay(self, dt: float) -> float:
        return math.exp(-dt / self.params.thermal_time_constant)

    def _run(self, x: tuple[float, ...], n: int, h: float, decay: float, d: list[float | None]) -> tuple:
        """n RK4 steps of (q1, q1', q2, q2') with the duties d held, each with the exact thermal update."""
        q1, w1, q2, w2, temp1, temp2 = x
        c, a = self._c, self.arm
        kt_r, kb, ke, inv_r, r = c.kt * c.inv_r, c.kb, c.ke, c.inv_r, c.r
        u1 = 0.0 if d[0] is None else kt_r * d[0] * self._v[0]
        u2 = 0.0 if d[1] is None else kt_r * d[1] * self._v[1]
        b1 = (0.0 if d[0] is None else kb) + c.visc
        b2 = (0.0 if d[1] is None else kb) + c.visc
        fc, fs, inv_eps, inv_vs = c.fc, c.fs_extra, c.inv_eps, c.inv_vs
        m2 = a.mass2
        k11 = a.mass1 * a.com1**2 + m2 * (a.length1**2 + a.com2**2) + a.inertia1 + a.inertia2 + self._jm
        kc = m2 * a.length1 * a.com2
        k12 = m2 * a.com2**2 + a.inertia2
        k22 = k12 + self._jm
        g1c, g2c = (a.mass1 * a.com1 + m2 * a.length1) * a.gravity, m2 * a.com2 * a.gravity
        sin, cos, tanh, exp = math.sin, math.cos, math.tanh, math.exp
        t_amb, r_th = self.params.ambient_temperature, self.params.thermal_resistance

        def acc(q1: float, w1: float, q2: float, w2: float) -> tuple[float, float]:
            cq, sq = cos(q2), sin(q2)
            b11, b12 = k11 + 2.0 * kc * cq, k12 + kc * cq
            h_ = -kc * sq
            s12 = sin(q1 + q2)
            f1 = (fc + fs * exp(-((w1 * inv_vs) ** 2)) if fs else fc) * tanh(w1 * inv_eps)
            f2 = (fc + fs * exp(-((w2 * inv_vs) ** 2)) if fs else fc) * tanh(w2 * inv_eps)
            r1 = u1 - b1 * w1 - f1 - h_ * (2.0 * w1 * w2 + w2 * w2) - g1c * sin(q1) - g2c * s12
            r2 = u2 - b2 * w2 - f2 + h_ * w1 * w1 - g2c * s12
            inv_det = 1.0 / (b11 * k22 - b12 * b12)
            return (k22 * r1 - b12 * r2) * inv_det, (b11 * r2 - b12 * r1) * inv_det

        hh, h6 = 0.5 * h, h / 6.0
        for _ in range(n):
            i1 = 0.0 if d[0] is None else (d[0] * self._v[0] - ke * w1) * inv_r
            i2 = 0.0 if d[1] is None else (d[1] * self._v[1] - ke * w2) * inv_r
            a1, e1 = acc(q1, w1, q2, w2)
            a2, e2 = acc(q1 + hh * w1, w1 + hh * a1, q2 + hh * w2, w2 + hh * e1)
            a3, e3 = acc(q1 + hh * (w1 + hh * a1), w1 + hh * a2, q2 + hh * (w2 + hh * e1), w2 + hh * e2)
            v1, v2 = w1 + h * a3, w2 + h * e3
            a4, e4 = acc(q1 + h * (w1 + hh * a2), v1, q2 + h * (w2 + hh * e2), v2)
            q1 += h6 * (w1 + 2.0 * (w1 + hh * a1) + 2.0 * (w1 + hh * a2) + v1)
            q2 += h6 * (w2 + 2.0 * (w2 + hh * e1) + 2.0 * (w2 + hh * e2) + v2)
            w1 += h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            w2 += h6 * (e1 + 2.0 * e2 + 2.0 * e3 + e4)
            ss1, ss2 = t_amb + r_th * i1 * i1 * r, t_amb + r_th * i2 * i2 * r
            temp1 = ss1 + (temp1 - ss1) * decay
            temp2 = ss2 + (temp2 - ss2) * decay
        return q1, w1, q2, w2, temp1, temp2

    # -- state ------------------------------------------------------------------------------------------
    def _joint_state(self, j: int, t: float, x: tuple[float, ...], d: list[float | None]) -> PhysicsState:
        th, om, temp = x[2 * j], x[2 * j + 1], x[4 + j]
        dj = d[j]
        i = 0.0 if dj is None else (dj * self._v[j] - self._c.ke * om) * self._c.inv_r
        return new_state(t, th, om, i, self._c.kt * i, self._v[j], temp)

    def set_state(self, j: int, theta: float, omega: float) -> None:
        x = list(self._x_last)
        x[2 * j], x[2 * j + 1] = float(theta), float(omega)
        self._anchor(self._t_last, tuple(x))

    def set_supply_voltage(self, j: int, v: float) -> None:
        if not (math.isfinite(v) and v >= 0.0):
            raise ValueError(f"supply voltage {v!r}: use a finite value >= 0")
        self._v[j] = float(v)
        self._anchor(self._t_last, self._x_last)
