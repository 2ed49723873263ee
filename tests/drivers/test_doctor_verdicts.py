"""`doctor`'s verdicts: which value is OK and which needs a FIX, at each boundary, and the fix it prints.

The thresholds a user relies on, written here: 1 kHz needs >= 1 Mbps; Return Delay Time 0; Status Return
Level 1 or 2 (0 answers pings only); a PWM Limit of 0 blocks all torque; Bus Watchdog -1 is tripped;
Homing Offset 0 and Drive Mode's Reverse bit (bit 0) clear (`run` refuses anything else); the supply
inside the Min/Max Voltage Limit and the model's rated range (its e-manual); the temperature 10 degC
under its limit or more; no latched hardware error. The registers are set on the lock-step emulator
and read by doctor through real dynamixel-sdk bytes; the supply is the emulated plant's."""

from __future__ import annotations

import sys
import tomllib

import pytest

from drivers.dynamixel import Bus, PingResult
from drivers.errors import FirmwareUnsupported
from hil.cli import main
from hil.clock import RealClock, VirtualClock
from hil.commands.doctor import Check, _doctor_checks
from hil.errors import UserError
from sim_backend import EmulatedPortHandler, EmulatorConfig, build_bus
from sim_backend.physics import PhysicsParams
from sim_backend.plant import MotorParams
from tests.drivers.pty_thread import served
from tests.drivers.test_doctor_lines import MODE_NAMES, MODEL_FILES

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs Linux ptys")
CONFIGURED = {"Return Delay Time": 0, "Operating Mode": 16, "Drive Mode": 0, "Homing Offset": 0}


def _checks(
    pokes: dict[str, int],
    baud: int = 1_000_000,
    supply: float = 12.0,
    model: str = "MX-28(2.0)",
    ambient: float = 25.0,
) -> dict[str, Check]:
    plant = PhysicsParams(motor=MotorParams(supply_voltage=supply), ambient_temperature=ambient)
    cfg = EmulatorConfig(ids=(1,), baud=baud, model=model, plant=plant)
    emu = build_bus(cfg, VirtualClock(), wire_timing=False)
    for name, value in {**CONFIGURED, **pokes}.items():
        emu.servo(1).poke(name, value)
    bus = Bus.open(EmulatedPortHandler(emu), baud, 2)
    return {c.name: c for c in _doctor_checks(bus, bus.ping_info(1))}


def test_a_configured_servo_at_1_mbps_is_all_ok() -> None:
    checks = _checks({})
    assert [n for n, c in checks.items() if not c.ok] == []
    assert all(c.status == "" for c in checks.values())
    assert checks["operating mode"].fix == ""  # already what the driver configures: nothing to say
    # nothing to fix, nothing said (the angle frame's two lines always name `setup`, shown as a note)
    frame = "`tbg-hil setup --port emu://bus0 --id 1` writes 0 and the normal direction; `run` refuses it"
    assert {n: c.fix for n, c in checks.items() if c.fix} == {"homing offset": frame, "drive mode": frame}
    assert checks["hardware errors"].value == "none" and checks["baud rate"].value == "1000000 bps"


def test_below_1_mbps_the_fix_is_setup_at_3_mbps() -> None:
    c = _checks({}, baud=57600)["baud rate"]
    assert not c.ok and c.value == "57600 bps"
    assert c.fix == "1 kHz needs >= 1 Mbps: `tbg-hil setup --port emu://bus0 --id 1 --new-baud 3000000`"


@pytest.mark.parametrize(("rd", "ok"), [(0, True), (1, False), (250, False)])
def test_return_delay_must_be_zero(rd: int, ok: bool) -> None:
    c = _checks({"Return Delay Time": rd})["return delay"]
    assert c.ok is ok and c.value == f"{2 * rd} us"
    assert c.fix == (
        "" if ok else "set to 0 (`tbg-hil setup` or `configure()` does it); each reply waits this long"
    )


@pytest.mark.parametrize("srl", [1, 2])
def test_status_return_level_1_or_2_answers_reads(srl: int) -> None:
    """(Level 0 answers PING only, so doctor's block READ gets no reply at all: the next test.)"""
    c = _checks({"Status Return Level": srl})["status return level"]
    assert c.ok and c.value == str(srl) and c.fix == ""


def test_a_servo_at_status_return_level_0_is_named_with_setup_as_the_fix() -> None:
    """It answered the PING that found it but answers no READ: the message names the level and the fix,
    not "check power and cabling" (the servo is powered and cabled: it just answered)."""
    with pytest.raises(UserError) as info:
        _checks({"Status Return Level": 0})
    assert str(info.value) == (
        "servo ID 1 on emu://bus0 answers PING but not READ: its Status Return Level is 0 (PING only; "
        "another program may have set it). `tbg-hil setup --port emu://bus0 --id 1` sets it back to 2 "
        "(`tbg-hil run` restores it when it configures the servo)"
    )


