"""The DYNAMIXEL bus on dynamixel-sdk 4.1.0: open, ping, scan, read, write, reboot, typed errors.

What this adds to the SDK (facts file, "dynamixel-sdk 4.1.0"):
- any baud rate, 4.5 Mbps included (the SDK's whitelist lacks it; pyserial sets custom rates on Linux);
- a reply timeout from the baud rate and the adapter's latency timer instead of the SDK's fixed
  2 * 16 ms + 2 ms, so a lost reply costs ~2-3 ms instead of ~34 ms;
- the SDK's `is_using` busy flag is cleared after every failed transaction (else every later call
  returns COMM_PORT_BUSY);
- replies of the wrong length are rejected (a stale write acknowledgement otherwise passes as a READ
  reply with COMM_SUCCESS);
- results become typed exceptions (drivers.errors) whose messages say what to do.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import dynamixel_sdk as sdk
import serial

from drivers import latency as latency_mod
from drivers.control_table import MX28_P1, ControlTable, Register, model_name
from drivers.errors import (
    CommError,
    CommTimeout,
    CorruptReply,
    FirmwareUnsupported,
    PacketError,
    PortError,
    ProtocolTypeOne,
    ServoNotFound,
    UnsupportedServo,
)
from drivers.models import MODELS, P2_ANY, model_names
from drivers.ports import SerialPortHandler, port_error

try:  # a pty or adapter that vanished fails tcflush/tcdrain with termios.error, which is no OSError
    import termios

    _PORT_FAILURES: tuple[type[BaseException], ...] = (OSError, serial.SerialException, termios.error)
except ImportError:  # Windows
    _PORT_FAILURES = (OSError, serial.SerialException)

COMM_SUCCESS = sdk.COMM_SUCCESS
BROADCAST_ID = sdk.BROADCAST_ID
_SDK_UNCOUNTED_BYTES = 17  # 14 B instruction in flight + 3 B of a PING reply the SDK does not count
# Protocol 1.0 error-byte bits that are hardware alarms (voltage, overheating, overload); the others
# (angle limit, range, checksum, instruction) say the instruction was refused.
P1_ALARM_BITS = 0x01 | 0x04 | 0x20
UNKNOWN_LATENCY_MS = 16.0  # an FTDI adapter's default latency timer: assumed until measured
CALIBRATION_PINGS = 5
CALIBRATION_HEADROOM = 1.5  # the measured latency is scaled by this
CALIBRATION_MARGIN_MS = 100.0  # while measuring, wait long: the point is to learn how long replies take


@dataclass(frozen=True, slots=True)
class PingResult:
    servo_id: int
    model_number: int
    firmware: int | None
    protocol: int
    baudrate: int

    @property
    def model_name(self) -> str:
        return model_name(self.model_number) or f"unknown model {self.model_number}"


@dataclass(frozen=True, slots=True)
class Reply:
    """A decoded status packet: its parameter bytes and the error byte (Protocol 2.0: bit 7 is the
    hardware Alert, the low 7 bits the instruction error; Protocol 1.0: one bit per error)."""

    data: bytes
    error: int


class Bus:
    """One serial line with DYNAMIXELs on it, one protocol, one baud rate.

    Use `Bus.open(...)`. All methods raise typed errors (drivers.errors) and leave the port usable.
    """

    def __init__(
        self,
        port: Any,
        protocol: int,
        baudrate: int,
        latency_ms: float,
        margin_ms: float,
        owns_port: bool,
    ) -> None:
        self.port = port
        self.protocol = protocol
        self.packet = sdk.PacketHandler(float(protocol))
        self.baudrate = baudrate
        self.latency_ms = latency_ms
        self.margin_ms = margin_ms
        # False when nothing told us the adapter's latency (macOS, Windows, a non-FTDI adapter): then
        # `require` measures the round trip and sets `latency_ms` from it.
        self.latency_known = True
        self.round_trip_ms: float | None = None
        self._owns_port = owns_port
        self.name = str(port.getPortName())
        # names resolve in any shipped model's table (their addresses agree); device units per model are
        # the driver's business (drivers/servo.py keeps each servo's own table)
        self.table: ControlTable = P2_ANY if protocol == 2 else MX28_P1
        # The SDK calls port.setPacketTimeout(n_bytes) before each wait; route it through our formula.
        port.setPacketTimeout = self._set_packet_timeout

    # ---------------------------------------------------------------- opening and timing

    @classmethod
    def open(
        cls,
        port: str | sdk.PortHandler,
        baudrate: int,
        protocol: int = 2,
        latency_ms: float | None = None,
        margin_ms: float = 1.5,
    ) -> Bus:
        """Open `port` (a device path, or a PortHandler object used as given) at `baudrate`.

        latency_ms: the adapter's latency timer; None reads it from sysfs for a device path (1 ms for a pty,
        0 for a PortHandler object). Where it cannot be read (macOS, Windows, a non-FTDI adapter) the FTDI
        default of 16 ms is assumed until `require` has measured the round trip. margin_ms: slack added to
        every reply timeout for the servo's return delay and host scheduling."""
        name = port if isinstance(port, str) else str(port.getPortName())
        if protocol not in (1, 2):
            raise PortError(name, f"protocol {protocol} is not a DYNAMIXEL protocol", "use 1 or 2")
        if baudrate <= 0:
            raise PortError(name, f"baud rate {baudrate} is not positive", "use e.g. 57600 or 1000000")
        if isinstance(port, str):
            handler = SerialPortHandler(port)
            try:
                handler.setBaudRate(baudrate)
            except (OSError, serial.SerialException, ValueError) as exc:
                raise port_error(port, exc) from None
            known = True
            if latency_ms is None:
                measured = latency_mod.read_latency_timer(port)
                if measured is not None:
                    latency_ms = float(measured)
                elif latency_mod.is_pty(port):
                    latency_ms = 1.0  # no adapter; the emulator's own latency is 1 ms by default
                else:
                    latency_ms, known = UNKNOWN_LATENCY_MS, False
            bus = cls(handler, protocol, baudrate, latency_ms, margin_ms, owns_port=True)
            bus.latency_known = known
            return bus
        if not port.is_open:
            try:
                ok = port.setBaudRate(baudrate)
            except (OSError, serial.SerialException, ValueError) as exc:
                raise port_error(name, exc) from None
            if not ok:
                raise PortError(name, f"baud rate {baudrate} refused", "use another rate")
        elif port.getBaudRate() != baudrate:
            port.setBaudRate(baudrate)
        return cls(port, protocol, baudrate, float(latency_ms or 0.0), margin_ms, owns_port=False)

    def reply_timeout_ms(self, n_bytes: int) -> float:
        """Wire time of `n_bytes` at 10 bits/byte, plus twice the adapter latency (the instruction waits in
        the adapter on the way out, the reply on the way in), plus the margin."""
        return n_bytes * 10_000.0 / self.baudrate + 2.0 * self.latency_ms + self.margin_ms

    def _set_packet_timeout(self, packet_length: int) -> None:
        """The SDK's hook: it passes the reply's minimum length only (11 for a PING whose reply is 14 B) and
        starts the clock while its instruction (up to 14 B for PING/READ/REBOOT) is still on the wire."""
        self._arm_timeout(packet_length + _SDK_UNCOUNTED_BYTES)

    def _arm_timeout(self, n_bytes: int) -> None:
        """Start the reply timeout for `n_bytes` on the wire (instruction still in flight + reply)."""
        p = self.port
        p.packet_start_time = p.getCurrentTime()
        p.packet_timeout = self.reply_timeout_ms(n_bytes)

    def set_baudrate(self, baudrate: int) -> None:
        """Change the host side's baud rate (the servo's is changed with a WRITE of Baud Rate)."""
        try:
            ok = self.port.setBaudRate(baudrate)
        except (OSError, serial.SerialException, ValueError) as exc:
            raise port_error(self.name, exc) from None
        if ok is False:
            raise PortError(self.name, f"baud rate {baudrate} refused by the port", "use another rate")
        self.baudrate = baudrate

    def close(self) -> None:
        if self._owns_port and self.port.is_open:
            with contextlib.suppress(OSError):  # a vanished device (serial.SerialException is an OSError)
                self.port.closePort()

    def __enter__(self) -> Bus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---------------------------------------------------------------- raw transactions

    def comm_error(self, result: int, servo_id: int | None, what: str) -> CommError:
        """The error for the SDK's result code `result` of `what` (to `servo_id`), also for drivers.scan's
        raw exchanges; clears the SDK's busy flag."""
        self.port.is_using = False  # the SDK leaves it set on some failure paths
        if result == sdk.COMM_RX_TIMEOUT:
            return CommTimeout(servo_id, what, f"{self.baudrate} bps, protocol {self.protocol}")
        if result == sdk.COMM_RX_CORRUPT:
            return CorruptReply(servo_id, what)
        if result == sdk.COMM_PORT_BUSY:
            return PortError(self.name, "the SDK reports the port busy", "do not share a Bus between threads")
        return CommError(f"{what}: {self.packet.getTxRxResult(result)} (code {result})")

    def _tx(self, txpacket: list[int], what: str) -> None:
        """Send one instruction packet (the SDK frames it: header, byte stuffing, CRC or checksum)."""
        try:
            result = self.packet.txPacket(self.port, txpacket)
        except _PORT_FAILURES as exc:
            self.port.is_using = False
            raise PortError(self.name, f"writing failed ({exc})", "check the adapter and cable") from None
        if result != COMM_SUCCESS:  # busy, or a packet the SDK cannot frame: no reply is involved
            raise self.comm_error(result, None, what)

    def _packet(self, servo_id: int, instruction: int, params: Sequence[int]) -> list[int]:
        """An instruction packet for the SDK's txPacket, which fills in header, (stuffed) length and CRC
        or checksum: e-manual Protocol 2.0 [FF FF FD 00] ID LEN_L LEN_H INST PARAMS [CRC_L CRC_H] with
        LEN = params + 3; Protocol 1.0 [FF FF] ID LEN INST PARAMS [CHECKSUM] with LEN = params + 2."""
        if self.protocol == 2:
            n = len(params) + 3
            return [0, 0, 0, 0, servo_id, n & 0xFF, n >> 8, instruction, *params, 0, 0]
        return [0, 0, servo_id, len(params) + 2, instruction, *params, 0]

    def _addr(self, value: int) -> list[int]:
        """An address or a length in an instruction: 2 bytes little-endian (2.0), 1 byte (1.0)."""
        return [value & 0xFF, value >> 8] if self.protocol == 2 else [value]

    def _rx(
        self, servo_id: int, n_params: int, what: str, skip_stale: bool = False, refusal: bool = False
    ) -> Reply:
        """Receive `servo_id`'s status packet carrying `n_params` parameter bytes (timeout already set).
        skip_stale (Protocol 2.0): pass over packets of another length (a late reply to an earlier
        instruction) instead of rejecting them, and wait on for the right one. refusal: an instruction
        error in the error byte raises PacketError (the servo refused the instruction), before the length
        is checked: a refused READ may come back without its data (the emulator's does)."""
        pk, port = self.packet, self.port
        try:
            while True:
                if self.protocol == 2:
                    rx, result = pk.rxPacket(port, False)
                else:
                    rx, result = pk.rxPacket(port)
                if result != COMM_SUCCESS:
                    raise self.comm_error(result, servo_id, what)
                if rx[4 if self.protocol == 2 else 2] != servo_id:
                    continue
                if skip_stale and self.protocol == 2 and (rx[5] | (rx[6] << 8)) != n_params + 4:
                    continue
                break
        except _PORT_FAILURES as exc:
            raise PortError(self.name, f"reading failed ({exc})", "check the adapter and cable") from None
        finally:
            port.is_using = False
        # Protocol 2.0: FF FF FD 00 ID LEN_L LEN_H 55 ERR PARAMS CRC_L CRC_H, LEN = params + 4;
        # Protocol 1.0: FF FF ID LEN ERR PARAMS CHECKSUM, LEN = params + 2 (e-manual Status Packet)
        p2 = self.protocol == 2
        n = (rx[5] | (rx[6] << 8)) - 4 if p2 else rx[3] - 2
        error = rx[8] if p2 else rx[4]
        if refusal and self._refused(error):
            raise PacketError(servo_id, what, self._refused(error), self.protocol)
        if n != n_params:
            raise CorruptReply(servo_id, what, f"{n} parameter bytes, expected {n_params}")
        start = 9 if p2 else 5
        return Reply(bytes(rx[start : start + n_params]), error)

    def _refused(self, error: int) -> int:
        """The instruction-error part of a status packet's error byte, 0 when the instruction was executed:
        Protocol 2.0 its low 7 bits (bit 7 is the hardware Alert); Protocol 1.0 every bit but the alarms
        (voltage, overheating, overload), which report the servo's state, not this instruction."""
        return error & 0x7F if self.protocol == 2 else error & ~P1_ALARM_BITS

    def read_packet(self, servo_id: int, address: int, length: int) -> list[int]:
        """A READ instruction packet ready for `transact_read` (build once, reuse every cycle)."""
        return self._packet(servo_id, sdk.INST_READ, [*self._addr(address), *self._addr(length)])

    def transact_read(
        self, template: list[int], servo_id: int, length: int, what: str = "READ", refusal: bool = False
    ) -> Reply:
        """One READ round trip from a prepared packet; the reply is length-checked, errors are not (unless
        `refusal`: see `_rx`)."""
        self._tx(list(template), what)
        self._arm_timeout(len(template) + length + (11 if self.protocol == 2 else 6))
        return self._rx(servo_id, length, what, refusal=refusal)

    def read(self, servo_id: int, address: int, length: int, what: str | None = None) -> Reply:
        """READ `length` bytes at `address`; raises on comm errors and instruction errors. A hardware alarm
        (the P2 Alert bit, the P1 alarm bits) does not raise: the data are valid; `reply.error` has it."""
        what = what or f"READ {address}+{length}"
        pkt = self.read_packet(servo_id, address, length)
        return self.transact_read(pkt, servo_id, length, what, refusal=True)

    def read_register(self, servo_id: int, reg: Register | str, retries: int = 2) -> int:
        """A register's signed device value. Not for the 1 kHz path: a lost or corrupt reply is retried
        `retries` times (a late reply to the first attempt then answers the retry with the same data)."""
        r = self.table[reg] if isinstance(reg, str) else reg
        for _ in range(retries):  # the last attempt's failure is raised
            with contextlib.suppress(CommTimeout, CorruptReply):
                return self._value(servo_id, r)
        return self._value(servo_id, r)

    def _value(self, servo_id: int, r: Register) -> int:
        reply = self.read(servo_id, r.address, r.size, f"READ {r.name}")
        return r.decode(r.from_bytes(reply.data, r.address))

    def write(
        self, servo_id: int, address: int, data: Sequence[int], ack: bool = True, what: str = ""
    ) -> None:
        """WRITE `data` at `address`. ack=False sends it without waiting (the servo must not answer:
        Status Return Level 1, or the broadcast ID), one packet on the wire and no round trip."""
        what = what or f"WRITE {address}"
        tx = self._packet(servo_id, sdk.INST_WRITE, [*self._addr(address), *data])
        self._tx(tx, what)
        if not ack or servo_id == BROADCAST_ID:
            self.port.is_using = False
            return
        self._arm_timeout(len(tx) + (11 if self.protocol == 2 else 6))
        self._rx(servo_id, 0, what, refusal=True)

    def write_register(self, servo_id: int, reg: Register | str, value: int, ack: bool = True) -> None:
        r = self.table[reg] if isinstance(reg, str) else reg
        try:
            data = r.to_bytes(value)
        except ValueError as exc:
            raise CommError(f"servo ID {servo_id}: {exc}") from None
        self.write(servo_id, r.address, data, ack, f"WRITE {r.name} = {value}")

    def sync_write(self, address: int, length: int, per_id: Sequence[tuple[int, Sequence[int]]]) -> None:
        """SYNC WRITE (Protocol 2.0, broadcast, never acknowledged): one packet for all servos."""
        param = [*self._addr(address), *self._addr(length)]
        for sid, data in per_id:
            param.append(sid)
            param.extend(data)
        self._tx(self._packet(BROADCAST_ID, sdk.INST_SYNC_WRITE, param), "SYNC WRITE")
        self.port.is_using = False

    def sync_read_send(self, address: int, length: int, ids: Sequence[int]) -> None:
        """Send a SYNC READ (Protocol 2.0); collect each reply with `sync_read_receive`."""
        tx = self._packet(BROADCAST_ID, sdk.INST_SYNC_READ, [*self._addr(address), *self._addr(length), *ids])
        self._tx(tx, "SYNC READ")
        self._arm_timeout(len(tx) + (11 + length) * len(ids))

    def sync_read_receive(self, servo_id: int, length: int) -> Reply:
        return self._rx(servo_id, length, "SYNC READ")

    # ---------------------------------------------------------------- servo-level operations

    def ping(self, servo_id: int) -> int | None:
        """Model number of `servo_id`, or None when nothing answers. A corrupt reply raises. On Protocol 2.0
        the reply must carry 3 bytes (model, firmware): the SDK's ping would take a late READ reply for it."""
        if self.protocol == 2:
            self._tx(self._packet(servo_id, sdk.INST_PING, []), "PING")
            self._arm_timeout(10 + 14)
            try:
                reply = self._rx(servo_id, 3, "PING", skip_stale=True)
            except CommTimeout:
                return None
            return reply.data[0] | (reply.data[1] << 8)
        try:
            model, result, _error = self.packet.ping(self.port, servo_id)
        except _PORT_FAILURES as exc:
            self.port.is_using = False
            raise PortError(self.name, f"ping failed ({exc})", "check the adapter and cable") from None
        self.port.is_using = False
        if result == sdk.COMM_RX_TIMEOUT:
            return None
        if result != COMM_SUCCESS:
            raise self.comm_error(result, servo_id, "PING")
        return int(model)

    def ping_info(self, servo_id: int) -> PingResult | None:
        model = self.ping(servo_id)
        if model is None:
            return None
        firmware: int | None
        address = 6 if self.protocol == 2 else 2
        try:
            firmware = self.read(servo_id, address, 1).data[0]  # Firmware Version
        except CommError:  # optional: the servo was found
            firmware = None
        return PingResult(servo_id, model, firmware, self.protocol, self.baudrate)

    def require(self, servo_id: int) -> int:
        """Model number of `servo_id`. When it does not answer Protocol 2.0, a Protocol 1.0 ping at the same
        baud rate tells a 1.0-firmware MX-28 (`FirmwareUnsupported`, with the fix) from an absent servo
        (`ServoNotFound`). Where the adapter latency is unknown, the round trip is measured here."""
        margin = self.margin_ms
        if not self.latency_known:
            self.margin_ms = max(margin, CALIBRATION_MARGIN_MS)
        try:
            model = self.ping(servo_id)
            if model is None and self.protocol == 2:
                self.probe_protocol1(servo_id)
        finally:
            self.margin_ms = margin
        if model is None:
            raise ServoNotFound(self.name, servo_id, self.baudrate, self.protocol)
        if not self.latency_known:
            self.calibrate(servo_id)
        return model

    def probe_protocol1(self, servo_id: int) -> None:
        """Raise if `servo_id` answers a Protocol 1.0 ping (the SDK's: PING, then READ Model Number)."""
        try:
            model, result, _error = sdk.PacketHandler(1.0).ping(self.port, servo_id)
        except (OSError, serial.SerialException):
            return
        finally:
            self.port.is_using = False
        if result != COMM_SUCCESS:
            return
        if int(model) == MX28_P1.model_number:
            raise FirmwareUnsupported(servo_id, found_by_probe=True)  # model 29
        if int(model) in MODELS:  # a 2.0 firmware with Protocol Type 1
            raise ProtocolTypeOne(servo_id, int(model), on_2_0_bus=True)
        raise UnsupportedServo(servo_id, int(model), model_name(int(model)), model_names())

    def calibrate(self, servo_id: int, pings: int = CALIBRATION_PINGS) -> float:
        """Measure the PING round trip (the slowest of `pings`) and set `latency_ms` so that every reply
        timeout covers it: timeout(n) = wire(n) + 2 latency + margin, with 2 latency = 1.5 (rtt - wire(PING)).
        Returns the round trip [ms]. Host time (time.perf_counter): this is about the real adapter."""
        margin = self.margin_ms
        self.margin_ms = max(margin, CALIBRATION_MARGIN_MS)
        rtts: list[float] = []
        try:
            for _ in range(pings):
                t0 = time.perf_counter()
                if self.ping(servo_id) is not None:
                    rtts.append((time.perf_counter() - t0) * 1e3)
        finally:
            self.margin_ms = margin
        if not rtts:
            raise CommTimeout(servo_id, "PING (measuring the round trip)", f"{pings} tries")
        rtt = max(rtts)
        wire = (14 + 14) * 10_000.0 / self.baudrate
        # An adapter's latency timer flushes at its own tick: a few pings may not see the worst phase.
        self.latency_ms = CALIBRATION_HEADROOM * max(0.0, rtt - wire) / 2.0
        self.round_trip_ms = rtt
        self.latency_known = True
        return rtt

    def hardware_error_status(self, servo_id: int) -> int:
        """Hardware Error Status (addr 70, Protocol 2.0); reading it does not clear it (only REBOOT does)."""
        return self.read(servo_id, 70, 1, "READ hardware_error_status").data[0]

    def reboot(self, servo_id: int, wait_s: float = 2.0) -> None:
        """REBOOT (Protocol 2.0 instruction 0x08): clears a hardware error; RAM returns to defaults
        (Status Return Level 2, Torque Enable 0). Waits until the servo answers a ping again."""
        if self.protocol != 2:
            raise CommError("REBOOT exists in Protocol 2.0 only: power-cycle a Protocol 1.0 servo instead")
        try:
            result, _error = self.packet.reboot(self.port, servo_id)
        finally:
            self.port.is_using = False
        if result not in (COMM_SUCCESS, sdk.COMM_RX_TIMEOUT):
            raise self.comm_error(result, servo_id, "REBOOT")
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline:
            if self.ping(servo_id) is not None:
                return
            time.sleep(0.01)
        raise CommTimeout(servo_id, "PING after REBOOT", f"{wait_s:.1f} s")
