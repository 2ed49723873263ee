"""MX-28 control tables (Protocol 2.0 firmware, model 30; Protocol 1.0 firmware, model 29) as typed data.

Each `Register` knows its address, size, encoding, SI scale, access and area, and converts both ways:
device integers <-> SI floats, and unsigned wire integers (what dynamixel_sdk returns) <-> signed values.
Sources: ROBOTIS e-manual "MX-28(2.0)" and "MX-28" (Protocol 1.0) control-table pages; see also
/work/shared/facts/dynamixel-mx28.md.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import Enum
from importlib import resources
from types import MappingProxyType
from typing import Any


class Area(Enum):
    EEPROM = "EEPROM"  # non-volatile; writable only with Torque Enable = 0
    RAM = "RAM"  # volatile; reset at power-up and reboot


class Encoding(Enum):
    UNSIGNED = "unsigned"
    TWOS = "twos"  # two's complement (Protocol 2.0 signed registers)
    BIT10 = "bit10"  # Protocol 1.0 speed/load: magnitude in bits 0-9, bit 10 set = CW (negative)


TWO_PI = 2.0 * math.pi
PWM_FULL_SCALE = 885  # Goal/Present PWM 885 = 100 % duty, MX-28(2.0) "PWM Limit(36)"
RAD_PER_TICK = TWO_PI / 4096.0  # 12-bit magnetic encoder, 0.088 deg/tick
RAD_S_PER_P2_VEL = 0.229 * TWO_PI / 60.0  # 0.229 rpm/LSB
RAD_S_PER_P1_SPEED = 0.114 * TWO_PI / 60.0  # 0.114 rpm/LSB (MX-28 1.0 Present Speed)


@dataclass(frozen=True, slots=True)
class Register:
    """One control-table item. `scale` converts a (sign-converted) device integer to SI: si = raw * scale."""

    name: str
    address: int
    size: int
    area: Area
    access: str = "R"  # "R" or "RW"
    encoding: Encoding = Encoding.UNSIGNED
    scale: float = 1.0
    unit: str = ""
    lo: int | None = None  # the e-manual's static range, where it gives one (limits set by other
    hi: int | None = None  # registers, e.g. Goal Current within Current Limit, are not here)

    @property
    def writable(self) -> bool:
        return "W" in self.access

    def decode(self, wire: int) -> int:
        """Unsigned wire integer (as dynamixel_sdk returns it) -> signed device integer."""
        if self.encoding is Encoding.TWOS:
            bits = 8 * self.size
            wire &= (1 << bits) - 1
            return wire - (1 << bits) if wire >= 1 << (bits - 1) else wire
        if self.encoding is Encoding.BIT10:
            magnitude = wire & 0x3FF
            return -magnitude if wire & 0x400 else magnitude
        return wire

    def encode(self, value: int) -> int:
        """Signed device integer -> unsigned wire integer; refuses values the register cannot hold."""
        value = int(value)
        bits = 8 * self.size
        if self.encoding is Encoding.TWOS:
            lo, hi = -(1 << (bits - 1)), (1 << (bits - 1)) - 1
            if not lo <= value <= hi:
                raise ValueError(f"{self.name}: {value} does not fit in {self.size} signed bytes")
            return value & ((1 << bits) - 1)
        if self.encoding is Encoding.BIT10:
            if abs(value) > 0x3FF:
                raise ValueError(f"{self.name}: |{value}| > 1023")
            return (abs(value) | 0x400) if value < 0 else value
        if not 0 <= value < 1 << bits:
            raise ValueError(f"{self.name}: {value} does not fit in {self.size} unsigned bytes")
        return value

    def to_si(self, wire: int) -> float:
        return self.decode(wire) * self.scale

    def from_si(self, x: float) -> int:
        """SI value -> device integer (rounded to the nearest LSB), not yet wire-encoded."""
        return round(x / self.scale)

    def from_bytes(self, data: Sequence[int], offset: int = 0) -> int:
        """Little-endian unsigned integer from `data` at this register's place in a block starting at
        address `offset`."""
        i = self.address - offset
        value = 0
        for k in range(self.size):
            value |= data[i + k] << (8 * k)
        return value

    def to_bytes(self, value: int) -> list[int]:
        """Signed device integer -> little-endian bytes for a WRITE."""
        wire = self.encode(value)
        return [(wire >> (8 * k)) & 0xFF for k in range(self.size)]


@dataclass(frozen=True)
class ControlTable:
    model_number: int
    name: str
    protocol: int
    registers: Mapping[str, Register]
    baud_codes: Mapping[int, int]  # Baud Rate register value -> bps

    def __getitem__(self, name: str) -> Register:
        try:
            return self.registers[name]
        except KeyError:
            raise KeyError(f"{self.name} has no register {name!r}") from None

    def __contains__(self, name: object) -> bool:
        return name in self.registers

    def span(self, first: str, last: str) -> tuple[int, int]:
        """(start address, length) of one READ covering registers `first` .. `last` inclusive."""
        a, b = self[first], self[last]
        return a.address, b.address + b.size - a.address

    def baud_code(self, bps: int) -> int:
        for code, rate in self.baud_codes.items():
            if rate == bps:
                return code
        rates = ", ".join(str(r) for r in self.baud_codes.values())
        raise ValueError(f"{self.name} has no baud rate {bps}; choose one of {rates}")


def _table(regs: Sequence[Register]) -> Mapping[str, Register]:
    return MappingProxyType({r.name: r for r in regs})


_E, _R = Area.EEPROM, Area.RAM
_T = Encoding.TWOS

# Unit tokens of the model files (the e-manual's LSB) -> (scale to SI, SI unit). "current" is the model's
# own current unit (e.g. 2.69 mA on the XM430-W350), given by its file.
UNIT_SCALES: Mapping[str, tuple[float, str]] = MappingProxyType(
    {
        "": (1.0, ""),
        "pulse": (RAD_PER_TICK, "rad"),
        "0.229rpm": (RAD_S_PER_P2_VEL, "rad/s"),
        "pwm": (1 / PWM_FULL_SCALE, "duty"),
        "0.1%": (1e-3, "fraction"),
        "0.1V": (0.1, "V"),
        "2us": (2e-6, "s"),
        "20ms": (0.02, "s"),
        "1ms": (1e-3, "s"),
        "degC": (1.0, "degC"),
    }
)


def table_from_data(data: Mapping[str, Any]) -> ControlTable:
    """A Protocol 2.0 `ControlTable` from a model file's contents (drivers/models/*.toml)."""
    current_unit = float(data.get("current_unit_a", 0.0))
    regs = []
    for r in data["table"]["registers"]:
        token = r.get("unit", "")
        scale, unit = (current_unit, "A") if token == "current" else UNIT_SCALES[token]
        regs.append(
            Register(
                r["name"],
                int(r["address"]),
                int(r["size"]),
                Area(r["area"]),
                r["access"],
                Encoding.TWOS if r.get("signed", False) else Encoding.UNSIGNED,
                scale,
                unit,
                r.get("lo"),
                r.get("hi"),
            )
        )
    bauds = {int(k): int(v) for k, v in data["baud_codes"].items()}
    return ControlTable(
        int(data["model_number"]), data["name"], int(data["protocol"]), _table(regs), MappingProxyType(bauds)
    )


