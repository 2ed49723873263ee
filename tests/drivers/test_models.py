"""The shipped model files against their ROBOTIS e-manual pages (ROBOTIS-GIT/emanual), section by section.

Every expected number below was read off the e-manual page named in its case, not off the model files:
"Specifications" (gear ratio, stall torque / current and no-load speed at the rated supply, input voltage,
operating modes), "Control Table of EEPROM Area" / "Control Table of RAM Area" (address, size, access,
initial value, range, unit) and the "Current Limit(38)" / "Goal Current(102)" sections (current unit).
"""

from __future__ import annotations

import math

import pytest

from drivers.control_table import Area, Encoding
from drivers.models import MODELS, model_by_name, model_by_number

RPM = 2.0 * math.pi / 60.0

# (e-manual page; model number; gear ratio; (stall N m, stall A, no-load rpm, at V); input voltage range;
#  current unit [A] (None: Present Load, no current sensing); Current Limit(38) max; Baud Rate(8) max code;
#  operating modes of "Operating Mode(11)")
SPECS = {
    "MX-28(2.0)": (
        "docs/en/dxl/mx/mx-28-2.md",
        30,
        193.0,
        (2.5, 1.4, 55, 12.0),
        (10.0, 14.8),
        None,
        None,
        7,
        (1, 3, 4, 16),
    ),
    "MX-64(2.0)": (
        "docs/en/dxl/mx/mx-64-2.md",
        311,
        200.0,
        (6.0, 4.1, 63, 12.0),
        (10.0, 14.8),
        3.36e-3,
        1941,
        7,
        (0, 1, 3, 4, 5, 16),
    ),
    "MX-106(2.0)": (
        "docs/en/dxl/mx/mx-106-2.md",
        321,
        225.0,
        (8.4, 5.2, 45, 12.0),
        (10.0, 14.8),
        3.36e-3,
        2047,
        7,
        (0, 1, 3, 4, 5, 16),
    ),
    "XM430-W350": (
        "docs/en/dxl/x/xm430-w350.md",
        1020,
        353.5,
        (4.1, 2.3, 46, 12.0),
        (10.0, 14.8),
        2.69e-3,
        1193,
        7,
        (0, 1, 3, 4, 5, 16),
    ),
    "XL430-W250": (
        "docs/en/dxl/x/xl430-w250.md",
        1060,
        258.5,
        (1.5, 1.4, 61, 12.0),
        (6.5, 12.0),
        None,
        None,
        7,
        (1, 3, 4, 16),
    ),
    "XL330-M288": (
        "docs/en/dxl/x/xl330-m288.md",
        1200,
        288.4,
        (0.52, 1.47, 103, 5.0),
        (3.7, 6.0),
        1e-3,
        1750,
        6,
        (0, 1, 3, 4, 5, 16),
    ),
    "XC330-M288": (
        "docs/en/dxl/x/xc330-m288.md",
        1240,
        288.35,
        (0.93, 1.80, 81, 5.0),
        (3.7, 6.0),
        1e-3,
        2352,
        6,
        (0, 1, 3, 4, 5, 16),
    ),
}

