"""Every served model through the real dynamixel_sdk: its table, current mode, limits and overload.

Expected numbers are read off each model's ROBOTIS e-manual page (ROBOTIS-GIT/emanual, docs/en/dxl/...):
"Control Table of EEPROM Area" (Model Number initial value, Current Limit(38) initial value and range),
the "Goal Current(102)" section (unit, range -Current Limit ~ Current Limit), "Present Current(126)", the
Protocol 2.0 "Status Packet" error numbers (6 = Data Limit Error) and "Hardware Error Status(70)" bit 5
(Overload Error). The current loop's physics is checked against the DC-motor equation written out here.
"""

from __future__ import annotations

import pytest
from dynamixel_sdk import COMM_SUCCESS

from sim_backend.firmware_models import FIRMWARE_MODELS, firmware_model
from sim_backend.physics import InertiaLoad, PhysicsParams

# name -> (Model Number, current unit [A] or None, Current Limit initial value): e-manual EEPROM tables
EMANUAL = {
    "MX-28(2.0)": (30, None, None),
    "MX-64(2.0)": (311, 3.36e-3, 1941),
    "MX-106(2.0)": (321, 3.36e-3, 2047),
    "XM430-W350": (1020, 2.69e-3, 1193),
    "XL430-W250": (1060, None, None),
    "XL330-M288": (1200, 1e-3, 1750),
    "XC330-M288": (1240, 1e-3, 2352),
}
CURRENT_MODELS = [n for n, (_, unit, _) in EMANUAL.items() if unit is not None]
OPERATING_MODE, CURRENT_LIMIT, TORQUE_ENABLE, HW_ERROR = 11, 38, 64, 70
GOAL_PWM, GOAL_CURRENT, PRESENT_CURRENT = 100, 102, 126
DATA_LIMIT = 6


def _s16(v: int) -> int:
    return v - 65536 if v >= 32768 else v


def _rig(make_rig, name: str, inertia: float = 0.01, **kw):
    fm = firmware_model(name)
    plant = PhysicsParams(motor=fm.motor, load=InertiaLoad(inertia), **kw)
    return make_rig(model=name, plant=plant), fm


def test_every_model_is_served() -> None:
    assert sorted(m.name for m in FIRMWARE_MODELS.values()) == sorted(EMANUAL)


@pytest.mark.parametrize("name", sorted(EMANUAL))
def test_ping_and_table_answer_as_the_emanual_says(make_rig, name: str) -> None:
    r, _ = _rig(make_rig, name)
    number, unit, limit = EMANUAL[name]
    model, result, _ = r.ph.ping(r.port, 1)
    assert result == COMM_SUCCESS and model == number
    if unit is None:  # no current sensing: no Operating Mode 0, no Current Limit
        result, err = r.ph.write1ByteTxRx(r.port, 1, OPERATING_MODE, 0)
        assert result == COMM_SUCCESS and err == 4  # Data Range Error
        return
    value, result, _ = r.ph.read2ByteTxRx(r.port, 1, CURRENT_LIMIT)
    assert result == COMM_SUCCESS and value == limit


@pytest.mark.parametrize("name", CURRENT_MODELS)
def test_goal_current_beyond_current_limit_is_a_data_limit_error(make_rig, name: str) -> None:
    r, _ = _rig(make_rig, name)
    _, _, limit = EMANUAL[name]
    assert r.ph.write1ByteTxRx(r.port, 1, OPERATING_MODE, 0) == (COMM_SUCCESS, 0)
    assert r.ph.write2ByteTxRx(r.port, 1, GOAL_CURRENT, limit) == (COMM_SUCCESS, 0)
    assert r.ph.write2ByteTxRx(r.port, 1, GOAL_CURRENT, limit + 1) == (COMM_SUCCESS, DATA_LIMIT)
    assert r.ph.write2ByteTxRx(r.port, 1, GOAL_CURRENT, (-limit - 1) & 0xFFFF) == (
        COMM_SUCCESS,
        DATA_LIMIT,
    )
    # a lower Current Limit narrows it (torque off: EEPROM)
    assert r.ph.write2ByteTxRx(r.port, 1, CURRENT_LIMIT, 100) == (COMM_SUCCESS, 0)
    assert r.ph.write2ByteTxRx(r.port, 1, GOAL_CURRENT, 101) == (COMM_SUCCESS, DATA_LIMIT)


