"""`doctor`'s latency line and its printed report, in lock step (issue 28, round 5: the realtime-tier pty
tests were the only ones to reach them, so the mutation run's selection left them unchecked).

The latency check is drivers.latency's report turned into one doctor line: "unknown" off Linux (or on
an adapter without a sysfs timer) with the PING round trip measured on the bus, the platform's fix and
status "?" (never OK); "none (no adapter)" on a pty; the timer's value in ms where sysfs has it (a
sysfs tree written here). The layout is the one the README shows: two spaces, OK / FIX / ? padded to
three, the name padded to 20, the value, then `  -> fix` on a FIX or `  (note)` on an OK."""

from __future__ import annotations

import functools
import re
from pathlib import Path

import pytest

from drivers import latency
from drivers.dynamixel import Bus
from hil.cli import build_parser
from hil.clock import VirtualClock
from hil.commands import doctor
from hil.commands.doctor import Check, _latency_check, report_lines
from sim_backend import EmulatedPortHandler, EmulatorConfig, build_bus


def _bus() -> Bus:
    emu = build_bus(EmulatorConfig(ids=(1,), baud=57600), VirtualClock(), wire_timing=False)
    return Bus.open(EmulatedPortHandler(emu), 57600, 2)


@pytest.mark.parametrize(("system", "port"), [("Darwin", "/dev/cu.usbserial-FT1ABCDE"), ("Windows", "COM3")])
def test_an_unreadable_latency_timer_is_unknown_with_the_round_trip_and_the_platform_fix(
    monkeypatch: pytest.MonkeyPatch, system: str, port: str
) -> None:
    monkeypatch.setattr(latency, "_system", lambda: system)
    bus = _bus()
    check = _latency_check(port, bus, 1)
    m = re.fullmatch(r"unknown \(PING round trip (\d+\.\d) ms\)", check.value)
    assert check.name == "latency timer" and m is not None, check.value
    assert bus.round_trip_ms is not None and m.group(1) == f"{bus.round_trip_ms:.1f}"  # measured, this bus
    assert not check.ok and check.status == "?"
    assert latency.platform_advice(system) in check.fix and "16 ms" in check.fix
    (line,) = report_lines([check])
    assert line == f"  ? latency timer        {check.value}  -> {check.fix}"


def test_on_a_pty_the_latency_line_says_no_adapter() -> None:
    check = _latency_check("/dev/pts/77", _bus(), 1)
    assert (check.name, check.value, check.ok, check.status) == (
        "latency timer",
        "none (no adapter)",
        True,
        "",
    )
    assert report_lines([check]) == [
        "  OK  latency timer        none (no adapter)  (a pseudo-terminal: no USB adapter)"
    ]


@pytest.mark.parametrize(
    ("timer", "fix"), [(1, "latency timer 1 ms"), (16, "latency timer lowered 16 -> 1 ms")]
)
def test_a_sysfs_timer_is_shown_in_ms_and_lowered_to_1(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, timer: int, fix: str
) -> None:
    (tmp_path / "ttyUSB7").mkdir()
    (tmp_path / "ttyUSB7" / "latency_timer").write_text(f"{timer}\n")
    monkeypatch.setattr(latency, "_system", lambda: "Linux")
    monkeypatch.setattr(
        doctor, "ensure_low_latency", functools.partial(latency.ensure_low_latency, sysfs_root=tmp_path)
    )
    check = _latency_check("/dev/ttyUSB7", _bus(), 1)
    assert (check.value, check.ok, check.fix, check.status) == ("1 ms", True, fix, "")
    assert (tmp_path / "ttyUSB7" / "latency_timer").read_text().strip() == "1"


def test_the_report_layout_status_name_value_then_fix_or_note() -> None:
    checks = [
        Check("baud rate", "57600 bps", False, "tbg-hil setup --baud 3000000"),
        Check("return delay", "0 us", True),
        Check("operating mode", "3 (position)", True, "configuring sets current or PWM"),
        Check("a name longer than twenty", "x", True),
    ]
    assert report_lines(checks) == [
        "  FIX baud rate            57600 bps  -> tbg-hil setup --baud 3000000",
        "  OK  return delay         0 us",
        "  OK  operating mode       3 (position)  (configuring sets current or PWM)",
        "  OK  a name longer than twenty x",
    ]


def test_doctor_takes_an_optional_integer_id() -> None:
    parser = build_parser()
    args = parser.parse_args(["doctor", "--port", "/dev/ttyUSB0"])
    assert args.id is None and args.command == "doctor" and callable(args.func)
    assert parser.parse_args(["doctor", "--port", "/dev/ttyUSB0", "--id", "7"]).id == 7
