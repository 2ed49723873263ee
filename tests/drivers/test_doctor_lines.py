"""Issue 28: every `doctor` line shows the register it names, for every shipped servo model.

Each model of drivers/models/*.toml (read here with tomllib, not through drivers.models) is emulated on
its own bus (sim_backend.firmware_models: the emulator's own control table). Every register doctor reads
is first set to a value no other of them holds, so a line that shows another register's value (or the
right register decoded with another's unit) differs from the text the test writes from the emulator's
register, read by its e-manual name. Units and texts from the e-manual: Return Delay Time 2 us/LSB, Bus
Watchdog 20 ms/LSB (-1: tripped), PWM Limit in 1/885 of full duty, voltages 0.1 V/LSB, Homing Offset
4096 ticks/rev, Hardware Error Status bits 0 input voltage, 2 overheating, 3 motor encoder, 4 electrical
shock, 5 overload; Baud Rate (8) codes.

Planted by hand and seen failing (then restored): `pwm = reg("temperature_limit")` in
hil/commands/doctor.py `_doctor_checks` (the PWM limit line showing another register): every model's
case of test_each_doctor_line_shows_the_register_it_names fails ('PWM limit' shows 77 (9 %), the
emulator's PWM Limit is 555), and so does the CLI test."""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

import pytest

from drivers.dynamixel import Bus
from hil.cli import main
from hil.clock import RealClock, VirtualClock
from hil.commands.doctor import _doctor_checks
from sim_backend import EmulatedPortHandler, EmulatorConfig, build_bus
from sim_backend.transport import EmulatedBus
from tests.drivers.pty_thread import served

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs Linux ptys")
MODEL_FILES = sorted((Path(__file__).resolve().parents[2] / "drivers" / "models").glob("*.toml"))
MODEL_NAMES = [tomllib.loads(p.read_text())["name"] for p in MODEL_FILES]
BAUD_CODES = {0: 9600, 1: 57600, 2: 115200, 3: 1_000_000, 4: 2_000_000, 5: 3_000_000, 6: 4_000_000}
MODE_NAMES = {
    0: "current",
    1: "velocity",
    3: "position",
    4: "extended position",
    5: "current-based",
    16: "PWM",
}
HW_BITS = {
    0: "input voltage error",
    2: "overheating",
    3: "motor encoder error",
    4: "electrical shock",
    5: "overload",
}


def test_every_shipped_model_is_covered() -> None:
    assert len(MODEL_NAMES) >= 7 and "MX-28(2.0)" in MODEL_NAMES


def _distinct(servo: object) -> dict[str, int]:
    """Values no two of doctor's registers share, each inside the model's own range (the voltage limits
    of an XL330 are 3.1-7.0 V, an MX-28's 9.5-16 V)."""
    table = servo.table  # type: ignore[attr-defined]
    vmax = table["Max Voltage Limit"].hi - 1
    vmin = table["Min Voltage Limit"].lo + 2
    return {
        "Return Delay Time": 3,
        "Drive Mode": 4,  # time-based profile, normal direction
        "Operating Mode": 1,
        "Homing Offset": 1234,
        "Temperature Limit": 77,
        "Max Voltage Limit": vmax,
        "Min Voltage Limit": vmin,
        "PWM Limit": 555,
        "Status Return Level": 1,
        "Hardware Error Status": 0x24,
        "Bus Watchdog": 9,
        "Present Temperature": 41,
    }


def _servo_bus(model: str, clock: VirtualClock | RealClock, wire_timing: bool) -> EmulatedBus:
    emu = build_bus(EmulatorConfig(ids=(1,), model=model, baud=57600), clock, wire_timing=wire_timing)
    servo = emu.servo(1)
    for name, value in _distinct(servo).items():
        servo.poke(name, value)
    return emu


def _expected(servo: object, model: str) -> dict[str, str]:
    """Each doctor line's value, written from the emulator's registers."""

    def r(name: str) -> int:
        return int(servo.register(name))  # type: ignore[attr-defined]

    pwm, wd, off, mode, dm, hw = (
        r("PWM Limit"),
        r("Bus Watchdog"),
        r("Homing Offset"),
        r("Operating Mode"),
        r("Drive Mode"),
        r("Hardware Error Status"),
    )
    return {
        "firmware": f"{model} v{r('Firmware Version')}",
        "baud rate": f"{BAUD_CODES[r('Baud Rate')]} bps",
        "return delay": f"{2 * r('Return Delay Time')} us",
        "status return level": str(r("Status Return Level")),
        "operating mode": f"{mode} ({MODE_NAMES[mode]})",
        "PWM limit": f"{pwm} ({round(100 * pwm / 885)} %)",
        "bus watchdog": "tripped (-1)" if wd == -1 else f"{20 * wd} ms" if wd else "off",
        "homing offset": f"{off} ticks ({off * 360 / 4096:.1f} deg)",
        "drive mode": f"{dm} ({'reverse' if dm & 1 else 'normal'}"
        + (", time-based profile)" if dm & 4 else ")"),
        "voltage": f"{r('Present Input Voltage') / 10:.1f} V",
        "temperature": f"{r('Present Temperature')} degC (limit {r('Temperature Limit')})",
        "hardware errors": ", ".join(n for b, n in HW_BITS.items() if hw >> b & 1) or "none",
    }


@pytest.mark.parametrize("model", MODEL_NAMES)
def test_each_doctor_line_shows_the_register_it_names(model: str) -> None:
    emu = _servo_bus(model, VirtualClock(), wire_timing=False)
    bus = Bus.open(EmulatedPortHandler(emu), 57600, 2)
    checks = _doctor_checks(bus, bus.ping_info(1))
    want = _expected(emu.servo(1), model)
    got = {c.name: c.value for c in checks}
    assert got == want


@pytest.mark.realtime  # a pty served by a thread in real time: a loaded host decides it
@linux_only
@pytest.mark.parametrize("model", ["MX-28(2.0)", "XM430-W350"])
def test_the_printed_doctor_lines_show_the_registers_they_name(
    model: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """`tbg-hil doctor` on a pty: each printed line is `STATUS name value[  -> fix | (note)]`."""
    emu = _servo_bus(model, RealClock(), wire_timing=True)
    with served(emu) as path:
        code = main(["doctor", "--port", path, "--id", "1", "--baud", "57600", "--protocol", "2",
                     "--reply-margin-ms", "50"])  # fmt: skip
    out = capsys.readouterr().out.splitlines()
    want = _expected(emu.servo(1), model)
    assert code == 1  # 57600 bps, a 6 us return delay and the latched errors need fixing
    assert out[0] == f"servo ID 1 on {path}, 57600 bps, protocol 2"
    lines = {line[6:26].strip(): line for line in out[1:]}
    assert set(lines) == {"latency timer", *want}
    for name, value in want.items():
        body = lines[name][6:]
        assert body[:20].rstrip() == name and body[21:].split("  ")[0] == value, lines[name]
    assert lines["PWM limit"].startswith("  OK  PWM limit")
    assert lines["return delay"].startswith("  FIX return delay") and "-> set to 0" in lines["return delay"]
    assert lines["hardware errors"].startswith("  FIX hardware errors")
    assert (
        f"-> remove the cause, then clear it: `tbg-hil reboot --port {path} --id 1`"
        in lines["hardware errors"]
    )
    # operating mode is OK either way: configuring switches it, which the note in parentheses says
    assert (
        lines["operating mode"].startswith("  OK  operating mode")
        and "(the driver switches it to" in lines["operating mode"]
    )
