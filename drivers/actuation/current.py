"""Torque through current (Operating Mode 0): Goal Current = (tau* + tau_f(omega)) / k_t.

The servo's current loop turns Goal Current into torque through k_t alone: the supply voltage, the
back-EMF and R only matter where the loop saturates, |I| <= (V d_max - k_e |omega|) / R. The driver
clamps the goal to Current Limit (38) (a larger value is refused by the firmware with a Data Limit error)
and reports `saturated` when either bound cut the request. Present Current (126) is read with position
and velocity in the cycle's one read (drivers/servo.py).
"""

from __future__ import annotations

import math

from drivers.control_table import Register
from drivers.models import CURRENT_MODE, ServoModel
from drivers.motor_model import MotorModel
from drivers.state import TorqueCommand


class CurrentCapability:
    """The feasibility view of current mode (drivers.actuation.base.TorqueCapability): the normalized
    command is the larger of |I| / Current Limit and the supply bound's |R I + k_e omega| / (V d_max),
    signed as the torque; 1.0 is the edge of what the servo can do."""

    def __init__(self, motor: MotorModel, i_limit: float, duty_max: float) -> None:
        self.motor = motor
        self.i_limit = i_limit
        self.duty_max = duty_max

    def duty_for_torque(self, tau: float, omega: float, voltage: float) -> float:
        m = self.motor
        i = (tau + m.friction(omega)) / m.k_t
        bridge = abs(m.R * i + m.k_e * omega)  # the voltage the winding needs
        # exact at every positive supply, no floor (one above it was optimistic); with no supply nothing
        # but 0 is reachable (drivers/motor_model.py)
        supply = bridge / (voltage * self.duty_max) if voltage > 0.0 else (math.inf if bridge else 0.0)
        return math.copysign(max(abs(i) / self.i_limit, supply), i)

    def torque_for_duty(self, duty: float, omega: float, voltage: float) -> float:
        """The torque at normalized command `duty`: the current both bounds allow, through k_t."""
        m = self.motor
        v = max(voltage, 0.0)
        want = duty * self.i_limit
        hi = (v * self.duty_max - m.k_e * omega) / m.R
        lo = (-v * self.duty_max - m.k_e * omega) / m.R
        i = max(lo, min(hi, want))
        return m.k_t * i - m.friction(omega)


class CurrentActuation:
    name = "current"
    operating_mode = CURRENT_MODE

    def __init__(self, model: ServoModel, motor: MotorModel, pwm_limit: float) -> None:
        assert model.current_unit is not None and model.current_limit is not None
        self.motor = motor
        self.unit = model.current_unit
        self.limit_raw = model.current_limit
        self.i_limit = self.limit_raw * self.unit
        # PWM Limit still bounds the bridge in current mode (e-manual "PWM Limit(36)": all modes)
        self.duty_max = round(pwm_limit * model.pwm_limit) / model.pwm_limit
        self.goal: Register = model.table["goal_current"]
        self.limits: tuple[tuple[str, int], ...] = (
            ("pwm_limit", round(pwm_limit * model.pwm_limit)),
            ("current_limit", self.limit_raw),
        )

    def command(self, tau: float, omega: float, voltage: float) -> tuple[int, TorqueCommand]:
        m = self.motor
        i = (tau + m.friction(omega)) / m.k_t
        raw = round(i / self.unit)
        saturated = abs(raw) > self.limit_raw
        raw = max(-self.limit_raw, min(self.limit_raw, raw))
        i_cmd = raw * self.unit
        v = max(voltage, 0.0)
        # what the servo's loop can push at this speed (it saturates, the driver only reports it)
        hi = (v * self.duty_max - m.k_e * omega) / m.R
        lo = (-v * self.duty_max - m.k_e * omega) / m.R
        i_real = max(lo, min(hi, i_cmd))
        saturated = saturated or i_real != i_cmd
        return raw, TorqueCommand(
            tau_requested=tau,
            tau_commanded=m.k_t * i_real - m.friction(omega),
            current=i_cmd,
            saturated=saturated,
            telemetry=(("duty", math.nan), ("goal_pwm", math.nan)),
        )

    def capability(self) -> CurrentCapability:
        return CurrentCapability(self.motor, self.i_limit, self.duty_max)
