"""Typed driver errors. Each message says what happened and what to do about it.

Errors a user can fix at the bench (port missing or busy, no servo, wrong baud rate, 1.0 firmware,
a setting that does not stick) derive from `BenchError`, which the CLI prints as one line with exit 2
(the driver knows nothing of the application above it: docs/architecture.md). Errors that arise
mid-run (lost replies, hardware alarms) derive from `DriverError` as well, so the loop can catch every
driver failure with one `except DriverError`.
"""

from __future__ import annotations

# Hardware Error Status (addr 70) bits, MX-28(2.0) e-manual "Hardware Error Status".
HARDWARE_ERROR_BITS: dict[int, tuple[str, str]] = {
    0: ("input voltage error", "check the supply: it must stay inside the Min/Max Voltage Limit (9.5-16 V)"),
    2: ("overheating", "let the servo cool down and reduce the duty (or the load)"),
    3: ("motor encoder error", "the magnetic encoder failed: contact ROBOTIS service"),
    4: ("electrical shock", "check the wiring and the supply for shorts; the motor driver tripped"),
    5: (
        "overload",
        "the load exceeded the servo's torque for too long: reduce the load or the commanded torque",
    ),
}

# Protocol 1.0 status-packet error byte, MX-28 (1.0) e-manual "Status Packet".
P1_ERROR_BITS: dict[int, str] = {
    0: "input voltage error",
    1: "angle limit error",
    2: "overheating",
    3: "range error",
    4: "checksum error",
    5: "overload",
    6: "instruction error",
}

# Protocol 2.0 status-packet error field (low 7 bits), Protocol 2.0 e-manual "Status Packet".
P2_PACKET_ERRORS: dict[int, str] = {
    1: "result fail",
    2: "instruction error",
    3: "CRC error",
    4: "data range error",
    5: "data length error",
    6: "data limit error",
    7: "access error",
}


def decode_hardware_error(bits: int) -> list[str]:
    """Names of the set bits of Hardware Error Status (addr 70), lowest bit first."""
    names = [name for bit, (name, _fix) in HARDWARE_ERROR_BITS.items() if bits & (1 << bit)]
    unknown = bits & ~sum(1 << b for b in HARDWARE_ERROR_BITS) & 0xFF
    if unknown:
        names.append(f"unknown bits 0x{unknown:02X}")
    return names


def decode_p1_error(bits: int) -> list[str]:
    """Names of the set bits of a Protocol 1.0 status packet's error byte."""
    return [name for bit, name in P1_ERROR_BITS.items() if bits & (1 << bit)]


class DriverError(Exception):
    """Any failure of the servo driver."""


class BenchError(DriverError):
    """A failure the user can fix at the bench; its message says what to do. The CLI prints it as one
    line and exits 2."""

    exit_code = 2


class CommError(BenchError):
    """Communication failed (beyond the configured tolerance, if any)."""


class PortNotChosen(BenchError):
    """`--port` was omitted and there is not exactly one U2D2 to use."""


class PortError(CommError):
    """The serial port cannot be opened or configured."""

    def __init__(self, port: str, reason: str, fix: str) -> None:
        self.port = port
        super().__init__(f"port {port}: {reason}: {fix}")


class CommTimeout(CommError):
    """No status packet arrived within the reply timeout."""

    def __init__(self, servo_id: int | None, what: str, detail: str = "") -> None:
        self.servo_id = servo_id
        who = f"servo ID {servo_id}" if servo_id is not None else "the bus"
        extra = f" ({detail})" if detail else ""
        super().__init__(
            f"no reply from {who} to {what}{extra}: check power and cabling, and that baud rate and "
            f"protocol match the servo (`tbg-hil scan --port P` finds them)"
        )


class CorruptReply(CommError):
    """A status packet arrived but failed its CRC/checksum or had the wrong length."""

    def __init__(self, servo_id: int | None, what: str, detail: str = "") -> None:
        self.servo_id = servo_id
        who = f"servo ID {servo_id}" if servo_id is not None else "the bus"
        extra = f" ({detail})" if detail else ""
        super().__init__(
            f"corrupt reply from {who} to {what}{extra}: check the cable and termination, lower the baud "
            f"rate, and make sure no other program uses the port"
        )


