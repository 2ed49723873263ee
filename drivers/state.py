"""Data crossing the driver boundary, in SI units. Device units never leave `drivers/`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol


@dataclass(frozen=True, slots=True)
class ServoState:
    """One servo's state from one READ transaction.

    t: host clock time of the read [s]; theta [rad] (multi-turn, sign-converted);
    dtheta [rad/s]; duty: Present PWM as a fraction of full scale [-1, 1];
    load: Present Load as a fraction [-1, 1]; voltage [V]; temperature [deg C];
    hardware_error: the Hardware Error Status bits (0 = none); alert: the status packet's alert bit;
    stale: this read failed (within the driver's failure tolerance) and these are the last good values.
    """

    t: float
    theta: float
    dtheta: float
    duty: float
    load: float
    voltage: float
    temperature: float
    hardware_error: int = 0
    alert: bool = False
    stale: bool = False


@dataclass(frozen=True, slots=True)
class TorqueCommand:
    """What `command_torque` actually sent: the requested joint torque [N m], the duty written
    [-1, 1], the Goal PWM in device units, and whether the PWM limit clipped it."""

    tau_requested: float
    duty: float
    goal_pwm: int
    saturated: bool


class Servo(Protocol):
    """The seam between the loop and the hardware (ros2_control-like lifecycle).

    configure(): torque off, PWM mode, delays, watchdog, verified by reading back.
    enable(): Goal PWM 0, then torque on. read() -> ServoState: one round trip.
    command_torque(tau): one un-acknowledged write. disable(): Goal PWM 0, torque off.
    safe_stop(): best effort, never raises. close(): release the port.
    """

    def configure(self) -> None: ...

    def enable(self) -> None: ...

    def read(self) -> ServoState: ...

    def command_torque(self, tau: float) -> TorqueCommand: ...

    def disable(self) -> None: ...

    def safe_stop(self) -> None: ...

    def close(self) -> None: ...
