"""What every actuation provides to the servo driver (drivers/servo.py)."""

from __future__ import annotations

from typing import Protocol

from drivers.control_table import Register
from drivers.state import TorqueCommand


class TorqueCapability(Protocol):
    """The feasibility check's view of an actuation (hil.controllers.feasibility.TorqueModel): the
    normalized command a torque needs (|u| <= 1 is within the servo's limits) and back."""

    def duty_for_torque(self, tau: float, omega: float, voltage: float) -> float: ...

    def torque_for_duty(self, duty: float, omega: float, voltage: float) -> float: ...


class Actuation(Protocol):
    """One servo's torque path: its Operating Mode, goal register, limit registers and command."""

    name: str  # "pwm" or "current"
    operating_mode: int
    goal: Register  # the register `command` values are written to
    limits: tuple[tuple[str, int], ...]  # EEPROM limit registers to set at configure (name, device value)

    def command(self, tau: float, omega: float, voltage: float) -> tuple[int, TorqueCommand]:
        """The device integer for `goal` and what it means in SI, for joint torque `tau` [N m] at speed
        `omega` [rad/s] on supply `voltage` [V]."""
        ...

    def capability(self) -> TorqueCapability: ...
