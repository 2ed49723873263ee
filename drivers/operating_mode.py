"""Operating Mode (11) back as configure() found it, for servos whose settings ask (ServoSettings
restore_mode): identify switches a current-mode servo to PWM mode (16) for its duty experiments.

Operating Mode is EEPROM: the e-manual (X series and MX(2.0) "Operating Mode") writes it with Torque Enable 0
only, so the write is made only when Torque Enable reads back 0; a servo whose torque is not confirmed off
keeps PWM mode, and the failure is said. Switching the mode resets Goal PWM to PWM Limit on the servo
(e-manual), which the next configure() sets again anyway. Never raises: each failure is returned in words.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any


def restore_modes(bus: Any, slots: Sequence[Any]) -> list[str]:
    """Write each asking slot's found mode back (module docstring); the failures, in words."""
    failures: list[str] = []
    for s in slots:
        found, act = s.found_mode, s.act
        if not s.settings.restore_mode or found is None or act is None or found == act.operating_mode:
            continue
        try:
            bus.port.is_using = False
            if bus.read_register(s.id, s.table["torque_enable"]) != 0:
                failures.append(
                    f"servo ID {s.id}: torque not off: Operating Mode left at {act.operating_mode}"
                )
                continue
            bus.write_register(s.id, s.table["operating_mode"], found, ack=False)  # Status Return Level 1
            got = bus.read_register(s.id, s.table["operating_mode"])
        except Exception as exc:  # closing must go on whatever failed
            failures.append(f"servo ID {s.id}: Operating Mode := {found} failed: {exc}")
            continue
        if got != found:
            failures.append(f"servo ID {s.id}: Operating Mode := {found} read back {got}")
    return failures