# Control table rows every shipped Protocol 2.0 model has at the same place (each page's EEPROM / RAM
# tables): name -> (address, size, access, unit as (SI scale, SI unit), signed)
TICK = 2.0 * math.pi / 4096.0  # "1 [pulse]", 4096 [pulse/rev] (Specifications: Resolution)
VEL = 0.229 * RPM  # "0.229 [rev/min]"
COMMON = {
    "model_number": (0, 2, "R", (1.0, ""), False),
    "id": (7, 1, "RW", (1.0, ""), False),
    "baud_rate": (8, 1, "RW", (1.0, ""), False),
    "return_delay_time": (9, 1, "RW", (2e-6, "s"), False),  # "2 [usec]"
    "operating_mode": (11, 1, "RW", (1.0, ""), False),
    "homing_offset": (20, 4, "RW", (TICK, "rad"), True),
    "temperature_limit": (31, 1, "RW", (1.0, "degC"), False),
    "max_voltage_limit": (32, 2, "RW", (0.1, "V"), False),  # "0.1 [V]"
    "min_voltage_limit": (34, 2, "RW", (0.1, "V"), False),
    "pwm_limit": (36, 2, "RW", (1 / 885, "duty"), False),  # "0.113 [%]", 885 = 100 %
    "velocity_limit": (44, 4, "RW", (VEL, "rad/s"), False),
    "max_position_limit": (48, 4, "RW", (TICK, "rad"), False),
    "min_position_limit": (52, 4, "RW", (TICK, "rad"), False),
    "shutdown": (63, 1, "RW", (1.0, ""), False),
    "torque_enable": (64, 1, "RW", (1.0, ""), False),
    "status_return_level": (68, 1, "RW", (1.0, ""), False),
    "hardware_error_status": (70, 1, "R", (1.0, ""), False),
    "bus_watchdog": (98, 1, "RW", (0.02, "s"), True),  # "20 [msec]"
    "goal_pwm": (100, 2, "RW", (1 / 885, "duty"), True),
    "goal_velocity": (104, 4, "RW", (VEL, "rad/s"), True),
    "goal_position": (116, 4, "RW", (TICK, "rad"), True),
    "realtime_tick": (120, 2, "R", (1e-3, "s"), False),  # "1 [msec]"
    "present_pwm": (124, 2, "R", (1 / 885, "duty"), True),
    "present_velocity": (128, 4, "R", (VEL, "rad/s"), True),
    "present_position": (132, 4, "R", (TICK, "rad"), True),
    "present_input_voltage": (144, 2, "R", (0.1, "V"), False),
    "present_temperature": (146, 1, "R", (1.0, "degC"), False),
}


def test_every_listed_model_is_shipped_and_nothing_else():
    assert sorted(m.name for m in MODELS.values()) == sorted(SPECS)


@pytest.mark.parametrize("name", sorted(SPECS))
def test_specifications(name):
    page, number, gear, (tau, amps, rpm, volts), supply, _, _, _, modes = SPECS[name]
    m = model_by_name(name)
    assert m is not None and m.emanual == page
    assert m.model_number == number and m.table.model_number == number  # Model Number(0) initial value
    assert m.protocol == 2 and m.table.protocol == 2
    assert m.gear_ratio == gear  # Specifications: Gear Ratio
    assert (m.stall.torque, m.stall.current, m.stall.voltage) == (tau, amps, volts)  # Stall Torque
    assert m.stall.no_load_speed == pytest.approx(rpm * RPM)  # No Load Speed
    assert m.supply_range == supply  # Specifications: Input Voltage
    assert m.operating_modes == modes  # Specifications: Operating Modes / Operating Mode(11)
    assert m.pwm_limit == 885  # PWM Limit(36): initial value and range 0 ~ 885
    # motor constants at the joint, from the stall point (k_t = tau/I, R = V/I, k_e = V/omega_0)
    assert m.k_t == pytest.approx(tau / amps)
    assert m.resistance == pytest.approx(volts / amps)
    assert m.k_e == pytest.approx(volts / (rpm * RPM))


@pytest.mark.parametrize("name", sorted(SPECS))
def test_common_registers(name):
    table = model_by_name(name).table
    for reg, (addr, size, access, (scale, unit), signed) in COMMON.items():
        r = table[reg]
        assert (r.address, r.size, r.access) == (addr, size, access), reg
        assert r.scale == pytest.approx(scale) and r.unit == unit, reg
        assert (r.encoding is Encoding.TWOS) == signed, reg
        assert r.area is (Area.EEPROM if addr < 64 else Area.RAM), reg  # EEPROM below Torque Enable(64)


