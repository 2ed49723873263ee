"""The servo emulator: MX-28 firmware, Dynamixel Protocol 2.0/1.0 framing, physics, bus and ports.

Entry points: `EmulatorConfig` + `build_bus(config, clock)` for an `EmulatedBus`,
`EmulatedPortHandler(bus)` for dynamixel_sdk in-process, `tbg-hil emulate` for a pseudo-terminal.
Names are imported lazily so that `import sim_backend.physics` stays light.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "EmulatorConfig": "sim_backend.transport",
    "EmulatedBus": "sim_backend.transport",
    "EmulatedPortHandler": "sim_backend.transport",
    "build_bus": "sim_backend.transport",
    "EmulatedServo": "sim_backend.servo",
    "ServoTrueState": "sim_backend.servo",
    "FaultConfig": "sim_backend.faults",
    "FaultInjector": "sim_backend.faults",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'sim_backend' has no attribute {name!r}")
