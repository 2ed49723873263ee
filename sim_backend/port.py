"""The in-process serial port over an `EmulatedBus`: `EmulatedPortHandler` is the
`dynamixel_sdk.PortHandler` that PacketHandler and the Group classes drive unchanged, `EmulatedSerial`
the pyserial subset under it (sim_backend.transport's module docstring: lock step and real time)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import serial
from dynamixel_sdk import PortHandler

if TYPE_CHECKING:
    from sim_backend.transport import EmulatedBus

__all__ = ["EmulatedPortHandler", "EmulatedSerial"]


class EmulatedSerial:
    """The serial-port object under `EmulatedPortHandler.ser` (the subset of pyserial the SDK uses)."""

    def __init__(self, bus: EmulatedBus, port: str, baudrate: int) -> None:
        self.bus = bus
        self.port = port
        self.baudrate = baudrate
        self.is_open = True
        self.timeout = 0

    def _check(self) -> None:
        if not self.is_open or self.bus.faults.port_closed:
            raise serial.SerialException("Attempting to use a port that is not open")

    def write(self, data: bytes | bytearray | list[int]) -> int:
        self._check()
        raw = bytes(data)
        self.bus.receive(raw, self.baudrate)
        return len(raw)

    def read(self, size: int = 1) -> bytes:
        self._check()
        return self.bus.take(size, baud=self.baudrate)

    @property
    def in_waiting(self) -> int:
        self._check()
        return self.bus.in_waiting()

    def reset_input_buffer(self) -> None:
        self._check()
        self.bus.discard_readable()

    def reset_output_buffer(self) -> None:
        self._check()

    def flush(self) -> None:
        self._check()

    def close(self) -> None:
        self.is_open = False


class EmulatedPortHandler(PortHandler):
    """A `dynamixel_sdk.PortHandler` over an `EmulatedBus`; PacketHandler and the Group classes use it
    unchanged. Any baud rate is accepted (4.5 Mbps too, which the stock whitelist lacks)."""

    def __init__(self, bus: EmulatedBus, port_name: str = "emu://bus0") -> None:
        super().__init__(port_name)
        self.bus = bus
        self.baudrate = 57600

    def getCFlagBaud(self, baudrate: int) -> int:
        return int(baudrate) if int(baudrate) > 0 else -1

    def setupPort(self, cflag_baud: int) -> bool:
        if self.is_open:
            self.closePort()
        self.ser = EmulatedSerial(self.bus, self.port_name, int(self.baudrate))
        self.is_open = True
        self.tx_time_per_byte = (1000.0 / self.baudrate) * 10.0
        return True

    def isPacketTimeout(self) -> bool:
        if self.bus.wire_timing:
            return bool(super().isPacketTimeout())
        if self.ser is None or self.ser.in_waiting == 0:
            self.packet_timeout = 0
            return True
        return False
