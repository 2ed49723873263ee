"""The safe stop of one servo, confirmed by reading back (MX-28(2.0) e-manual: Torque Enable (64), Goal
PWM (100), Bus Watchdog (98)).

Order: Goal PWM 0 and Torque Enable 0, then Torque Enable read back; the three are repeated every
`RETRY_GAP_S` until Torque Enable reads 0 or `confirm_s` (0.5 s by default) has passed on the injected
clock. The budget is time, not a count of tries: a host descheduled for a few ms (a loaded laptop) loses
a few replies, not the confirmation. "Unconfirmed" therefore means: the servo did not read back Torque
Enable 0 within `confirm_s`. Only once torque off is confirmed is the Bus Watchdog cleared, so that a
servo whose stop could not be confirmed keeps its watchdog, which stops the motor once the host is silent.
After a watchdog trip the servo ignores Goal writes until Bus Watchdog is written 0, so Goal PWM is
written 0 again after that, for the next torque-on. The SDK's busy flag is cleared before each
transaction: a stop may come in the middle of one.

A port that fails (an unplugged adapter: the OS reports an I/O error) ends the stop at once with one line:
nothing can reach the servo, and retrying would print the same error for every try. Nothing here raises:
each failure is appended to `failures` in words, a failure repeated on every try once with its count.
"""

from __future__ import annotations

import contextlib
import math
import time
from typing import Any

from drivers.control_table import ControlTable
from drivers.errors import PortError

CONFIRM_S = 0.5  # [s] how long the stop keeps trying to read back Torque Enable 0
RETRY_GAP_S = 0.01  # [s] between tries (a try that takes longer is followed at once)


class _Gone(Exception):
    """The port failed: nothing reaches the servo."""

    def __init__(self, exc: PortError) -> None:
        super().__init__(str(exc))
        self.exc = exc


def _write(bus: Any, sid: int, name: str, value: int, failures: list[str], fatal: bool = False) -> None:
    try:
        bus.port.is_using = False
        bus.write_register(sid, name, value, ack=False)
    except PortError as exc:
        if fatal:
            raise _Gone(exc) from None
        failures.append(f"servo ID {sid}: {name} := {value} failed: {exc}")
    except Exception as exc:  # a stop must go on whatever failed
        failures.append(f"servo ID {sid}: {name} := {value} failed: {exc}")


def _read(
    bus: Any, table: ControlTable, sid: int, name: str, failures: list[str], fatal: bool = False
) -> int | None:
    try:
        bus.port.is_using = False
        with contextlib.suppress(Exception):
            bus.port.clearPort()  # a late reply must not be taken for this read's
        return bus.read_register(sid, table[name])
    except PortError as exc:
        if fatal:
            raise _Gone(exc) from None
        failures.append(f"servo ID {sid}: reading back {name} failed: {exc}")
    except Exception as exc:
        failures.append(f"servo ID {sid}: reading back {name} failed: {exc}")
    return None


def _wait_until(clock: Any, t: float) -> None:
    """Sleep on the injected clock (a virtual clock jumps); a clock with `now()` only is real time."""
    sleep_until = getattr(clock, "sleep_until", None)
    if sleep_until is not None:
        sleep_until(t)
        return
    remaining = t - clock.now()
    if remaining > 0:
        time.sleep(remaining)


def _counted(messages: list[str]) -> list[str]:
    """Each distinct message once, in order of first appearance, with its count when it repeats."""
    counts: dict[str, int] = {}
    for m in messages:
        counts[m] = counts.get(m, 0) + 1
    return [m if n == 1 else f"{m} ({n} tries)" for m, n in counts.items()]


def gone_message(exc: PortError, watchdog_armed: bool) -> str:
    """The one line for a port that failed during the stop."""
    tail = (
        "its Bus Watchdog stops the motor once the host is silent"
        if watchdog_armed
        else "no Bus Watchdog is armed: switch the servo's power off"
    )
    return f"the adapter is gone ({exc}): torque off could not be sent nor confirmed; {tail}"


def _confirm(
    bus: Any, table: ControlTable, sid: int, failures: list[str], clock: Any, confirm_s: float
) -> int:
    """Torque off, read back, until it reads 0 or `confirm_s` has passed; the number of tries made, 0 if
    never confirmed. Raises `_Gone` when the port fails."""
    p2 = table.protocol == 2
    t0 = clock.now()
    tries = math.floor(confirm_s / RETRY_GAP_S + 1e-9) + 1  # a clock that never moves still ends
    log: list[str] = []
    for k in range(tries):
        _wait_until(clock, t0 + k * RETRY_GAP_S)
        if p2:
            _write(bus, sid, "goal_pwm", 0, log, fatal=True)
            if "goal_current" in table:  # current mode: no current demand either
                _write(bus, sid, "goal_current", 0, log, fatal=True)
        _write(bus, sid, "torque_enable", 0, log, fatal=True)
        got = _read(bus, table, sid, "torque_enable", log, fatal=True)
        if got == 0:
            failures.extend(_counted(log))
            return k + 1
        if got is not None:  # the write was lost on the way (it is never acknowledged): say so, retry
            log.append(f"servo ID {sid}: torque_enable read back {got}, not 0")
        if clock.now() - t0 >= confirm_s:
            break
    failures.extend(_counted(log))
    return 0


def stop_servo(
    bus: Any,
    table: ControlTable,
    sid: int,
    watchdog_armed: bool,
    failures: list[str],
    clock: Any,
    confirm_s: float = CONFIRM_S,
) -> bool:
    """Stop one servo (module docstring); True when Torque Enable read back 0 within `confirm_s` [s] of
    `clock` (an object with `now()`, and `sleep_until(t)` for virtual time)."""
    t0 = clock.now()
    try:
        confirmed = _confirm(bus, table, sid, failures, clock, confirm_s) > 0
    except _Gone as gone:
        failures.append(f"servo ID {sid}: {gone_message(gone.exc, watchdog_armed)}")
        return False
    if not confirmed:
        armed = (
            "its Bus Watchdog is left armed: it stops the motor once the host is silent"
            if watchdog_armed
            else "no Bus Watchdog is armed: switch the servo's power off"
        )
        failures.append(
            f"servo ID {sid}: torque off NOT confirmed: the servo did not read back Torque Enable 0 within "
            f"{clock.now() - t0:.2f} s (budget {confirm_s:g} s); {armed}"
        )
        return False
    if table.protocol == 2 and watchdog_armed:
        _write(bus, sid, "bus_watchdog", 0, failures)
        if _read(bus, table, sid, "goal_pwm", failures) != 0:
            _write(bus, sid, "goal_pwm", 0, failures)
    return True
