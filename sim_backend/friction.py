"""Gear friction as a budget, the family of models measured on real Dynamixel servos (BAM, M1-M6).

Source: Duclusaud, Passault et al., "Extended friction models for the physics simulation of servo
actuators", arXiv 2410.08650, and its library BAM (Rhoban/bam, `bam/model.py` `compute_frictions`,
`bam/simulate.py` `Simulator.step`); facts/actuator-models.md. Notation: omega the joint speed, tau_m the
motor torque at the joint (after back-EMF), tau_e the external torque the load exerts on the joint (gravity,
load damping; with backlash, what the output shaft exerts on the gear train), all signed.

The budget tau_fm is the largest torque friction can oppose (M6 is the whole expression; the lighter models
set terms to zero):

    s      = exp(-|omega / omega_s|^alpha)                                         Stribeck factor
    tau_fm = K_c + s K_cs                                                          M1 (K_cs = 0), M2
           + |K_le tau_e - K_lm tau_m| + s |K_les tau_e - K_lms tau_m|             M3/M4 (K_le = K_lm), M5
           + s K_qe tau_e^2   if tau_m, tau_e have opposite signs, |tau_e| < |tau_m|   M6
           + s K_qm tau_m^2   if tau_m, tau_e have opposite signs, |tau_e| > |tau_m|

The quadratic term follows BAM's code: the square is of the smaller side's torque (K_qe tau_e^2 when the
motor side is the larger), not of the larger side as the facts page reads it. The viscous term K_v omega is
separate (`FrictionParams.viscous`) and smooth. K_c + K_cs is `FrictionParams.stiction` (the peak at rest),
omega_s `stribeck_velocity`, alpha `stribeck_exponent`.

How the budget acts (exact sticking, no tanh creep; `sim_backend.physics` integrates it): at rest the joint
stays at rest while the net torque on it is within the budget, and breaks away in the direction of the net
torque once it is not; moving, friction is the budget opposing the motion, and a step in which it would stop
the joint is split at the stop. This is BAM's clipping of the stopping torque tau_stop = J omega / dt +
tau_net to [-tau_fm - K_v |omega|, tau_fm + K_v |omega|], resolved at the instant of the stop.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from sim_backend.plant import FrictionParams

__all__ = ["Budget", "budget_function"]

# (tau_m, tau_e, omega) -> tau_fm [N m].
Budget = Callable[[float, float, float], float]


def budget_function(f: FrictionParams) -> Budget | None:
    """A fast tau_fm(tau_m, tau_e, omega) for the integrator, or None when the budget is the constant
    K_c (Coulomb-viscous, M1: the integrator then skips the call)."""
    k_c = f.coulomb
    k_cs = max(f.stiction - f.coulomb, 0.0) if f.stiction else 0.0
    kle, klm, kles, klms = f.load_external, f.load_motor, f.load_external_stribeck, f.load_motor_stribeck
    kqe, kqm = f.quadratic_external, f.quadratic_motor
    stribeck = bool(k_cs or kles or klms or kqe or kqm)
    if not (stribeck or kle or klm):
        return None
    inv_vs, alpha = 1.0 / f.stribeck_velocity, f.stribeck_exponent
    exp = math.exp
    quad = bool(kqe or kqm)

    def budget(tau_m: float, tau_e: float, omega: float) -> float:
        out = k_c + abs(kle * tau_e - klm * tau_m)
        if stribeck:
            s = exp(-(abs(omega * inv_vs) ** alpha))
            extra = k_cs + abs(kles * tau_e - klms * tau_m)
            if quad and tau_m * tau_e <= 0.0:
                ae, am = abs(tau_e), abs(tau_m)
                if ae < am:
                    extra += kqe * ae * ae
                elif ae > am:
                    extra += kqm * am * am
            out += s * extra
        return out

    return budget