class PacketError(CommError):
    """The servo answered with an error in its status packet (instruction refused)."""

    def __init__(self, servo_id: int, what: str, code: int, protocol: int = 2) -> None:
        self.servo_id = servo_id
        self.code = code
        # the two protocols' error bytes mean different things: 2.0 a number (low 7 bits), 1.0 one bit each
        if protocol == 1:
            name = ", ".join(decode_p1_error(code)) or f"error 0x{code:02X}"
            table = "MX-28 (1.0)"
        else:
            name = P2_PACKET_ERRORS.get(code & 0x7F, f"error 0x{code:02X}")
            table = "MX-28(2.0)"
        super().__init__(
            f"servo ID {servo_id} refused {what}: {name}; check the value against the {table} "
            f"control table (EEPROM registers need torque off)"
        )


class HardwareError(BenchError):
    """The servo reports a hardware alarm (its torque is off until a reboot)."""

    def __init__(self, servo_id: int, bits: int, protocol: int = 2) -> None:
        self.servo_id = servo_id
        self.bits = bits
        if protocol == 1:
            names = decode_p1_error(bits) or [f"bits 0x{bits:02X}"]
            fix = "remove the cause, then power-cycle the servo"
        else:
            names = decode_hardware_error(bits) or [f"bits 0x{bits:02X}"]
            fixes = [fix for bit, (_n, fix) in HARDWARE_ERROR_BITS.items() if bits & (1 << bit)]
            fix = "; ".join(fixes) + f"; then clear it with `tbg-hil reboot --id {servo_id}` (or power-cycle)"
        self.reasons = tuple(names)
        super().__init__(f"servo ID {servo_id} hardware error: {', '.join(names)}: {fix}")


class WatchdogTripped(BenchError):
    """The servo's Bus Watchdog expired: the host went silent for longer than the watchdog period."""

    def __init__(self, servo_id: int, gap_s: float | None = None, watchdog_s: float | None = None) -> None:
        self.servo_id = servo_id
        self.gap_s = gap_s
        self.watchdog_s = watchdog_s
        self.guess = ""  # the "held up on the way" inference, which a caller with a clock may refute
        if gap_s is not None and watchdog_s is not None and gap_s < watchdog_s:
            # the host kept its rhythm, so the silence happened on the way: say so rather than blame the loop
            why = (
                f" (this host's last packet went out {gap_s * 1e3:.0f} ms before, under the "
                f"{watchdog_s * 1e3:.0f} ms watchdog, so packets were held up on the way: a stalled USB "
                f"adapter, a loaded machine or an emulator process that did not run)"
            )
            self.guess = why
        elif gap_s is not None:
            why = f" (host silent for {gap_s * 1e3:.0f} ms: the control loop missed its deadlines)"
        else:
            why = ""
        super().__init__(
            f"servo ID {servo_id} bus watchdog tripped{why}: the servo stopped. Check the cable and the "
            f"machine's load, then reconfigure to clear it (Bus Watchdog := 0)"
        )


def rate_text(baud: int) -> str:
    """3000000 -> '3 Mbps', 57600 -> '57600 bps'."""
    return f"{baud // 1_000_000} Mbps" if baud % 1_000_000 == 0 else f"{baud} bps"


class ServoNotFound(BenchError):
    """No servo answers at the given ID/baud rate/protocol."""

    def __init__(
        self, port: str, servo_id: int | None, baudrate: int, protocol: int, hint: str | None = None
    ) -> None:
        self.servo_id = servo_id
        self.baudrate = baudrate
        who = f"servo ID {servo_id}" if servo_id is not None else "any servo"
        if hint is not None:  # where it was looked for, and what to do, said by the caller
            where = f"{port} at {rate_text(baudrate)}, protocol {protocol}"
            super().__init__(f"{who} not found on {where}; {hint}")
            return
        super().__init__(
            f"{who} not found on {port} at {baudrate} bps, protocol {protocol}: check power (the LED "
            f"blinks at power-up), the cable, and run `tbg-hil scan --port {port}` to find ID, baud rate "
            f"and protocol"
        )


