"""Fixtures: an emulated bus in lock step with the real dynamixel_sdk driving it."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import pytest
from dynamixel_sdk import PacketHandler

from hil.clock import VirtualClock
from sim_backend.physics import PhysicsParams
from sim_backend.transport import EmulatedBus, EmulatedPortHandler, EmulatorConfig, build_bus


@dataclass
class Rig:
    clock: VirtualClock
    bus: EmulatedBus
    port: EmulatedPortHandler
    ph: object  # Protocol1PacketHandler | Protocol2PacketHandler

    def run(self, seconds: float, dt: float = 1e-3) -> None:
        """Advance virtual time with the physics integrated every `dt` (no packets)."""
        n = round(seconds / dt)
        for _ in range(n):
            self.clock.advance(dt)
            self.bus.tick()


@pytest.fixture
def make_rig() -> Callable[..., Rig]:
    def make(
        ids: tuple[int, ...] = (1,),
        protocol: int = 2,
        baud: int = 57600,
        plant: PhysicsParams | None = None,
        **kw: object,
    ) -> Rig:
        clock = VirtualClock()
        cfg = EmulatorConfig(ids=ids, protocol=protocol, baud=baud, plant=plant or PhysicsParams(), **kw)
        bus = build_bus(cfg, clock, wire_timing=False)
        port = EmulatedPortHandler(bus)
        assert port.openPort()
        assert port.setBaudRate(baud)
        return Rig(clock, bus, port, PacketHandler(float(protocol)))

    return make
