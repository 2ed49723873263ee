"""The emulator's port with a tap on the host's side of the wire, and an adapter that can be pulled out.

`TapPort` is `sim_backend.EmulatedPortHandler` unchanged, except that it keeps a copy of every packet the
host writes (`written`, as bytes, after the SDK has framed it) and can raise the emulator's own
`close_port` fault at a chosen packet: `unplug_before(k)` (packet k, counted from the call, is never
written) or `unplug_after(k)` (packet k reaches the servos, its reply can no longer be read). From then on
pyserial's SerialException comes out of every read, write and flush, as for a vanished USB adapter."""

from __future__ import annotations

from sim_backend import EmulatedPortHandler, EmulatorConfig, build_bus
from sim_backend.clock import Clock
from sim_backend.transport import EmulatedBus


class TapPort(EmulatedPortHandler):
    def __init__(self, bus: EmulatedBus) -> None:
        super().__init__(bus)
        self.written: list[bytes] = []
        self._before: int | None = None
        self._after: int | None = None
        self._count = 0

    def unplug_before(self, k: int) -> None:
        self._before, self._after, self._count = k, None, 0

    def unplug_after(self, k: int) -> None:
        self._before, self._after, self._count = None, k, 0

    def writePort(self, packet: list[int]) -> int:  # the SDK's name
        self._count += 1
        if self._count == self._before:
            self.bus.faults.close_port()
        n = int(super().writePort(packet))
        self.written.append(bytes(packet))
        if self._count == self._after:
            self.bus.faults.close_port()
        return n


def tapped(clock: Clock, ids: tuple[int, ...] = (1,), baud: int = 1_000_000, protocol: int = 2) -> TapPort:
    """A lock-step emulated bus (`ids` at `baud`, `protocol`) behind a `TapPort`."""
    emu = build_bus(EmulatorConfig(ids=ids, baud=baud, protocol=protocol), clock, wire_timing=False)
    return TapPort(emu)
