"""One physics step of the emulated joint with exact sticking: the integrator behind `sim_backend.physics`.

Per step of length h with the duty held (drive torque u = k_t d V / R, back-EMF slope k_b = k_t k_e / R):

    tau_m = u - k_b omega                       motor torque at the joint
    tau_e = -m g l sin(theta - mount) - b_l omega   what the load exerts on the joint
    J omega' = tau_m + tau_e - K_v omega + tau_f

The friction torque tau_f is the budget B = tau_fm(tau_m, tau_e, omega) of `sim_backend.friction`, taken at
the start of the step and held over it (the budget of BAM's `Simulator.step`, which also holds it per step):

- at rest (omega = 0): the joint stays exactly at rest while |tau_m + tau_e| <= B; otherwise it breaks
  away with tau_f = -sign(tau_m + tau_e) B;
- moving: tau_f = -sign(omega) B. If the joint would stop inside the step (an Euler prediction of the end
  speed changes sign), the step is split at the predicted stop: classical RK4 up to it, omega set to 0, and
  the rest of the step is the at-rest case. This is BAM's clipping of the stopping torque J omega / h +
  tau_net to the budget, resolved at the stop instead of at the end of the step, so a stick happens on the
  step it is due and the moving part stays fourth order.

Between stops the motion is classical RK4 of the smooth part (back-EMF, viscous, load damping, gravity)
with tau_f constant, so a joint that never stops integrates as accurately as before.

With backlash the joint is two bodies (module docstring of `sim_backend.physics`): the gear side (reflected
rotor J_m, motor torque, the friction above with tau_e = -tau_c, the torque the output shaft exerts on the
gear train) and the load side (J_load, gravity, load damping), coupled by the contact torque tau_c. The
friction's stick/slip decision is the same, on the gear speed; a stuck gear holds still while the load moves
on the contact spring.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from sim_backend.friction import budget_function
from sim_backend.plant import PendulumLoad, PhysicsParams

__all__ = ["Coefficients", "backlash_stepper", "contact_torque", "rigid_stepper"]

# step(theta, omega, h, u, kb) and step(theta, omega, gear angle, gear speed, h, u, kb): u the drive torque
# k_t d V / R held over the step, kb the back-EMF slope k_t k_e / R (both 0 with the bridge open).
RigidStep = Callable[[float, float, float, float, float], tuple[float, float]]
BacklashStep = Callable[..., tuple[float, float, float, float]]


class Coefficients:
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
        self.budget = budget_function(f)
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


def contact_torque(c: Coefficients, delta: float, rel_speed: float) -> float:
    """Torque the gear train passes to the load across the backlash gap delta = gear - load angle: zero in
    the gap, a stiff damped spring in contact that only pushes (contacts do not pull)."""
    if delta > c.hb:
        return max(c.kg * (delta - c.hb) + c.cg * rel_speed, 0.0)
    if delta < -c.hb:
        return min(c.kg * (delta + c.hb) + c.cg * rel_speed, 0.0)
    return 0.0


def rigid_stepper(c: Coefficients) -> RigidStep:
    """step(theta, omega, h, u, kb) -> (theta, omega) at a held drive torque u and back-EMF slope kb (0
    with the bridge open), as the module docstring describes."""
    cb, bl, mgl, mount, inv_j = c.b, c.bl, c.mgl, c.mount, c.inv_j
    budget, fc = c.budget, c.fc
    sin = math.sin

    def slide(th: float, om: float, h: float, f: float, u: float, b: float) -> tuple[float, float]:
        """Classical RK4 of J omega' = u - b omega - m g l sin(theta - mount) + f, f held."""
        hh = 0.5 * h
        uf = u + f
        a1 = (uf - b * om - mgl * sin(th - mount)) * inv_j
        om2 = om + hh * a1
        a2 = (uf - b * om2 - mgl * sin(th + hh * om - mount)) * inv_j
        om3 = om + hh * a2
        a3 = (uf - b * om3 - mgl * sin(th + hh * om2 - mount)) * inv_j
        om4 = om + h * a3
        a4 = (uf - b * om4 - mgl * sin(th + h * om3 - mount)) * inv_j
        h6 = h / 6.0
        return th + h6 * (om + 2.0 * om2 + 2.0 * om3 + om4), om + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)

    def step(th: float, om: float, h: float, u: float, kb: float) -> tuple[float, float]:
        b = kb + cb
        g = mgl * sin(th - mount)
        tau_m = u - kb * om
        budget_now = fc if budget is None else budget(tau_m, -g - bl * om, om)
        net = u - b * om - g  # tau_m + tau_e - K_v omega
        if om == 0.0:
            if -budget_now <= net <= budget_now:
                return th, 0.0  # stuck: the budget holds the net torque exactly
            return slide(th, 0.0, h, -budget_now if net > 0.0 else budget_now, u, b)
        f = -budget_now if om > 0.0 else budget_now
        a1 = (net + f) * inv_j
        om_end = om + h * a1
        if (om_end > 0.0) != (om > 0.0) or om_end == 0.0:
            frac = om / (om - om_end)  # the predicted stop, in (0, 1]
            th, _ = slide(th, om, frac * h, f, u, b)
            return step(th, 0.0, (1.0 - frac) * h, u, kb)
        # slide(th, om, h, f) inlined, its first stage shared with the prediction: the common case.
        hh = 0.5 * h
        uf = u + f
        om2 = om + hh * a1
        a2 = (uf - b * om2 - mgl * sin(th + hh * om - mount)) * inv_j
        om3 = om + hh * a2
        a3 = (uf - b * om3 - mgl * sin(th + hh * om2 - mount)) * inv_j
        om4 = om + h * a3
        a4 = (uf - b * om4 - mgl * sin(th + h * om3 - mount)) * inv_j
        h6 = h / 6.0
        return th + h6 * (om + 2.0 * om2 + 2.0 * om3 + om4), om + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)

    return step