def model_data(stem: str) -> Mapping[str, Any]:
    """The parsed model file drivers/models/<stem>.toml."""
    text = resources.files("drivers").joinpath("models", f"{stem}.toml").read_text(encoding="utf-8")
    return tomllib.loads(text)


# MX-28(2.0), Protocol 2.0 firmware (v39+): its model file, drivers/models/mx28_2.toml. Unit scales
# convert to SI (s, rad, rad/s, duty, V, degC).
MX28_P2 = table_from_data(model_data("mx28_2"))

_B10 = Encoding.BIT10


def _p1_baud_codes() -> Mapping[int, int]:
    # bps = 2 Mbps / (value + 1) for 0..249; 250..252 are MX-series extended rates
    # (MX-28 e-manual "Baud Rate").
    codes = {1: 1_000_000, 3: 500_000, 4: 400_000, 7: 250_000, 9: 200_000, 16: 115200, 34: 57600, 103: 19200}
    codes[207] = 9600
    codes.update({250: 2_250_000, 251: 2_500_000, 252: 3_000_000})
    return MappingProxyType(codes)


# MX-28, Protocol 1.0 firmware. Only what a state read and a scan need; no PWM mode exists here.
MX28_P1 = ControlTable(
    model_number=29,
    name="MX-28",
    protocol=1,
    registers=_table(
        [
            Register("model_number", 0, 2, _E),
            Register("firmware_version", 2, 1, _E),
            Register("id", 3, 1, _E, "RW"),
            Register("baud_rate", 4, 1, _E, "RW"),
            Register("return_delay_time", 5, 1, _E, "RW", scale=2e-6, unit="s"),
            Register("cw_angle_limit", 6, 2, _E, "RW", scale=RAD_PER_TICK, unit="rad"),
            Register("ccw_angle_limit", 8, 2, _E, "RW", scale=RAD_PER_TICK, unit="rad"),
            Register("temperature_limit", 11, 1, _E, "RW", unit="degC"),
            Register("min_voltage_limit", 12, 1, _E, "RW", scale=0.1, unit="V"),
            Register("max_voltage_limit", 13, 1, _E, "RW", scale=0.1, unit="V"),
            Register("max_torque", 14, 2, _E, "RW", scale=1 / 1023, unit="fraction"),
            Register("status_return_level", 16, 1, _E, "RW"),
            Register("alarm_led", 17, 1, _E, "RW"),
            Register("shutdown", 18, 1, _E, "RW"),
            Register("torque_enable", 24, 1, _R, "RW"),
            Register("led", 25, 1, _R, "RW"),
            Register("goal_position", 30, 2, _R, "RW", scale=RAD_PER_TICK, unit="rad"),
            Register("moving_speed", 32, 2, _R, "RW", _B10, RAD_S_PER_P1_SPEED, "rad/s"),
            Register("torque_limit", 34, 2, _R, "RW", scale=1 / 1023, unit="fraction"),
            Register("present_position", 36, 2, _R, scale=RAD_PER_TICK, unit="rad"),
            Register("present_speed", 38, 2, _R, "R", _B10, RAD_S_PER_P1_SPEED, "rad/s"),
            Register("present_load", 40, 2, _R, "R", _B10, 1e-3, "fraction"),
            Register("present_voltage", 42, 1, _R, scale=0.1, unit="V"),
            Register("present_temperature", 43, 1, _R, unit="degC"),
            Register("moving", 46, 1, _R),
        ]
    ),
    baud_codes=_p1_baud_codes(),
)

