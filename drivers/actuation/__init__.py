"""The actuation seam: how a joint torque [N m] becomes the servo's goal register, per servo.

Two implementations (one class each):
- `PwmActuation` (pwm.py): Operating Mode 16, Goal PWM through the DC-motor model (drivers/motor_model.py).
  The MX-28 and the XL430 have no current sensing, so this is their only torque path; any model can be
  put in it.
- `CurrentActuation` (current.py): Operating Mode 0, Goal Current = (tau + tau_f(omega)) / k_t, clamped
  to Current Limit; the servo's own current loop then delivers the torque through k_t alone.

Both return a `TorqueCommand` (SI: the requested and the commanded torque, the commanded current where
there is one, whether a limit clipped it) and the device integer to write; PWM counts, duty and current
units stay here and in the command's `telemetry` (the user's recording columns). `for_model` chooses.
"""

from __future__ import annotations

from drivers.actuation.base import Actuation
from drivers.actuation.current import CurrentActuation, CurrentCapability
from drivers.actuation.pwm import PwmActuation
from drivers.models import ServoModel
from drivers.motor_model import MotorModel

MODES = ("auto", "pwm", "current")


def for_model(model: ServoModel, mode: str, motor: MotorModel | None, pwm_limit: float) -> Actuation:
    """The actuation of one servo: `mode` "pwm", "current", or "auto" (current where the model has
    current sensing, else PWM). `motor` None takes the model's default constants; pwm_limit is a duty."""
    if mode not in MODES:
        raise ValueError(f"actuation {mode!r}: choose one of {', '.join(MODES)}")
    motor = motor if motor is not None else model.motor_model()
    if mode == "current" or (mode == "auto" and model.has_current_mode):
        if not model.has_current_mode:
            raise ValueError(
                f"the {model.name} has no current sensing (no Operating Mode 0, e-manual {model.emanual}): "
                'use actuation "pwm"'
            )
        return CurrentActuation(model, motor, pwm_limit)
    return PwmActuation(model, motor, pwm_limit)


__all__ = ["MODES", "Actuation", "CurrentActuation", "CurrentCapability", "PwmActuation", "for_model"]