def backlash_stepper(c: Coefficients) -> BacklashStep:
    """step(theta, omega, gear angle, gear speed, h, u, kb) -> the four at the end of the step: the
    two-inertia model with the friction on the gear side (module docstring)."""
    visc, bl, mgl, mount, inv_jl, inv_jm = c.visc, c.bl, c.mgl, c.mount, c.inv_jl, c.inv_jm
    budget, fc = c.budget, c.fc
    sin = math.sin

    def slide(
        th: float, om: float, tg: float, wg: float, h: float, uf: float, bm: float, locked: bool
    ) -> tuple:
        """RK4 of both sides with the drive torque plus gear friction uf held and gear-side damping bm;
        locked: the gear stays put (stuck)."""

        def acc(th: float, om: float, tg: float, wg: float) -> tuple[float, float]:
            tc = contact_torque(c, tg - th, wg - om)
            return (tc - bl * om - mgl * sin(th - mount)) * inv_jl, (uf - bm * wg - tc) * inv_jm

        hh, h6 = 0.5 * h, h / 6.0
        a1, g1 = acc(th, om, tg, wg)
        if locked:
            g1 = 0.0
        om2, wg2 = om + hh * a1, wg + hh * g1
        a2, g2 = acc(th + hh * om, om2, tg + hh * wg, wg2)
        if locked:
            g2 = 0.0
        om3, wg3 = om + hh * a2, wg + hh * g2
        a3, g3 = acc(th + hh * om2, om3, tg + hh * wg2, wg3)
        if locked:
            g3 = 0.0
        om4, wg4 = om + h * a3, wg + h * g3
        a4, g4 = acc(th + h * om3, om4, tg + h * wg3, wg4)
        if locked:
            g4 = 0.0
        return (
            th + h6 * (om + 2.0 * om2 + 2.0 * om3 + om4),
            om + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4),
            tg + h6 * (wg + 2.0 * wg2 + 2.0 * wg3 + wg4),
            wg + h6 * (g1 + 2.0 * g2 + 2.0 * g3 + g4),
        )

    def step(th: float, om: float, tg: float, wg: float, h: float, u: float, kb: float) -> tuple:
        bm = kb + visc
        tc = contact_torque(c, tg - th, wg - om)
        tau_m = u - kb * wg
        budget_now = fc if budget is None else budget(tau_m, -tc, wg)
        net = tau_m - tc - visc * wg
        if wg == 0.0:
            if -budget_now <= net <= budget_now:
                return slide(th, om, tg, 0.0, h, u, bm, True)
            return slide(th, om, tg, 0.0, h, u + (-budget_now if net > 0.0 else budget_now), bm, False)
        f = -budget_now if wg > 0.0 else budget_now
        wg_end = wg + h * (net + f) * inv_jm
        if (wg_end > 0.0) == (wg > 0.0) and wg_end != 0.0:
            return slide(th, om, tg, wg, h, u + f, bm, False)
        frac = wg / (wg - wg_end)
        th, om, tg, _ = slide(th, om, tg, wg, frac * h, u + f, bm, False)
        return step(th, om, tg, 0.0, (1.0 - frac) * h, u, kb)

    return step