TABLES: Mapping[int, ControlTable] = MappingProxyType({t.model_number: t for t in (MX28_P2, MX28_P1)})

# Model numbers of other DYNAMIXELs, to name what was found when it is not an MX-28
# (e-manual product pages, "Model Number").
KNOWN_MODELS: Mapping[int, str] = MappingProxyType(
    {
        12: "AX-12A",
        18: "AX-18A",
        300: "AX-12W",
        28: "RX-28",
        64: "RX-64",
        107: "EX-106+",
        29: "MX-28",
        30: "MX-28(2.0)",
        310: "MX-64",
        311: "MX-64(2.0)",
        320: "MX-106",
        321: "MX-106(2.0)",
        360: "MX-12W",
        350: "XL-320",
        1060: "XL430-W250",
        1090: "2XL430-W250",
        1070: "XC430-W150",
        1080: "XC430-W240",
        1000: "XH430-W210",
        1010: "XH430-W350",
        1030: "XM430-W210",
        1020: "XM430-W350",
        1120: "XM540-W270",
        1130: "XM540-W150",
        1190: "XL330-M077",
        1200: "XL330-M288",
        1230: "XC330-M181",
        1240: "XC330-M288",
    }
)


def model_name(model_number: int) -> str | None:
    return KNOWN_MODELS.get(model_number)


def baud_rate_for_code(protocol: int, code: int) -> int | None:
    """bps for a Baud Rate register value, or None when the code is not defined."""
    table = MX28_P2 if protocol == 2 else MX28_P1
    if code in table.baud_codes:
        return table.baud_codes[code]
    if protocol == 1 and 0 <= code < 250:
        return round(2_000_000 / (code + 1))
    return None
