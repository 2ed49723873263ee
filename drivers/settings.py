"""The driver's settings, in SI units: per servo (ID, PWM limit, motor model) and for the bus (watchdog,
failure tolerance, widened-read period, the safe stop's confirmation time)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from drivers.motor_model import MotorModel


@dataclass(frozen=True, slots=True)
class ServoSettings:
    """One servo: its ID, the PWM limit (duty fraction, written to PWM Limit(36)), its motor model (None:
    the model's own constants, drivers/models), the model it must be (None: whichever shipped model
    answers; checked against Model Number(0) at connect) and its actuation ("auto": current mode where
    the model has current sensing, else PWM; "pwm"; "current"). restore_mode: on close, with torque off
    confirmed, write back the Operating Mode found at configure (identify drives a current-mode servo in
    PWM mode for its experiments and leaves it as it found it)."""

    id: int = field(default=1, metadata={"lo": 0, "hi": 252})
    pwm_limit: float = field(default=1.0, metadata={"lo": 0, "lo_open": True, "hi": 1.0, "unit": "duty"})
    motor: MotorModel | None = None
    model: str | None = None
    actuation: str = field(default="auto", metadata={"choices": ("auto", "pwm", "current")})
    restore_mode: bool = False


@dataclass(frozen=True, slots=True)
class DriverSettings:
    """watchdog_s: Bus Watchdog period, in 20 ms steps rounded UP (a request of 0.01 s arms 20 ms, never
    0); exactly 0 switches the watchdog off. failure_tolerance: consecutive failed cycles survived before
    `CommError`; slow_period_s: how often the read is widened (see module doc); stop_confirm_s: how long
    the safe stop keeps writing and reading back torque off before it reports the stop unconfirmed (time
    on the injected clock, not a count of tries: drivers/safe_stop.py)."""

    watchdog_s: float = field(default=0.1, metadata={"lo": 0, "hi": 2.54, "unit": "s"})
    failure_tolerance: int = field(default=3, metadata={"lo": 0, "hi": 1000})
    slow_period_s: float = field(default=0.1, metadata={"lo": 0, "lo_open": True, "unit": "s"})
    stop_confirm_s: float = field(default=0.5, metadata={"lo": 0, "hi": 10.0, "unit": "s"})


WATCHDOG_STEP_S = 0.02  # Bus Watchdog (98) unit, MX-28(2.0) e-manual "Bus Watchdog"


def watchdog_register(watchdog_s: float) -> int:
    """Bus Watchdog register value for a period [s]: rounded up to whole 20 ms steps, so that a short
    request never becomes 0 (off); 0 only for exactly 0."""
    if watchdog_s <= 0:
        return 0
    return min(127, max(1, math.ceil(watchdog_s / WATCHDOG_STEP_S - 1e-9)))
