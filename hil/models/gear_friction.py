"""The controller's model of the gearbox friction beyond Coulomb-viscous: BAM's Stribeck and directional
load-dependent budget (arXiv 2410.08650, models M2-M5; facts/actuator-models.md), as `tbg-hil identify`
fits it (hil.identify.friction_fit) and the loop's feed-forward compensates it (hil.models.pendulum).

Notation (joint level, signed): omega the joint speed, tau_m the motor torque at the joint (after
back-EMF: what the driver is asked for), tau_e the torque the load exerts on the joint (-m g l sin q - b dq).
The friction is a budget opposing the motion,

    s      = exp(-|omega / omega_s|^alpha)                                  Stribeck factor (1 at rest)
    tau_fm = K_c + s K_cs + |K_le tau_e - K_lm tau_m| + s |K_les tau_e - K_lms tau_m|

plus the viscous K_v omega, which stays in [motor] friction_viscous. K_c is [motor] friction_coulomb. With
every term here zero the budget is K_c: the Coulomb-viscous model exactly. BAM's quadratic terms (M6) are
not in the controller's model: at a bench pendulum's torques (|tau| < 1 N m) they add at most K_q tau^2 ~
0.01 N m, and only while motor and load torques oppose, which identify cannot separate from the linear
terms (hil.identify.friction_fit says why).

Feed-forward (`GearFriction.push`): the motor torque x that yields a net torque tau_ct (the computed torque
(27) with viscous friction) while moving in direction sigma solves x = tau_ct + sigma tau_fm(x, tau_e,
omega). The budget grows with |tau_m| itself (driving through a loaded gearbox costs a fraction K_lm of the
drive), so the push is the root of that piecewise-linear equation, not tau_fm(tau_ct). Since K_lm + s K_lms
< 1 (checked at construction) the left side minus the right is strictly increasing in x: one root, found
exactly between the breakpoints of the two absolute values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = ["RICH_KEYS", "GearFriction"]

# [motor] keys (the identify fragment's) -> GearFriction fields.
RICH_KEYS = {
    "friction_stribeck": "stribeck",
    "friction_stribeck_velocity": "stribeck_velocity",
    "friction_stribeck_exponent": "stribeck_exponent",
    "friction_load_motor": "load_motor",
    "friction_load_external": "load_external",
    "friction_load_motor_stribeck": "load_motor_stribeck",
    "friction_load_external_stribeck": "load_external_stribeck",
}


@dataclass(frozen=True, slots=True)
class GearFriction:
    """The budget's terms above K_c (module docstring): K_cs `stribeck` [N m], omega_s
    `stribeck_velocity` [rad/s], alpha `stribeck_exponent`, and the dimensionless load coefficients
    K_lm `load_motor`, K_le `load_external`, K_lms `load_motor_stribeck`, K_les `load_external_stribeck`.
    `coulomb` is K_c [N m]. All zero: Coulomb only."""

    coulomb: float = field(default=0.0, metadata={"lo": 0.0, "unit": "N m"})
    stribeck: float = field(default=0.0, metadata={"lo": 0.0, "unit": "N m"})
    stribeck_velocity: float = field(default=1.0, metadata={"lo": 0.0, "lo_open": True, "unit": "rad/s"})
    stribeck_exponent: float = field(default=1.0, metadata={"lo": 0.0, "lo_open": True, "hi": 20.0})
    load_motor: float = field(default=0.0, metadata={"lo": 0.0, "hi": 0.95})
    load_external: float = field(default=0.0, metadata={"lo": 0.0, "hi": 0.95})
    load_motor_stribeck: float = field(default=0.0, metadata={"lo": 0.0, "hi": 0.95})
    load_external_stribeck: float = field(default=0.0, metadata={"lo": 0.0, "hi": 0.95})

    def __post_init__(self) -> None:
        if self.load_motor + self.load_motor_stribeck >= 1.0:
            raise ValueError(
                "load_motor + load_motor_stribeck must be below 1: friction cannot eat the whole drive"
            )

    @property
    def rich(self) -> bool:
        """Any term beyond Coulomb."""
        return bool(
            self.stribeck or self.load_motor or self.load_external or self.load_motor_stribeck
            or self.load_external_stribeck
        )  # fmt: skip

    def stribeck_factor(self, omega: float) -> float:
        """s = exp(-|omega / omega_s|^alpha): 1 at rest, 0 fast."""
        return math.exp(-(abs(omega / self.stribeck_velocity) ** self.stribeck_exponent))

    def budget(self, tau_m: float, tau_e: float, omega: float) -> float:
        """tau_fm [N m] (module docstring)."""
        s = self.stribeck_factor(omega)
        return (
            self.coulomb
            + s * self.stribeck
            + abs(self.load_external * tau_e - self.load_motor * tau_m)
            + s * abs(self.load_external_stribeck * tau_e - self.load_motor_stribeck * tau_m)
        )

    def push(self, sigma: float, tau_ct: float, tau_e: float, omega: float) -> float:
        """sigma * tau_fm(x) at the root x of x = tau_ct + sigma tau_fm(x, tau_e, omega) [N m]: the
        friction torque to add to tau_ct for motion in direction sigma (+1 / -1) at speed omega."""
        if sigma == 0.0:
            return 0.0
        if not self.rich:
            return math.copysign(self.coulomb, sigma)
        s = self.stribeck_factor(omega)

        def gap(x: float) -> float:
            return x - tau_ct - sigma * self.budget(x, tau_e, omega)

        pairs = (
            (self.load_external, self.load_motor),
            (self.load_external_stribeck, self.load_motor_stribeck),
        )
        kinks = [k * tau_e / m for k, m in pairs if m > 0.0]
        # |x| <= (|tau_ct| + c0) / (1 - q), c0 the budget's part free of tau_m, q its slope in |tau_m|:
        # the bracket. gap is linear between the kinks with slope >= 1 - q > 0: one root, interpolated.
        c0 = self.coulomb + s * self.stribeck + abs(self.load_external * tau_e)
        c0 += s * abs(self.load_external_stribeck * tau_e)
        bound = (abs(tau_ct) + c0) / (1.0 - self.load_motor - s * self.load_motor_stribeck) + 1.0
        points = sorted([-bound, *(k for k in kinks if -bound < k < bound), bound])
        values = [gap(x) for x in points]
        for x0, g0, x1, g1 in zip(points, values, points[1:], values[1:], strict=False):
            if g0 <= 0.0 <= g1 and g1 > g0:
                return x0 - g0 * (x1 - x0) / (g1 - g0) - tau_ct
        raise ArithmeticError("no root in the bracket: the budget is not monotone (load_motor >= 1?)")