def _arm_current_mode(r, goal: int) -> None:
    assert r.ph.write1ByteTxRx(r.port, 1, OPERATING_MODE, 0) == (COMM_SUCCESS, 0)
    assert r.ph.write2ByteTxRx(r.port, 1, GOAL_CURRENT, goal & 0xFFFF) == (COMM_SUCCESS, 0)
    assert r.ph.write1ByteTxRx(r.port, 1, TORQUE_ENABLE, 1) == (COMM_SUCCESS, 0)


@pytest.mark.parametrize("name", CURRENT_MODELS)
def test_current_mode_delivers_goal_current_and_reports_it_quantized(make_rig, name: str) -> None:
    r, fm = _rig(make_rig, name, inertia=0.05)
    unit = EMANUAL[name][1]
    goal = round(0.2 / unit)  # 0.2 A, well inside every model's limits at low speed
    _arm_current_mode(r, goal)
    r.run(0.05)
    truth = r.bus.servo(1).true_state()
    assert truth.current == pytest.approx(goal * unit, rel=0.02)  # the ideal loop: I = Goal Current
    value, result, _ = r.ph.read2ByteTxRx(r.port, 1, PRESENT_CURRENT)
    assert result == COMM_SUCCESS
    assert _s16(value) == round(r.bus.servo(1).true_state().current / unit)  # rounded to the unit
    # the joint accelerates by k_t I / J (friction aside: the default Coulomb 0.03 N m and viscous)
    m = fm.motor
    j = m.reflected_inertia + 0.05
    assert truth.omega > 0.5 * (m.k_t * goal * unit - 0.03) / j * 0.05


@pytest.mark.parametrize("name", ["XM430-W350", "XL330-M288"])
def test_the_supply_bounds_the_current_at_speed(make_rig, name: str) -> None:
    """|I| <= (V d_max - k_e |omega|) / R: at full Current Limit a light joint runs up until the back-EMF
    leaves no voltage for more current; the current there is what the equation says."""
    r, fm = _rig(make_rig, name, inertia=0.002)
    _arm_current_mode(r, EMANUAL[name][2])
    r.run(1.5)
    t = r.bus.servo(1).true_state()
    m = fm.motor
    bound = (m.supply_voltage * 1.0 - m.k_e * abs(t.omega)) / m.resistance
    assert t.current == pytest.approx(bound, abs=0.02 * EMANUAL[name][2] * EMANUAL[name][1])
    assert t.current < 0.9 * EMANUAL[name][2] * EMANUAL[name][1]  # well below the asked current


def test_overload_while_current_limited_trips_hardware_error_bit_5(make_rig) -> None:
    """A stalled joint held at Current Limit: Overload Error (bit 5) after the firmware's overload time,
    torque off, Alert bit in every status packet (e-manual "Hardware Error Status(70)", "Shutdown(63)")."""
    from sim_backend.plant import FrictionParams

    fm = firmware_model("XL330-M288")
    # a joint held by 1 N m of friction against the XL330's 0.52 N m stall torque: it cannot move
    stuck = FrictionParams(coulomb=1.0, viscous=0.0, smoothing_velocity=0.02)
    plant = PhysicsParams(motor=fm.motor, load=InertiaLoad(0.01), friction=stuck)
    r = make_rig(model="XL330-M288", plant=plant)
    _arm_current_mode(r, 1750)
    r.run(1.0)
    assert r.bus.servo(1).true_state().hardware_error == 0
    r.run(1.5)
    t = r.bus.servo(1).true_state()
    assert t.hardware_error & 0x20 and not t.torque_enable and t.bridge_open
    value, result, err = r.ph.read1ByteTxRx(r.port, 1, HW_ERROR)
    assert result == COMM_SUCCESS and value & 0x20 and err & 0x80