@pytest.mark.parametrize("name", sorted(SPECS))
def test_current_registers(name):
    """Current Limit(38), Goal Current(102), Present Current(126) in the model's unit ("about 2.69 [mA]"
    on the XM430-W350 ...); on models without current sensing 126 is Present Load, 0.1 [%]."""
    _, _, _, _, _, unit, limit, _, _ = SPECS[name]
    m = model_by_name(name)
    t = m.table
    if unit is None:
        assert not m.has_current_mode
        assert "current_limit" not in t and "goal_current" not in t and "present_current" not in t
        load = t["present_load"]
        assert (load.address, load.size, load.scale, load.unit) == (126, 2, 1e-3, "fraction")
        assert (load.lo, load.hi) == (-1000, 1000)
        return
    assert m.has_current_mode
    assert m.current_unit == pytest.approx(unit) and m.current_limit == limit
    assert m.current_limit_a == pytest.approx(unit * limit)
    cl, gc, pc = t["current_limit"], t["goal_current"], t["present_current"]
    assert (cl.address, cl.size, cl.access, cl.lo, cl.hi) == (38, 2, "RW", 0, limit)
    assert (gc.address, gc.size, gc.access, gc.encoding) == (102, 2, "RW", Encoding.TWOS)
    assert (gc.lo, gc.hi) == (-limit, limit)  # "-Current Limit(38) ~ Current Limit(38)"
    assert (pc.address, pc.size, pc.access, pc.encoding) == (126, 2, "R", Encoding.TWOS)
    for r in (cl, gc, pc):
        assert r.unit == "A" and r.scale == pytest.approx(unit)
    assert pc.to_si(pc.encode(-100)) == pytest.approx(-100 * unit)


@pytest.mark.parametrize("name", sorted(SPECS))
def test_baud_codes(name):
    """Baud Rate(8): 0 9600, 1 57600, 2 115200, 3 1M, 4 2M, 5 3M, 6 4M, 7 4.5M; the X330 pages stop at 6."""
    top = SPECS[name][7]
    codes = model_by_name(name).baud_codes
    full = {
        0: 9600,
        1: 57600,
        2: 115200,
        3: 1_000_000,
        4: 2_000_000,
        5: 3_000_000,
        6: 4_000_000,
        7: 4_500_000,
    }
    assert dict(codes) == {c: b for c, b in full.items() if c <= top}
    assert model_by_name(name).table["baud_rate"].hi == top


def test_model_specific_rows():
    """Rows that differ between pages: Acceleration Limit(40) on the MX(2.0) and this XM430 page;
    Startup Configuration(60) on the XL430 and X330; PWM Slope(62) on the X330 only; voltage limits."""
    assert model_by_name("MX-64(2.0)").table["acceleration_limit"].address == 40
    assert "acceleration_limit" not in model_by_name("XL330-M288").table
    for name in ("XL430-W250", "XL330-M288", "XC330-M288"):
        assert model_by_name(name).table["startup_configuration"].address == 60
    assert model_by_name("XL330-M288").table["pwm_slope"].address == 62
    assert "pwm_slope" not in model_by_name("XL430-W250").table
    # Max/Min Voltage Limit ranges: XL330 31 ~ 70, XL430 60 ~ 140, MX-64(2.0) 95 ~ 160 (0.1 V)
    assert (model_by_name("XL330-M288").table["max_voltage_limit"].lo,) == (31,)
    assert model_by_name("XL330-M288").table["max_voltage_limit"].hi == 70
    assert model_by_name("XL430-W250").table["min_voltage_limit"].hi == 140
    assert model_by_name("MX-64(2.0)").table["max_voltage_limit"].hi == 160


def test_lookup_by_number_and_name():
    assert model_by_number(1020).name == "XM430-W350"
    assert model_by_name("xm430w350").model_number == 1020
    assert model_by_name("MX-64").model_number == 311  # "MX-64" means the 2.0 firmware
    assert model_by_name("AX-12A") is None
    from drivers.errors import UnsupportedServo

    with pytest.raises(UnsupportedServo):
        model_by_number(12)


def test_mx28_keeps_its_historical_motor_constants():
    """The MX-28 file's [motor] (k_t 1.79, k_e 2.08, R 8.6: facts/dynamixel-mx28.md) so that the pendulum
    default run keeps its numbers; other models derive theirs from the stall point."""
    mx28 = model_by_name("MX-28(2.0)").motor_model()
    assert (mx28.k_t, mx28.k_e, mx28.R) == (1.79, 2.08, 8.6)
    xl330 = model_by_name("XL330-M288").motor_model()
    assert xl330.k_t == pytest.approx(0.52 / 1.47)
    resistance = xl330.R
    assert resistance == pytest.approx(5.0 / 1.47)
