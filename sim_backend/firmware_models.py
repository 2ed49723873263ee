"""The emulator's own table of servo models: each model's control table, current sensing and true motor.

Written independently of the driver's model files (drivers/models/*.toml), from the same e-manual pages
(ROBOTIS-GIT/emanual docs/en/dxl/mx/mx-64-2.md, mx-106-2.md, docs/en/dxl/x/xm430-w350.md, xl430-w250.md,
xl330-m288.md, xc330-m288.md): the end-to-end tests make the driver's and the emulator's tables check each
other, as for the MX-28 (sim_backend.control_table). Each model's table is the MX-28(2.0) table with that
model's differences, named below.

Motors (the emulator's TRUE plant defaults, `[emulator.plant.motor]` overrides): joint side, from the
datasheet stall point at the rated supply, k_t = stall torque / stall current, R = V / stall current,
k_e = V / no-load speed (the MX-28 keeps sim_backend.plant.MotorParams' defaults). Rotor inertia is not
published: MX-64 / MX-106 / XL330 from BAM's measured armature (facts/actuator-models.md: 0.0120, 0.0266,
0.0018 kg m^2 at the joint) divided by the gear ratio squared; XM430 and XL430 take the MX-28's 0.87 g cm^2
(a 17 mm coreless class motor, a guess) and the XC330 the XL330's (same frame, a guess).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from sim_backend.control_table import MX28_P2, ControlTable, Register
from sim_backend.plant import MX28_BACKLASH, MotorParams

RPM = 2.0 * math.pi / 60.0
# The e-manual's "Backlash" rows (ROBOTIS-GIT/emanual _data/dxl_mx_info.yml, dxl_x_info.yml): the MX series
# 20 arcmin (0.33 deg, the figure used, as for the MX-28), the metal-geared XM430 15 arcmin (0.25 deg); the
# XL430, XL330 and XC330 say "N/A", so they keep 0 (rigid).
_MX_PLAY = MX28_BACKLASH
_X_PLAY = math.radians(0.25)


@dataclass(frozen=True)
class FirmwareModel:
    """One model as the emulator serves it. current_unit [A/LSB] of Goal/Present Current (None: no current
    sensing, Present Load at 126); k_e_nominal [V s/rad]: the firmware's back-EMF estimate behind Present
    Load on models without current sensing; backlash [rad]: the gear play of the e-manual's specification
    table, the default of `[emulator.plant.friction] backlash` for a single joint (0 where it says N/A)."""

    name: str
    model_number: int
    table: ControlTable
    motor: MotorParams
    current_unit: float | None = None
    k_e_nominal: float = 2.08
    backlash: float = 0.0

    @property
    def current_limit_default(self) -> int:
        return self.table["Current Limit"].default if "Current Limit" in self.table else 0


def _motor(
    stall_nm: float, stall_a: float, rpm: float, volts: float, gear: float, rotor: float
) -> MotorParams:
    return MotorParams(
        supply_voltage=volts,
        k_t=stall_nm / stall_a,
        k_e=volts / (rpm * RPM),
        resistance=volts / stall_a,
        gear_ratio=gear,
        rotor_inertia=rotor,
    )


def _derive(
    number: int,
    *,
    changes: dict[str, dict[str, int]],
    drop: tuple[str, ...] = (),
    add: tuple[Register, ...] = (),
    current_limit: int | None = None,
    modes: tuple[int, ...] = (0, 1, 3, 4, 5, 16),
    banks: tuple[tuple[int, int, int], ...] | None = None,
    size: int = 662,
) -> ControlTable:
    """The MX-28(2.0) table with `changes` (register name -> fields), `drop`ped registers, `add`ed ones
    and, with `current_limit`, the current registers: Current Limit (38), Goal Current (102) and Present
    Current (126, in place of Present Load). `banks` replaces the MX-28's indirect banks (their registers
    then come in `add`)."""
    regs = []
    for r in MX28_P2.registers:
        if r.name in drop or (banks is not None and r.name.startswith("Indirect")):
            continue
        if r.name == "Model Number":
            r = dataclasses.replace(r, default=number)
        if r.name == "Present Load" and current_limit is not None:
            r = Register("Present Current", 126, 2, "R", 0, -32768, 32767, signed=True)
        regs.append(dataclasses.replace(r, **changes.get(r.name, {})))
    if current_limit is not None:
        regs.append(Register("Current Limit", 38, 2, "RW", current_limit, 0, current_limit))
        # the range is Current Limit's (-Current Limit ~ Current Limit): a Data Limit error beyond it, as
        # for Goal PWM beyond PWM Limit; the static range is the register's
        regs.append(Register("Goal Current", 102, 2, "RW", 0, -32768, 32767, signed=True))
    regs.extend(add)
    return ControlTable(
        protocol=2,
        model_number=number,
        eeprom_end=64,
        size=size,
        registers=tuple(sorted(regs, key=lambda r: r.addr)),
        operating_modes=modes,
        indirect_banks=MX28_P2.indirect_banks if banks is None else banks,
    )


def _x330_indirect() -> tuple[Register, ...]:
    """XL330 / XC330 "Indirect Address 1 ~ 20" (168..206, targets 64 ~ 227) and "Indirect Data 1 ~ 20"
    (208..227)."""
    addrs = tuple(
        Register(f"Indirect Address {k + 1}", 168 + 2 * k, 2, "RW", 208 + k, 64, 227) for k in range(20)
    )
    datas = tuple(Register(f"Indirect Data {k + 1}", 208 + k, 1, "RW", 0, 0, 255) for k in range(20))
    return addrs + datas


_STARTUP = Register("Startup Configuration", 60, 1, "RW", 0, 0, 3)
_BACKUP = Register("Backup Ready", 147, 1, "R", 0, 0, 1)
_X330 = dict(
    drop=("Acceleration Limit",),
    banks=((168, 208, 20),),
    size=228,
    modes=(0, 1, 3, 4, 5, 16),
)


def _x330(number: int, current_limit: int, velocity_limit: int, shutdown: int) -> ControlTable:
    # XL330-M288 / XC330-M288 EEPROM tables: Baud Rate 0 ~ 6, Protocol Type 2 ~ 22, Temperature Limit 70,
    # Max/Min Voltage Limit 70 / 35 (31 ~ 70), PWM Slope(62), Startup Configuration(60), Backup Ready(147)
    table = _derive(
        number,
        changes={
            "Baud Rate": {"hi": 6},
            "Protocol Type": {"lo": 2, "hi": 22},
            "Temperature Limit": {"default": 70},
            "Max Voltage Limit": {"default": 70, "lo": 31, "hi": 70},
            "Min Voltage Limit": {"default": 35, "lo": 31, "hi": 70},
            "Velocity Limit": {"default": velocity_limit, "hi": 2047},
            "Shutdown": {"default": shutdown},
        },
        add=(_STARTUP, Register("PWM Slope", 62, 1, "RW", 140, 1, 255), _BACKUP, *_x330_indirect()),
        current_limit=current_limit,
        **_X330,  # type: ignore[arg-type]
    )
    return table


def _models() -> dict[int, FirmwareModel]:
    mx28 = FirmwareModel("MX-28(2.0)", 30, MX28_P2, MotorParams(), backlash=MX28_BACKLASH)
    mx64 = FirmwareModel(
        "MX-64(2.0)",
        311,
        _derive(311, changes={"Velocity Limit": {"default": 435}}, current_limit=1941),
        _motor(6.0, 4.1, 63.0, 12.0, 200.0, 0.0120 / 200.0**2),
        current_unit=3.36e-3,
        backlash=_MX_PLAY,
    )
    mx106 = FirmwareModel(
        "MX-106(2.0)",
        321,
        _derive(321, changes={"Velocity Limit": {"default": 360}}, current_limit=2047),
        _motor(8.4, 5.2, 45.0, 12.0, 225.0, 0.0266 / 225.0**2),
        current_unit=3.36e-3,
        backlash=_MX_PLAY,
    )
    xm430 = FirmwareModel(
        "XM430-W350",
        1020,
        _derive(
            1020,
            changes={"Velocity Limit": {"default": 350}, "Position P Gain": {"default": 800}},
            current_limit=1193,
        ),
        _motor(4.1, 2.3, 46.0, 12.0, 353.5, 8.7e-8),
        current_unit=2.69e-3,
        backlash=_X_PLAY,
    )
    xl430 = FirmwareModel(
        "XL430-W250",
        1060,
        _derive(
            1060,
            changes={
                "Temperature Limit": {"default": 72},
                "Max Voltage Limit": {"default": 140, "lo": 60, "hi": 140},
                "Min Voltage Limit": {"default": 60, "lo": 60, "hi": 140},
                "Velocity Limit": {"default": 265},
            },
            drop=("Acceleration Limit",),
            add=(_STARTUP, _BACKUP),
            modes=(1, 3, 4, 16),
        ),
        _motor(1.5, 1.4, 61.0, 12.0, 258.5, 8.7e-8),
        k_e_nominal=12.0 / (61.0 * RPM),
    )
    xl330 = FirmwareModel(
        "XL330-M288",
        1200,
        _x330(1200, 1750, 445, 53),
        _motor(0.52, 1.47, 103.0, 5.0, 288.4, 0.0018 / 288.4**2),
        current_unit=1e-3,
    )
    xc330 = FirmwareModel(
        "XC330-M288",
        1240,
        _x330(1240, 2352, 350, 52),
        _motor(0.93, 1.80, 81.0, 5.0, 288.35, 0.0018 / 288.4**2),
        current_unit=1e-3,
    )
    return {m.model_number: m for m in (mx28, mx64, mx106, xm430, xl430, xl330, xc330)}


FIRMWARE_MODELS: dict[int, FirmwareModel] = _models()


def _key(name: str) -> str:
    return "".join(ch for ch in name.upper() if ch.isalnum())


def firmware_model(name: str) -> FirmwareModel:
    """A served model by name (case and punctuation ignored; "MX-64" is the 2.0 firmware); ValueError
    naming the choices otherwise."""
    key = _key(name)
    for m in FIRMWARE_MODELS.values():
        full = _key(m.name)
        if key in (full, full.removesuffix("20")):
            return m
    names = ", ".join(m.name for m in FIRMWARE_MODELS.values())
    raise ValueError(f"model {name!r} is not one the emulator serves; use one of {names}")


def model_names() -> tuple[str, ...]:
    return tuple(m.name for m in FIRMWARE_MODELS.values())
