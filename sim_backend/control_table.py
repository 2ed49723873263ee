"""The emulator's own copy of the MX-28 control tables (e-manual "MX-28(2.0)" and "MX-28" pages).

Deliberately written independently of `drivers/control_table.py`: the driver's table and this one check
each other in the end-to-end tests. Every register has its address, size, access, area (EEPROM below
address 64 on 2.0 / 24 on 1.0), power-up default and static range. Ranges that depend on other registers
(Goal PWM within PWM Limit, Goal Position within the position limits, ...) are checked by the firmware in
`sim_backend.servo`, which answers those with the Data Limit error.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Register:
    name: str
    addr: int
    size: int
    access: str  # "R" or "RW"
    default: int  # power-up value; computed registers start at 0 and are refreshed by the firmware
    lo: int
    hi: int
    signed: bool = False

    @property
    def writable(self) -> bool:
        return self.access == "RW"


@dataclass(frozen=True)
class ControlTable:
    protocol: int
    model_number: int
    eeprom_end: int  # first RAM address
    size: int  # bytes of memory the emulator holds (reads past it are access errors)
    registers: tuple[Register, ...]
    # the values Operating Mode (11) takes (MX-28(2.0): 1, 3, 4, 16); others answer Data Range Error
    operating_modes: tuple[int, ...] = (1, 3, 4, 16)
    # (first Indirect Address register, first Indirect Data byte, count) per bank (2.0 tables)
    indirect_banks: tuple[tuple[int, int, int], ...] = ((168, 224, 28), (578, 634, 28))

    def __post_init__(self) -> None:
        by_name = {r.name: r for r in self.registers}
        by_addr: dict[int, Register] = {}
        for r in self.registers:
            for a in range(r.addr, r.addr + r.size):
                by_addr[a] = r
        object.__setattr__(self, "_by_name", by_name)
        object.__setattr__(self, "_by_addr", by_addr)

    def __getitem__(self, name: str) -> Register:
        return self._by_name[name]  # type: ignore[attr-defined]

    def __contains__(self, name: object) -> bool:
        return name in self._by_name  # type: ignore[attr-defined]

    def at(self, addr: int) -> Register | None:
        """The register that covers byte `addr`, or None for a reserved byte."""
        return self._by_addr.get(addr)  # type: ignore[attr-defined]

    def defaults(self) -> bytearray:
        mem = bytearray(self.size)
        for r in self.registers:
            mem[r.addr : r.addr + r.size] = (r.default & ((1 << (8 * r.size)) - 1)).to_bytes(r.size, "little")
        return mem


_I32 = (-(2**31), 2**31 - 1)

# e-manual MX-28(2.0) "Indirect Address, Indirect Data": an Indirect Address may name any RAM byte 64..661;
# its power-up value is the address of its own Indirect Data byte.
INDIRECT_TARGETS = (64, 661)


def _indirect_bank(first: int, addr0: int, data0: int, n: int) -> tuple[Register, ...]:
    """Indirect Address `first`..`first+n-1` (2 bytes each from `addr0`) and their Indirect Data bytes."""
    regs = []
    for k in range(n):
        regs.append(
            Register(f"Indirect Address {first + k}", addr0 + 2 * k, 2, "RW", data0 + k, *INDIRECT_TARGETS)
        )
    for k in range(n):
        regs.append(Register(f"Indirect Data {first + k}", data0 + k, 1, "RW", 0, 0, 255))
    return tuple(regs)


# (first Indirect Address register, first Indirect Data byte, count) of each bank, e-manual MX-28(2.0).
INDIRECT_BANKS_P2 = ((168, 224, 28), (578, 634, 28))

# MX-28(2.0), firmware v39+ (model 30). Velocity Limit default: the e-manual has carried both 230 and 380
# over its revisions; 230 (about 52.7 rpm, the no-load speed at 12 V) is what shipped units report.
MX28_P2 = ControlTable(
    protocol=2,
    model_number=30,
    eeprom_end=64,
    size=662,
    registers=(
        Register("Model Number", 0, 2, "R", 30, 0, 65535),
        Register("Model Information", 2, 4, "R", 0, 0, 2**32 - 1),
        Register("Firmware Version", 6, 1, "R", 45, 0, 255),
        Register("ID", 7, 1, "RW", 1, 0, 252),
        Register("Baud Rate", 8, 1, "RW", 1, 0, 7),
        Register("Return Delay Time", 9, 1, "RW", 250, 0, 254),
        Register("Drive Mode", 10, 1, "RW", 0, 0, 5),  # bit 0 reverse, bit 2 time-based profile
        Register("Operating Mode", 11, 1, "RW", 3, 0, 16),
        Register("Secondary ID", 12, 1, "RW", 255, 0, 255),
        Register("Protocol Type", 13, 1, "RW", 2, 1, 2),
        Register("Homing Offset", 20, 4, "RW", 0, -1044479, 1044479, signed=True),
        Register("Moving Threshold", 24, 4, "RW", 10, 0, 1023),
        Register("Temperature Limit", 31, 1, "RW", 80, 0, 100),
        Register("Max Voltage Limit", 32, 2, "RW", 160, 95, 160),
        Register("Min Voltage Limit", 34, 2, "RW", 95, 95, 160),
        Register("PWM Limit", 36, 2, "RW", 885, 0, 885),
        Register("Acceleration Limit", 40, 4, "RW", 32767, 0, 32767),
        Register("Velocity Limit", 44, 4, "RW", 230, 0, 1023),
        Register("Max Position Limit", 48, 4, "RW", 4095, 0, 4095),
        Register("Min Position Limit", 52, 4, "RW", 0, 0, 4095),
        Register("Shutdown", 63, 1, "RW", 52, 0, 255),
        Register("Torque Enable", 64, 1, "RW", 0, 0, 1),
        Register("LED", 65, 1, "RW", 0, 0, 1),
        Register("Status Return Level", 68, 1, "RW", 2, 0, 2),
        Register("Registered Instruction", 69, 1, "R", 0, 0, 1),
        Register("Hardware Error Status", 70, 1, "R", 0, 0, 255),
        Register("Velocity I Gain", 76, 2, "RW", 1920, 0, 16383),
        Register("Velocity P Gain", 78, 2, "RW", 100, 0, 16383),
        Register("Position D Gain", 80, 2, "RW", 0, 0, 16383),
        Register("Position I Gain", 82, 2, "RW", 0, 0, 16383),
        Register("Position P Gain", 84, 2, "RW", 850, 0, 16383),
        Register("Feedforward 2nd Gain", 88, 2, "RW", 0, 0, 16383),
        Register("Feedforward 1st Gain", 90, 2, "RW", 0, 0, 16383),
        Register("Bus Watchdog", 98, 1, "RW", 0, -1, 127, signed=True),
        Register("Goal PWM", 100, 2, "RW", 885, -885, 885, signed=True),
        Register("Goal Velocity", 104, 4, "RW", 0, -1023, 1023, signed=True),
        Register("Profile Acceleration", 108, 4, "RW", 0, 0, 32767),
        Register("Profile Velocity", 112, 4, "RW", 0, 0, 1023),
        Register("Goal Position", 116, 4, "RW", 0, -1048575, 1048575, signed=True),
        Register("Realtime Tick", 120, 2, "R", 0, 0, 32767),
        Register("Moving", 122, 1, "R", 0, 0, 1),
        Register("Moving Status", 123, 1, "R", 0, 0, 255),
        Register("Present PWM", 124, 2, "R", 0, -885, 885, signed=True),
        Register("Present Load", 126, 2, "R", 0, -1000, 1000, signed=True),
        Register("Present Velocity", 128, 4, "R", 0, *_I32, signed=True),
        Register("Present Position", 132, 4, "R", 0, *_I32, signed=True),
        Register("Velocity Trajectory", 136, 4, "R", 0, *_I32, signed=True),
        Register("Position Trajectory", 140, 4, "R", 0, *_I32, signed=True),
        Register("Present Input Voltage", 144, 2, "R", 0, 0, 65535),
        Register("Present Temperature", 146, 1, "R", 0, 0, 255),
        *_indirect_bank(1, 168, 224, 28),
        *_indirect_bank(29, 578, 634, 28),
    ),
)

# MX-28 on Protocol 1.0 firmware (model 29). No watchdog, no PWM mode; wheel mode when both angle limits
# are 0, multi-turn when both are 4095.
MX28_P1 = ControlTable(
    protocol=1,
    model_number=29,
    eeprom_end=24,
    size=74,
    registers=(
        Register("Model Number", 0, 2, "R", 29, 0, 65535),
        Register("Firmware Version", 2, 1, "R", 40, 0, 255),
        Register("ID", 3, 1, "RW", 1, 0, 253),
        Register("Baud Rate", 4, 1, "RW", 34, 0, 254),
        Register("Return Delay Time", 5, 1, "RW", 250, 0, 254),
        Register("CW Angle Limit", 6, 2, "RW", 0, 0, 4095),
        Register("CCW Angle Limit", 8, 2, "RW", 4095, 0, 4095),
        Register("Temperature Limit", 11, 1, "RW", 80, 0, 99),
        Register("Min Voltage Limit", 12, 1, "RW", 60, 50, 160),
        Register("Max Voltage Limit", 13, 1, "RW", 160, 50, 160),
        Register("Max Torque", 14, 2, "RW", 1023, 0, 1023),
        Register("Status Return Level", 16, 1, "RW", 2, 0, 2),
        Register("Alarm LED", 17, 1, "RW", 36, 0, 127),
        Register("Shutdown", 18, 1, "RW", 36, 0, 127),
        Register("Multi Turn Offset", 20, 2, "RW", 0, -24576, 24576, signed=True),
        Register("Resolution Divider", 22, 1, "RW", 1, 1, 4),
        Register("Torque Enable", 24, 1, "RW", 0, 0, 1),
        Register("LED", 25, 1, "RW", 0, 0, 1),
        Register("D Gain", 26, 1, "RW", 0, 0, 254),
        Register("I Gain", 27, 1, "RW", 0, 0, 254),
        Register("P Gain", 28, 1, "RW", 32, 0, 254),
        Register("Goal Position", 30, 2, "RW", 0, 0, 4095),
        Register("Moving Speed", 32, 2, "RW", 0, 0, 2047),
        Register("Torque Limit", 34, 2, "RW", 1023, 0, 1023),
        Register("Present Position", 36, 2, "R", 0, 0, 65535),
        Register("Present Speed", 38, 2, "R", 0, 0, 2047),
        Register("Present Load", 40, 2, "R", 0, 0, 2047),
        Register("Present Voltage", 42, 1, "R", 0, 0, 255),
        Register("Present Temperature", 43, 1, "R", 0, 0, 255),
        Register("Registered", 44, 1, "R", 0, 0, 1),
        Register("Moving", 46, 1, "R", 0, 0, 1),
        Register("Lock", 47, 1, "RW", 0, 0, 1),
        Register("Punch", 48, 2, "RW", 0, 0, 1023),
        Register("Realtime Tick", 50, 2, "R", 0, 0, 32767),
        Register("Goal Acceleration", 73, 1, "RW", 0, 0, 254),
    ),
)

TABLES = {1: MX28_P1, 2: MX28_P2}

# Baud Rate register codes (2.0, e-manual "Baud Rate(8)").
BAUD_CODES_P2 = {
    0: 9600,
    1: 57600,
    2: 115200,
    3: 1_000_000,
    4: 2_000_000,
    5: 3_000_000,
    6: 4_000_000,
    7: 4_500_000,
}


def baud_from_code(protocol: int, code: int) -> int:
    """Bits per second for a Baud Rate register value."""
    if protocol == 2:
        return BAUD_CODES_P2.get(code, 57600)
    special = {250: 2_250_000, 251: 2_500_000, 252: 3_000_000}
    if code in special:
        return special[code]
    return round(2_000_000 / (code + 1))


def code_from_baud(protocol: int, baud: int) -> int | None:
    """The Baud Rate register value for `baud`, or None if the servo cannot run at it (3 % tolerance,
    the e-manual's margin for 1.0 rates)."""
    if protocol == 2:
        for code, bps in BAUD_CODES_P2.items():
            if bps == baud:
                return code
        return None
    best = min(range(0, 253), key=lambda c: abs(baud_from_code(1, c) - baud))
    return best if abs(baud_from_code(1, best) - baud) <= 0.03 * baud else None
