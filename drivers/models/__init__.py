"""Servo models as data: one file per model (drivers/models/*.toml), read into a frozen `ServoModel`.

After ROBOTIS' dynamixel_hardware_interface (`param/dxl_model/*.model`) and LeRobot's tables keyed by
model: each file holds the model number and protocol, the control table (address, size, area, access,
signedness, unit, static range), the gear ratio, the datasheet stall torque, stall current and no-load
speed with their supply voltage, the PWM limit, the current unit and Current Limit (models with current
sensing), the operating modes, the baud codes and the supply range. Numbers come from the model's ROBOTIS
e-manual page (named in the file); tests/drivers/test_models.py checks them against it, section by section.

Adding a model = its file here (plus, for the emulator, its entry in sim_backend/firmware_models.py) and
tests; the actuation (PWM or current) follows from `operating_modes`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from types import MappingProxyType

from drivers.control_table import MX28_P1, ControlTable, model_data, table_from_data
from drivers.errors import UnsupportedServo
from drivers.motor_model import MotorModel

CURRENT_MODE, PWM_MODE = 0, 16  # Operating Mode (11) values (e-manual "Operating Mode(11)")


@dataclass(frozen=True, slots=True)
class StallPoint:
    """Datasheet values at the joint: stall torque [N m] and current [A], no-load speed [rad/s], at
    `voltage` [V]. Stall values are transient peaks (the e-manual's note on the performance graph)."""

    torque: float
    current: float
    no_load_speed: float
    voltage: float


@dataclass(frozen=True, slots=True)
class ServoModel:
    """One servo model: its control table and what the driver, doctor/setup and feasibility need."""

    name: str
    model_number: int
    protocol: int
    table: ControlTable
    gear_ratio: float
    stall: StallPoint
    pwm_limit: int  # Goal PWM full scale (885 = 100 %)
    current_unit: float | None  # [A] per LSB of Goal/Present Current, None without current sensing
    current_limit: int | None  # Current Limit (38) default and maximum, in current units
    operating_modes: tuple[int, ...]
    supply_range: tuple[float, float]  # [V] the e-manual's input voltage range
    emanual: str  # the e-manual page the numbers come from
    motor_override: MotorModel | None = None

    @property
    def has_current_mode(self) -> bool:
        return CURRENT_MODE in self.operating_modes and self.current_unit is not None

    @property
    def baud_codes(self) -> Mapping[int, int]:
        return self.table.baud_codes

    @property
    def k_t(self) -> float:
        """Joint-side torque constant [N m/A] from the stall point (stall torque / stall current)."""
        return self.stall.torque / self.stall.current

    @property
    def resistance(self) -> float:
        """Winding + driver resistance [ohm] from the stall point (V / stall current)."""
        return self.stall.voltage / self.stall.current

    @property
    def k_e(self) -> float:
        """Joint-side back-EMF constant [V s/rad] from the no-load speed (V / omega_0)."""
        return self.stall.voltage / self.stall.no_load_speed

    @property
    def current_limit_a(self) -> float:
        """Current Limit in amperes (0 without current sensing)."""
        if self.current_unit is None or self.current_limit is None:
            return 0.0
        return self.current_limit * self.current_unit

    def motor_model(self) -> MotorModel:
        """The driver's default DC-motor model (drivers/motor_model.py) for this model: the file's
        [motor] table where it has one (the MX-28's historical constants), else derived from the stall
        point; friction zero until identified."""
        if self.motor_override is not None:
            return self.motor_override
        return MotorModel(k_t=self.k_t, k_e=self.k_e, R=self.resistance)


def _from_data(data: Mapping) -> ServoModel:
    stall = data["stall"]
    motor = data.get("motor")
    unit = data.get("current_unit_a")
    return ServoModel(
        name=data["name"],
        model_number=int(data["model_number"]),
        protocol=int(data["protocol"]),
        table=table_from_data(data),
        gear_ratio=float(data["gear_ratio"]),
        stall=StallPoint(
            float(stall["torque_nm"]),
            float(stall["current_a"]),
            float(stall["no_load_rpm"]) * 2.0 * math.pi / 60.0,
            float(stall["voltage_v"]),
        ),
        pwm_limit=int(data["pwm_limit"]),
        current_unit=float(unit) if unit is not None else None,
        current_limit=int(data["current_limit"]) if "current_limit" in data else None,
        operating_modes=tuple(int(m) for m in data["operating_modes"]),
        supply_range=(float(data["supply_range_v"][0]), float(data["supply_range_v"][1])),
        emanual=data["emanual"],
        motor_override=(MotorModel(k_t=motor["k_t"], k_e=motor["k_e"], R=motor["R"]) if motor else None),
    )


def _load_all() -> Mapping[int, ServoModel]:
    stems = sorted(
        p.name.removesuffix(".toml")
        for p in resources.files("drivers").joinpath("models").iterdir()
        if p.name.endswith(".toml")
    )
    models = [_from_data(model_data(stem)) for stem in stems]
    return MappingProxyType({m.model_number: m for m in models})


MODELS: Mapping[int, ServoModel] = _load_all()


def _union_table() -> ControlTable:
    """Every Protocol 2.0 register name of the shipped models (their addresses agree; the current
    registers' scale is one model's): what the bus resolves register names with before it knows the
    model. SI conversion of model-dependent units uses the model's own table."""
    regs: dict = {}
    for m in MODELS.values():
        for name, r in m.table.registers.items():
            regs.setdefault(name, r)
    first = next(iter(MODELS.values())).table
    return ControlTable(0, "Protocol 2.0 (any shipped model)", 2, MappingProxyType(regs), first.baud_codes)


P2_ANY: ControlTable = _union_table()


def _key(name: str) -> str:
    return "".join(ch for ch in name.upper() if ch.isalnum())


def model_by_number(model_number: int, servo_id: int = -1) -> ServoModel:
    """The shipped model with this Model Number (0); any other raises `UnsupportedServo` (the MX-28 on
    Protocol 1.0 firmware, 29, is known to `drivers.control_table` for its read-only path only)."""
    model = MODELS.get(int(model_number))
    if model is None:
        from drivers.control_table import model_name

        raise UnsupportedServo(servo_id, int(model_number), model_name(int(model_number)), model_names())
    return model


def model_by_name(name: str) -> ServoModel | None:
    """A shipped model by name, case and punctuation ignored ("XM430-W350", "xm430w350", "mx-28(2.0)";
    "MX-28" / "MX-64" / "MX-106" name the 2.0 firmware, the only one driven); None when unknown."""
    key = _key(name)
    for m in MODELS.values():
        full = _key(m.name)
        if key in (full, full.removesuffix("20")):
            return m
    return None


def model_names() -> tuple[str, ...]:
    return tuple(m.name for m in MODELS.values())


__all__ = [
    "CURRENT_MODE",
    "MODELS",
    "MX28_P1",
    "P2_ANY",
    "PWM_MODE",
    "ServoModel",
    "StallPoint",
    "model_by_name",
    "model_by_number",
    "model_names",
]
