"""The emulated servo's plain data: the firmware thresholds the e-manual does not publish, and the true
state tests and tools may read without the bus (sim_backend.servo)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class FirmwareParams:
    """Thresholds of the emulated firmware that the e-manual does not publish (chosen, documented).

    overload_duty: |duty| at or above which a stalled joint counts as overloaded; stall_speed [rad/s];
    overload_time [s] the stall must last; k_e_nominal [V s/rad], the firmware's own back-EMF estimate for
    Present Load; in_position_ticks: the Moving Status in-position window.
    """

    overload_duty: float = 0.8
    stall_speed: float = 0.05
    overload_time: float = 2.0
    k_e_nominal: float = 2.08
    in_position_ticks: int = 20


@dataclass(frozen=True, slots=True)
class ServoTrueState:
    """What tests and tools may know without the bus: physics truth and firmware state, SI units."""

    t: float
    id: int
    theta: float
    omega: float
    current: float
    voltage: float
    temperature: float
    duty: float  # applied to the bridge, [-1, 1]; 0 when open
    bridge_open: bool
    torque_enable: bool
    hardware_error: int
    operating_mode: int
    goal_pwm: int
    watchdog_tripped: bool
    alarm_led: bool = False  # 1.0: a condition named in Alarm LED holds (the LED blinks)
