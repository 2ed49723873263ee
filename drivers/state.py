"""Data crossing the driver boundary, in SI units, and the joint-group seam. Device units never leave
`drivers/`.

The seam follows ros2_control's hardware interface: `read()` returns every joint's state from one bus
transaction, `write(tau)` sends every joint's command in one, and the lifecycle around them is
configure -> enable -> (read, write)* -> safe_stop -> close. Arrays have shape (m,), one entry per joint
in the group's `ids` order.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol

import numpy as np


class Clock(Protocol):
    """What the driver needs of a clock: monotonic seconds (hil's RealClock and VirtualClock fit)."""

    def now(self) -> float: ...


class MonotonicClock:
    """The driver's default clock when none is injected: `time.perf_counter` seconds."""

    def now(self) -> float:
        return time.perf_counter()


@dataclass(frozen=True, slots=True)
class ServoState:
    """One servo's state from one READ transaction.

    t: host clock time of the read [s]; theta [rad] (multi-turn, sign-converted);
    dtheta [rad/s]; duty: Present PWM as a fraction of full scale [-1, 1];
    load: Present Load as a fraction [-1, 1] (NaN on models that measure current instead);
    voltage [V]; temperature [deg C]; current: Present Current [A] (NaN without current sensing);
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
    current: float = math.nan


@dataclass(frozen=True, slots=True, eq=False)
class JointStates:
    """Every joint's state from one bus transaction; arrays of shape (m,), in the group's `ids` order.

    t: host clock time of the read [s]; theta [rad] (servo shaft angle, multi-turn); dtheta [rad/s];
    duty: Present PWM [-1, 1]; load: Present Load [-1, 1] (NaN where current is measured); voltage [V];
    temperature [deg C]; hardware_error: Hardware Error Status bits (0 = none); current: Present Current
    [A], measured in the same read (NaN without current sensing); stale: the read failed (within the driver's
    failure tolerance) and these are the last good values.
    """

    t: float
    theta: np.ndarray
    dtheta: np.ndarray
    duty: np.ndarray
    load: np.ndarray
    voltage: np.ndarray
    temperature: np.ndarray
    hardware_error: np.ndarray
    stale: bool = False
    current: np.ndarray | None = None

    @property
    def m(self) -> int:
        return int(self.theta.shape[0])

    @property
    def valid(self) -> bool:
        """Fresh and finite: a state the controller may act on."""
        return (
            not self.stale
            and bool(np.all(np.isfinite(self.theta)))
            and bool(np.all(np.isfinite(self.dtheta)))
            and bool(np.all(np.isfinite(self.voltage)))
        )

    @classmethod
    def stack(cls, states: tuple[ServoState, ...] | list[ServoState]) -> JointStates:
        """Joint arrays from per-servo reads taken in one transaction (their `t` is shared)."""
        return cls(
            t=states[0].t,
            theta=np.array([s.theta for s in states]),
            dtheta=np.array([s.dtheta for s in states]),
            duty=np.array([s.duty for s in states]),
            load=np.array([s.load for s in states]),
            voltage=np.array([s.voltage for s in states]),
            temperature=np.array([s.temperature for s in states]),
            hardware_error=np.array([s.hardware_error for s in states], dtype=np.int64),
            stale=any(s.stale for s in states),
            current=np.array([s.current for s in states]),
        )


@dataclass(frozen=True, slots=True)
class TorqueCommand:
    """What one servo was sent, in SI: the requested joint torque [N m], the torque the written command
    should produce by the actuation's model after its limits [N m], the commanded current [A] (NaN in
    PWM mode), and whether a limit (PWM Limit, Current Limit, the supply) clipped it. `telemetry` holds
    the actuation's own columns for the recording ((name, value) pairs: duty and Goal PWM counts in PWM
    mode), opaque to the runtime."""

    tau_requested: float
    tau_commanded: float
    current: float
    saturated: bool
    telemetry: tuple[tuple[str, float], ...] = ()

    def telemetry_value(self, name: str) -> float:
        """One of the actuation's recording columns (NaN when this actuation has none by that name)."""
        for key, value in self.telemetry:
            if key == name:
                return value
        return math.nan


@dataclass(frozen=True, slots=True, eq=False)
class JointCommand:
    """What `write(tau)` sent, arrays (m,): the requested torques [N m], the commanded torques [N m],
    the commanded currents [A] (NaN where PWM), whether a limit clipped each; `telemetry`: the
    actuations' recording columns, name -> array (m,) (NaN where a joint's actuation has no such column)."""

    tau: np.ndarray
    tau_commanded: np.ndarray
    current: np.ndarray
    saturated: np.ndarray
    telemetry: Mapping[str, np.ndarray]

    @classmethod
    def stack(cls, cmds: tuple[TorqueCommand, ...]) -> JointCommand:
        names = dict.fromkeys(name for c in cmds for name, _ in c.telemetry)
        per = [dict(c.telemetry) for c in cmds]
        return cls(
            tau=np.array([c.tau_requested for c in cmds]),
            tau_commanded=np.array([c.tau_commanded for c in cmds]),
            current=np.array([c.current for c in cmds]),
            saturated=np.array([c.saturated for c in cmds], dtype=bool),
            telemetry={n: np.array([d.get(n, np.nan) for d in per]) for n in names},
        )


@dataclass(frozen=True, slots=True)
class StopReport:
    """What a safe stop achieved: `confirmed` when every servo read back Torque Enable 0; `failures`
    lists each write or read-back that failed, per servo, in words."""

    confirmed: bool
    failures: tuple[str, ...] = ()


class JointGroup(Protocol):
    """The seam between the runtime and the hardware: m joints on one bus (after ros2_control's
    SystemInterface and ROBOTIS' dynamixel_hardware_interface).

    configure(): torque off, mode, delays, watchdog, each verified by reading back.
    enable(): the command set to the hold value (Goal PWM 0), then torque on.
    read() -> JointStates: one transaction (READ for m = 1, SYNC READ for m > 1).
    write(tau) -> JointCommand: one un-acknowledged transaction (WRITE, or SYNC WRITE).
    safe_stop() -> StopReport: never raises. close(): release the port.
    """

    ids: tuple[int, ...]

    def configure(self) -> None: ...

    def enable(self) -> None: ...

    def read(self) -> JointStates: ...

    def write(self, tau: np.ndarray) -> JointCommand: ...

    def safe_stop(self) -> StopReport: ...

    def close(self) -> None: ...
