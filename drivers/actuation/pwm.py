"""Torque through PWM (Operating Mode 16) and the DC-motor model: the MX-28's only torque path.

Goal PWM = 885 d, d = (tau* + tau_f(omega) + (k_t k_e / R) omega) / ((k_t / R) V) (drivers/motor_model.py),
clamped to the PWM limit. The commanded torque is what the model says the clamped duty produces.
"""

from __future__ import annotations

from drivers.control_table import Register
from drivers.models import PWM_MODE, ServoModel
from drivers.motor_model import MotorModel
from drivers.state import TorqueCommand


class PwmActuation:
    name = "pwm"
    operating_mode = PWM_MODE

    def __init__(self, model: ServoModel, motor: MotorModel, pwm_limit: float) -> None:
        self.motor = motor
        self.full_scale = model.pwm_limit
        self.pwm_limit_raw = round(pwm_limit * self.full_scale)
        self.duty_limit = self.pwm_limit_raw / self.full_scale
        self.goal: Register = model.table["goal_pwm"]
        self.limits: tuple[tuple[str, int], ...] = (("pwm_limit", self.pwm_limit_raw),)

    def command(self, tau: float, omega: float, voltage: float) -> tuple[int, TorqueCommand]:
        duty = self.motor.duty_for_torque(tau, omega, voltage)
        lim = self.duty_limit
        saturated = duty > lim or duty < -lim
        if duty > lim:
            duty = lim
        elif duty < -lim:
            duty = -lim
        goal = round(duty * self.full_scale)
        return goal, self.describe(tau, goal, omega, voltage, saturated)

    def describe(self, tau: float, goal: int, omega: float, voltage: float, saturated: bool) -> TorqueCommand:
        """The command record of a Goal PWM `goal` (also for raw duties: `tau` NaN)."""
        duty = goal / self.full_scale
        return TorqueCommand(
            tau_requested=tau,
            tau_commanded=self.motor.torque_for_duty(duty, omega, voltage),
            current=float("nan"),
            saturated=saturated,
            telemetry=(("duty", duty), ("goal_pwm", float(goal))),
        )

    def capability(self) -> MotorModel:
        """The duty itself: feasibility as before (peak duty within the PWM limit's margin)."""
        return self.motor