@pytest.mark.realtime  # a pty served by a thread in real time: a loaded host decides it
@linux_only
def test_setup_restores_status_return_level_2_and_then_doctor_reads_the_servo(
    capsys: pytest.CaptureFixture[str],
) -> None:
    emu = build_bus(EmulatorConfig(ids=(1,), baud=57600), RealClock(), wire_timing=True)
    emu.servo(1).poke("Status Return Level", 0)
    emu.servo(1).poke("Torque Enable", 1)
    margin = ["--reply-margin-ms", "50"]
    with served(emu) as path:
        assert main(["setup", "--port", path, "--id", "1", "--baud", "57600", *margin]) == 0
        out = capsys.readouterr().out
        assert "status return level 0 (PING only) -> 2: verified" in out
        assert emu.servo(1).register("Status Return Level") == 2
        assert emu.servo(1).register("Torque Enable") == 0
        assert main(["doctor", "--port", path, "--baud", "57600", "--id", "1", *margin]) == 1  # the baud FIX
    lines = capsys.readouterr().out.splitlines()
    assert "  OK  status return level  2" in lines


@pytest.mark.parametrize(
    ("model", "mode", "note"),
    [
        ("MX-28(2.0)", 3, "the driver switches it to 16 (PWM) when it configures"),
        ("MX-28(2.0)", 16, ""),
        ("XM430-W350", 16, "the driver switches it to 0 (current) when it configures"),
        ("XM430-W350", 0, ""),
        ("XM430-W350", 7, "the driver switches it to 0 (current) when it configures"),
        ("XM430-W350", 4, "the driver switches it to 0 (current) when it configures"),
        ("XM430-W350", 5, "the driver switches it to 0 (current) when it configures"),
        ("XM430-W350", 1, "the driver switches it to 0 (current) when it configures"),
    ],
)
def test_the_operating_mode_note_names_what_configuring_sets(model: str, mode: int, note: str) -> None:
    """Mode names from the e-manual's Operating Mode (11) table."""
    names = MODE_NAMES
    c = _checks({"Operating Mode": mode}, model=model)["operating mode"]
    assert c.ok and c.fix == note
    assert c.value == f"{mode} ({names.get(mode, '?')})"


@pytest.mark.parametrize(("pwm", "ok"), [(0, False), (1, True), (846, True), (885, True)])  # 846: 95.59 %
def test_a_pwm_limit_of_zero_blocks_all_torque(pwm: int, ok: bool) -> None:
    c = _checks({"PWM Limit": pwm})["PWM limit"]
    assert c.ok is ok and c.fix == ("" if ok else "0 blocks all torque")
    assert c.value == f"{pwm} ({round(100 * pwm / 885)} %)"


@pytest.mark.parametrize(
    ("wd", "text", "ok"), [(-1, "tripped (-1)", False), (0, "off", True), (1, "20 ms", True)]
)
def test_a_tripped_watchdog_needs_configuring(wd: int, text: str, ok: bool) -> None:
    c = _checks({"Bus Watchdog": wd})["bus watchdog"]
    assert (c.value, c.ok) == (text, ok)
    assert c.fix == ("" if ok else "the host went silent with torque on; configuring clears it (writes 0)")


def test_a_homing_offset_or_the_reverse_bit_is_a_fix_by_setup() -> None:
    fix = "`tbg-hil setup --port emu://bus0 --id 1` writes 0 and the normal direction; `run` refuses it"
    assert _checks({})["homing offset"].ok and _checks({})["drive mode"].ok
    off = _checks({"Homing Offset": -2048})["homing offset"]
    assert not off.ok and off.fix == fix and off.value == "-2048 ticks (-180.0 deg)"
    rev = _checks({"Drive Mode": 1})["drive mode"]
    assert not rev.ok and rev.fix == fix and rev.value == "1 (reverse)"
    timed = _checks({"Drive Mode": 4})["drive mode"]
    assert timed.ok and timed.value == "4 (normal, time-based profile)"


@pytest.mark.parametrize(
    ("supply", "vmin", "vmax", "ok"),
    [
        (12.0, 95, 160, True),
        (10.0, 95, 160, True),  # the MX-28's rated 10.0-14.8 V (e-manual, Specifications)
        (9.9, 95, 160, False),
        (12.0, 125, 160, False),  # under Min Voltage Limit
        (12.0, 95, 115, False),  # over Max Voltage Limit
        (12.0, 120, 120, True),  # both limits inclusive
    ],
)
def test_the_supply_must_be_inside_the_limits_and_the_rated_range(
    supply: float, vmin: int, vmax: int, ok: bool
) -> None:
    c = _checks({"Min Voltage Limit": vmin, "Max Voltage Limit": vmax}, supply=supply)["voltage"]
    assert c.value == f"{supply:.1f} V" and c.ok is ok
    want = (
        f"supply 10-14.8 V for the MX-28(2.0) (limits {vmin / 10:.1f}-{vmax / 10:.1f} V); "
        "its motor constants are rated at 12 V"
    )
    assert c.fix == ("" if ok else want)


