"""DC-motor model of the MX-28T at the joint: torque <-> PWM duty, for torque control through PWM mode.

The MX-28 has no current or torque mode (facts file, "Torque on an MX-28"): Operating Mode 16 applies
the Goal PWM duty d to the H-bridge directly. With armature resistance R, torque constant k_t and
back-EMF constant k_e (all referred to the output shaft, gear ratio 193:1 included) the joint torque is

    tau = (k_t / R) * d * V - (k_t * k_e / R) * omega - tau_f(omega),    tau_f = c * sign(omega) + b * omega

and the inverse, for a torque command, d = (tau* + tau_f(omega) + (k_t k_e / R) omega) / ((k_t / R) V).
Defaults are derived from the datasheet at 12 V (2.5 N m stall, 1.4 A stall, 55 rpm no load); friction
defaults to zero (no compensation) until identified, because over-compensation makes a limit cycle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

# Below this speed the Coulomb term is faded in linearly instead of switching sign, so that noise in the
# velocity reading around zero does not chatter the command by +-2c.
_OMEGA_DEADBAND = 0.05  # rad/s


@dataclass(frozen=True, slots=True)
class MotorModel:
    k_t: float = field(default=1.79, metadata={"lo": 0, "lo_open": True, "unit": "N m/A"})
    k_e: float = field(default=2.08, metadata={"lo": 0, "unit": "V s/rad"})
    R: float = field(default=8.6, metadata={"lo": 0, "lo_open": True, "unit": "ohm"})
    friction_coulomb: float = field(default=0.0, metadata={"lo": 0, "unit": "N m"})
    friction_viscous: float = field(default=0.0, metadata={"lo": 0, "unit": "N m s/rad"})

    @property
    def torque_per_volt(self) -> float:
        """k_t / R [N m / V]: stall torque per volt of applied (duty * supply) voltage."""
        return self.k_t / self.R

    @property
    def damping(self) -> float:
        """k_t k_e / R [N m s/rad]: the back-EMF damping the bridge adds at constant duty."""
        return self.k_t * self.k_e / self.R

    def friction(self, omega: float) -> float:
        """tau_f(omega) [N m]: Coulomb (smoothed within +-0.05 rad/s) plus viscous."""
        c = self.friction_coulomb
        coulomb = math.copysign(c, omega) if abs(omega) >= _OMEGA_DEADBAND else c * omega / _OMEGA_DEADBAND
        return coulomb + self.friction_viscous * omega

    def duty_for_torque(self, tau: float, omega: float, voltage: float) -> float:
        """Duty in [-inf, inf] (not clamped: the caller clamps to the PWM limit and reports saturation)
        that produces joint torque `tau` [N m] at speed `omega` [rad/s] on supply `voltage` [V].

        Exact at every positive supply: a sagged supply needs more duty, and no floor may hide that (a
        floor above the real voltage made the plan optimistic). With no supply (voltage <= 0) no duty
        produces a torque other than the back-EMF's: +-inf (0 where nothing is needed), so the caller's
        clamp saturates and feasibility refuses."""
        need = tau + self.friction(omega) + self.damping * omega
        if voltage <= 0.0:
            return math.copysign(math.inf, need) if need else 0.0
        return need / (self.torque_per_volt * voltage)

    def torque_for_duty(self, duty: float, omega: float, voltage: float) -> float:
        """Joint torque [N m] the motor produces at `duty` and speed `omega` on supply `voltage` (a
        negative reading counts as no supply)."""
        v = max(voltage, 0.0)
        return self.torque_per_volt * duty * v - self.damping * omega - self.friction(omega)