class UnsupportedServo(BenchError):
    """The model number is none of the shipped models (drivers/models/*.toml)."""

    def __init__(self, servo_id: int, model_number: int, name: str | None, shipped: tuple[str, ...]) -> None:
        self.servo_id = servo_id
        self.model_number = model_number
        known = f" ({name})" if name else " (not a known DYNAMIXEL model)"
        super().__init__(
            f"servo ID {servo_id} is model number {model_number}{known}: this driver drives "
            f"{', '.join(sorted(shipped))} (and reads the MX-28 on 1.0 firmware, model 29); a new "
            f"model needs its description in drivers/models/"
        )


class ModelMismatch(BenchError):
    """The servo's Model Number is not the model the configuration names for it."""

    def __init__(self, servo_id: int, expected: str, found: str, model_number: int) -> None:
        self.servo_id = servo_id
        self.expected = expected
        self.found = found
        super().__init__(
            f"servo ID {servo_id} is a {found} (model number {model_number}), but the configuration says "
            f"{expected!r}: fix the joint's `model` key (or remove it to accept what is found), or connect "
            f"the {expected}"
        )


class ProtocolTypeOne(BenchError):
    """An MX-28(2.0) whose Protocol Type (13) is 1: it answers Protocol 1.0 but keeps its 2.0 control
    table, so it can be driven neither as a 1.0 servo (other addresses) nor on a 2.0 bus (it is silent)."""

    def __init__(self, servo_id: int, model_number: int, on_2_0_bus: bool) -> None:
        self.servo_id = servo_id
        self.model_number = model_number
        where = (
            ": it is silent to Protocol 2.0 and answered a Protocol 1.0 ping"
            if on_2_0_bus
            else ": its 2.0 control table cannot be read as a 1.0 one"
        )
        super().__init__(
            f"servo ID {servo_id} is an MX-28(2.0) (model {model_number}) set to Protocol 1.0 (Protocol "
            f"Type (13) = 1){where}; set Protocol Type to 2 with DYNAMIXEL Wizard 2.0 and use protocol 2"
        )


class FirmwareUnsupported(BenchError):
    """An MX-28 with the Protocol 1.0 firmware: it has no PWM mode, so no torque control."""

    def __init__(self, servo_id: int, model_number: int = 29, found_by_probe: bool = False) -> None:
        self.servo_id = servo_id
        self.model_number = model_number
        # found_by_probe: it did not answer Protocol 2.0 and did answer a Protocol 1.0 ping
        tail = (
            ": it answers Protocol 1.0 only, so a 2.0 ping finds nothing"
            if found_by_probe
            else "; state reads work meanwhile"
        )
        super().__init__(
            f"servo ID {servo_id} runs the MX-28 Protocol 1.0 firmware (model {model_number}), which has no "
            f"PWM mode: torque control needs the 2.0 firmware. Install it with DYNAMIXEL Wizard 2.0 "
            f"(Tools > Firmware Recovery, select MX-28(2.0)){tail}"
        )


class ConfigMismatch(BenchError):
    """A register read back a different value than the one written."""

    def __init__(self, servo_id: int, register: str, wanted: int, read_back: int) -> None:
        self.servo_id = servo_id
        self.register = register
        self.wanted = wanted
        self.read_back = read_back
        super().__init__(
            f"servo ID {servo_id}: {register} read back {read_back} after writing {wanted}: the write did "
            f"not stick; EEPROM registers need torque off; check the value range, then retry"
        )


class ServoReset(BenchError):
    """The servo lost its RAM settings while armed (a brown-out or a reset): its torque is off."""

    def __init__(self, servo_id: int) -> None:
        self.servo_id = servo_id
        super().__init__(
            f"servo ID {servo_id} reset itself while armed (its Bus Watchdog reads 0 again; a brown-out "
            f"or a reboot): torque is off; check the supply under load (>= 11 V) and its wiring, then rerun"
        )


class TorqueSwitchedOff(BenchError):
    """Torque Enable reads 0 on a servo this host armed, without a hardware error, a watchdog trip or a
    reset: something else on the bus wrote Torque Enable 0."""

    def __init__(self, servo_id: int) -> None:
        self.servo_id = servo_id
        super().__init__(
            f"servo ID {servo_id}: torque switched off by another client (Torque Enable reads 0 while "
            f"armed): another program on this bus (a second tbg-hil, Dynamixel Wizard, a ROS node) or a "
            f"controller wired to it wrote Torque Enable 0; close it and run again"
        )
