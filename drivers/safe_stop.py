"""The safe stop of one servo, confirmed by reading back (MX-28(2.0) e-manual: Torque Enable (64), Goal
PWM (100), Bus Watchdog (98)).

Order: Goal PWM 0 and Torque Enable 0, then Torque Enable read back, tried `attempts` times; only once
torque off is confirmed is the Bus Watchdog cleared, so that a servo whose stop could not be confirmed
keeps its watchdog, which stops the motor once the host is silent. After a watchdog trip the servo
ignores Goal writes until Bus Watchdog is written 0, so Goal PWM is written 0 again after that, for the
next torque-on. The SDK's busy flag is cleared before each transaction: a stop may come in the middle of
one. Nothing here raises: each failure is appended to `failures` in words.
"""

from __future__ import annotations

import contextlib
from typing import Any

from drivers.control_table import ControlTable


def _write(bus: Any, sid: int, name: str, value: int, failures: list[str]) -> None:
    try:
        bus.port.is_using = False
        bus.write_register(sid, name, value, ack=False)
    except Exception as exc:  # a stop must go on whatever failed
        failures.append(f"servo ID {sid}: {name} := {value} failed: {exc}")


def _read(bus: Any, table: ControlTable, sid: int, name: str, failures: list[str]) -> int | None:
    try:
        bus.port.is_using = False
        with contextlib.suppress(Exception):
            bus.port.clearPort()  # a late reply must not be taken for this read's
        return bus.read_register(sid, table[name])
    except Exception as exc:
        failures.append(f"servo ID {sid}: reading back {name} failed: {exc}")
        return None


def stop_servo(
    bus: Any, table: ControlTable, sid: int, attempts: int, watchdog_armed: bool, failures: list[str]
) -> bool:
    """Stop one servo (module docstring); True when Torque Enable read back 0."""
    p2 = table.protocol == 2
    for attempt in range(1, attempts + 1):
        if p2:
            _write(bus, sid, "goal_pwm", 0, failures)
            if "goal_current" in table:  # current mode: no current demand either
                _write(bus, sid, "goal_current", 0, failures)
        _write(bus, sid, "torque_enable", 0, failures)
        got = _read(bus, table, sid, "torque_enable", failures)
        if got == 0:
            break
        if got is not None:  # the write was lost on the way (it is never acknowledged): say so, retry
            failures.append(f"servo ID {sid}: attempt {attempt}: torque_enable read back {got}, not 0")
    else:  # no attempt read back 0
        failures.append(
            f"servo ID {sid}: torque off NOT confirmed after {attempts} attempts; its Bus Watchdog is left "
            "armed: it stops the motor once the host is silent"
        )
        return False
    if p2 and watchdog_armed:
        _write(bus, sid, "bus_watchdog", 0, failures)
        if _read(bus, table, sid, "goal_pwm", failures) != 0:
            _write(bus, sid, "goal_pwm", 0, failures)
    return True
