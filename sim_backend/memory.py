"""A servo's control-table memory: RAM and EEPROM, the write rules, and Indirect Address / Indirect Data.

Write rules (e-manual MX-28(2.0) "Control Table" and Protocol 2.0 "Status Packet" error numbers; MX-28 1.0
error bits): a write must cover whole registers (else Data Length), name no reserved byte and no read-only
register (Access), touch EEPROM only with torque off on 2.0 / with Lock 0 on 1.0 (Access), stay in each
register's range (Data Range) and within the limit registers (Data Limit: Goal PWM within PWM Limit, Goal
Velocity within Velocity Limit, Goal Position within the position limits / angle limits).

Indirect Address / Indirect Data (e-manual MX-28(2.0) "Indirect Address, Indirect Data"; banks 1..28 at
168/224 and 29..56 at 578/634 in that page's control table): Indirect Data byte n stands for the RAM byte
Indirect Address n names (64..661; EEPROM cannot be named), with that register's size, range and access.
A read of Indirect Data returns the named bytes; a write is carried out as writes to the named registers,
so a multi-byte register must be named byte by byte in order (the e-manual's Example 2), else the write is
a Data Length error. An Indirect Address naming an Indirect Data byte (the power-up value: its own) reads
and writes that byte itself.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from sim_backend.control_table import ControlTable, Register

# Internal error kinds, encoded per protocol by the servo's status packet.
OK, RESULT_FAIL, INSTRUCTION, RANGE, LENGTH, LIMIT, ACCESS = 0, 1, 2, 4, 5, 6, 7
GOALS_P2 = ("Goal PWM", "Goal Velocity", "Goal Position")


@dataclass(frozen=True, slots=True)
class WriteState:
    """What the write rules need to know of the firmware besides memory."""

    hw_latched: bool
    watchdog_tripped: bool


Segment = tuple[int, bytes, list[tuple[Register, int]]]


class ServoMemory:
    """Control-table bytes (`mem`) with the EEPROM copy that survives reboot (`eeprom`)."""

    def __init__(self, table: ControlTable) -> None:
        self.table = table
        self.eeprom = table.defaults()[: table.eeprom_end]
        self.mem = bytearray()
        # Indirect Data byte -> its Indirect Address register
        self._indirect: dict[int, int] = {}
        if table.protocol == 2:
            for addr0, data0, n in table.indirect_banks:
                for k in range(n):
                    self._indirect[data0 + k] = addr0 + 2 * k
        self._indirect_lo = min(self._indirect, default=table.size)  # reads below it are plain
        self.power_up()

    def power_up(self) -> None:
        """RAM to its defaults, EEPROM kept."""
        mem = self.table.defaults()
        mem[: self.table.eeprom_end] = self.eeprom
        self.mem = mem

    def get(self, name: str) -> int:
        r = self.table[name]
        return int.from_bytes(self.mem[r.addr : r.addr + r.size], "little", signed=r.signed)

    def set(self, name: str, value: int) -> None:
        r = self.table[name]
        self.mem[r.addr : r.addr + r.size] = (value & ((1 << (8 * r.size)) - 1)).to_bytes(r.size, "little")

    def persist(self, addr: int, n: int) -> None:
        """Copy written EEPROM bytes to the persistent image."""
        te = self.table.eeprom_end
        if addr < te:
            self.eeprom[addr : min(te, addr + n)] = self.mem[addr : min(te, addr + n)]

    # ---- indirect mapping ----------------------------------------------------------------------------
    def _target(self, addr: int) -> int:
        """The byte an access at `addr` lands on (itself unless `addr` is an Indirect Data byte)."""
        ia = self._indirect.get(addr)
        if ia is None:
            return addr
        return self.mem[ia] | self.mem[ia + 1] << 8

    def read(self, addr: int, length: int) -> tuple[int, bytes]:
        if length == 0:
            return LENGTH, b""
        if addr + length > self.table.size:
            return ACCESS, b""
        if addr + length <= self._indirect_lo:
            return OK, bytes(self.mem[addr : addr + length])
        return OK, bytes(self.mem[self._target(a)] for a in range(addr, addr + length))

    def segments(self, addr: int, data: bytes) -> list[tuple[int, bytes]]:
        """`data` at `addr` as runs of consecutive target bytes: [(target address, bytes)]."""
        out: list[tuple[int, bytearray]] = []
        for k, b in enumerate(data):
            t = self._target(addr + k)
            if (
                out
                and out[-1][0] + len(out[-1][1]) == t
                and (t in self._indirect) == (out[-1][0] in self._indirect)
            ):
                out[-1][1].append(b)
            else:
                out.append((t, bytearray([b])))
        return [(a, bytes(d)) for a, d in out]

    # ---- write rules ---------------------------------------------------------------------------------
    def check_write(self, addr: int, data: bytes, st: WriteState) -> tuple[int, list[Segment]]:
        """Validate a write of `data` at `addr`: (error kind, the segments to apply)."""
        if len(data) == 0:
            return LENGTH, []
        if addr + len(data) > self.table.size:
            return ACCESS, []
        segs: list[Segment] = []
        all_regs: list[tuple[Register, int]] = []
        plain = addr + len(data) <= self._indirect_lo
        for a, d in [(addr, data)] if plain else self.segments(addr, data):
            err, regs = self._check_segment(a, d)
            if err:
                return err, []
            segs.append((a, d, regs))
            all_regs += regs
        check = self._limits_p2 if self.table.protocol == 2 else self._limits_p1
        return check(all_regs, st), segs

    def _check_segment(self, addr: int, data: bytes) -> tuple[int, list[tuple[Register, int]]]:
        regs: list[tuple[Register, int]] = []
        a, end = addr, addr + len(data)
        while a < end:
            r = self.table.at(a)
            if r is None:
                return ACCESS, []
            if r.addr != a or r.addr + r.size > end:
                return LENGTH, []
            regs.append((r, int.from_bytes(data[a - addr : a - addr + r.size], "little", signed=r.signed)))
            a += r.size
        torque_on = bool(self.get("Torque Enable"))
        for r, value in regs:
            if not r.writable:
                return ACCESS, []
            if r.addr < self.table.eeprom_end:
                if self.table.protocol == 2 and torque_on:
                    return ACCESS, []
                if self.table.protocol == 1 and self.get("Lock"):
                    return ACCESS, []
            if not (r.lo <= value <= r.hi):
                return RANGE, []
        return OK, regs

    def _after(self, regs: list[tuple[Register, int]], name: str) -> int:
        """The value register `name` will have after this write (new value if written, else current)."""
        for r, v in regs:
            if r.name == name:
                return v
        return self.get(name)

    def _limits_p2(self, regs: list[tuple[Register, int]], st: WriteState) -> int:
        after: Callable[[str], int] = lambda n: self._after(regs, n)  # noqa: E731
        for r, value in regs:
            name = r.name
            if name == "Operating Mode" and value not in self.table.operating_modes:
                return RANGE
            if name == "Drive Mode" and value & ~0x05:
                return RANGE
            if st.watchdog_tripped and name in GOALS_P2:
                return RANGE
            if name == "Bus Watchdog" and value == -1:
                return RANGE
            if name == "Goal PWM" and abs(value) > after("PWM Limit"):
                return LIMIT
            if name == "Goal Current" and abs(value) > after("Current Limit"):
                return LIMIT  # e-manual "Goal Current(102)": -Current Limit(38) ~ Current Limit(38)
            if name == "Goal Velocity" and abs(value) > after("Velocity Limit"):
                return LIMIT
            if (
                name == "Goal Position"
                and after("Operating Mode") == 3
                and not (after("Min Position Limit") <= value <= after("Max Position Limit"))
            ):
                return LIMIT
            if name == "Torque Enable" and value == 1 and st.hw_latched:
                return RESULT_FAIL
        return OK

    def _limits_p1(self, regs: list[tuple[Register, int]], st: WriteState) -> int:
        for r, value in regs:
            if r.name == "Goal Position":
                cw, ccw = self._after(regs, "CW Angle Limit"), self._after(regs, "CCW Angle Limit")
                free = (cw == 0 and ccw == 0) or (cw == 4095 and ccw == 4095)
                if not free and not (cw <= value <= ccw):
                    return LIMIT
            if r.name == "Torque Enable" and value == 1 and st.hw_latched:
                return RESULT_FAIL
        return OK

    def apply(self, segs: list[Segment]) -> set[str]:
        """Store validated segments; the names of the registers written."""
        names: set[str] = set()
        for a, d, regs in segs:
            self.mem[a : a + len(d)] = d
            self.persist(a, len(d))
            names.update(r.name for r, _ in regs)
        return names