# each model's rated supply (e-manual Specifications: "Operating Voltage" / "Input Voltage")
RATED = {"XL330-M288": (3.7, 6.0), "XL430-W250": (6.5, 12.0), "XM430-W350": (10.0, 14.8)}


@pytest.mark.parametrize("model", sorted(RATED))
def test_the_supply_is_judged_by_the_models_own_rated_range(model: str) -> None:
    lo, hi = RATED[model]
    limits = {"Min Voltage Limit": round(lo * 10) - 5, "Max Voltage Limit": round(hi * 10) + 5}
    for supply, ok in [(lo, True), (hi, True), (round(lo - 0.2, 1), False), (round(hi + 0.2, 1), False)]:
        c = _checks(limits, supply=supply, model=model)["voltage"]
        assert c.ok is ok, (model, supply, c.fix)
        if not ok:
            assert f"supply {lo:g}-{hi:g} V for the {model}" in c.fix


@pytest.mark.parametrize(
    ("temp", "limit", "ok"), [(25, 80, True), (69, 80, True), (70, 80, False), (81, 80, False)]
)
def test_the_temperature_must_be_10_degc_under_its_limit(temp: int, limit: int, ok: bool) -> None:
    c = _checks({"Temperature Limit": limit}, ambient=temp)["temperature"]
    assert c.value == f"{temp} degC (limit {limit})" and c.ok is ok
    assert c.fix == ("" if ok else "let it cool; reduce duty")


def test_a_latched_hardware_error_is_named_with_the_reboot_fix() -> None:
    c = _checks({"Hardware Error Status": 0x01})["hardware errors"]
    assert not c.ok and c.value == "input voltage error"
    assert c.fix == "remove the cause, then clear it: `tbg-hil reboot --port emu://bus0 --id 1`"
    c = _checks({"Hardware Error Status": 0x48})["hardware errors"]  # bit 3 and an unknown bit 6
    assert not c.ok and c.value == "motor encoder error, unknown bits 0x40"


def test_a_model_this_tool_does_not_drive_is_one_fix_naming_the_models() -> None:
    emu = build_bus(EmulatorConfig(ids=(1,), baud=1_000_000), VirtualClock(), wire_timing=False)
    bus = Bus.open(EmulatedPortHandler(emu), 1_000_000, 2)
    emu.counters.reset()
    (c,) = _doctor_checks(bus, PingResult(1, 12, 1, 2, 1_000_000))  # model 12: an AX-12A
    assert (c.name, c.value, c.ok) == ("model", "AX-12A", False)
    shipped = sorted(tomllib.loads(p.read_text())["name"] for p in MODEL_FILES)
    assert c.fix == "this tool drives " + ", ".join(shipped)
    assert sum(emu.counters.received.values()) == 0  # nothing read from a servo it does not know
    with pytest.raises(FirmwareUnsupported) as info:
        _doctor_checks(bus, PingResult(1, 29, 40, 2, 1_000_000))  # the MX-28's Protocol 1.0 firmware
    assert info.value.servo_id == 1 and str(info.value).startswith("servo ID 1 runs the MX-28 Protocol 1.0")


@pytest.mark.realtime  # a pty served by a thread in real time: a loaded host decides it
@linux_only
def test_doctor_without_an_id_checks_the_first_servo_and_exits_0_when_all_is_ok(
    capsys: pytest.CaptureFixture[str],
) -> None:
    emu = build_bus(EmulatorConfig(ids=(4, 2), baud=1_000_000), RealClock(), wire_timing=True)
    for sid in (4, 2):
        for name, value in CONFIGURED.items():
            emu.servo(sid).poke(name, value)
    with served(emu) as path:
        code = main(
            ["doctor", "--port", path, "--baud", "1000000", "--protocol", "2", "--reply-margin-ms", "50"]
        )
    out = capsys.readouterr().out.splitlines()
    assert code == 0
    assert out[0] == f"servo ID 2 on {path}, 1000000 bps, protocol 2"  # the lowest ID answers first
    assert all(line.startswith("  OK  ") for line in out[1:]), out
    assert "  OK  latency timer        none (no adapter)  (a pseudo-terminal: no USB adapter)" in out


@pytest.mark.realtime  # a pty served by a thread in real time: a loaded host decides it
@linux_only
def test_doctor_on_a_silent_bus_says_so(capsys: pytest.CaptureFixture[str]) -> None:
    emu = build_bus(EmulatorConfig(ids=(1,), baud=57600), RealClock(), wire_timing=True)
    emu.faults.mute(1)
    with served(emu) as path:
        code = main(
            ["doctor", "--port", path, "--baud", "57600", "--protocol", "2", "--reply-margin-ms", "50"]
        )
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert err == f"tbg-hil doctor: error: no servo answered on {path}: check power and cable"
