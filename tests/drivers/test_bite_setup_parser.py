"""The command lines of `tbg-hil scan` and `tbg-hil setup` as the user types them (hil.cli's own parser,
hil/commands/hardware.py `register`): each option's name, default, type and choices, the help each one
shows, the hidden ones, and that the parsed line runs the command (issue 28, round 6). Also the Protocol
1.0 sweep's time in scan's "no servo" hint and the PING-only message, each against numbers written here.
"""

from __future__ import annotations

import argparse
import contextlib
import io

import pytest

from drivers.dynamixel import Bus
from hil.cli import build_parser, parse
from hil.clock import VirtualClock
from hil.commands import hardware
from hil.errors import UserError
from sim_backend import EmulatedPortHandler, EmulatorConfig, build_bus

SETUP_DEFAULTS = {
    "port": None,
    "reply_margin_ms": 10.0,
    "new_id": None,
    "new_baud": None,
    "baud": None,
    "current_baud": None,
    "protocol": None,
}
SCAN_DEFAULTS = {
    "port": None,
    "reply_margin_ms": 10.0,
    "baud": None,
    "protocol": None,
    "ids": None,
    "json": False,
    "all_bauds": False,
}
# what `--help` shows, option by option (the README's "scan" and "setup" sections use these words)
SETUP_HELP = {
    "--port PORT": "serial device, e.g. /dev/serial/by-id/usb-FTDI_... or COM3 (default: the only U2D2)",
    "--reply-margin-ms REPLY_MARGIN_MS": "extra wait for each reply beyond wire time and adapter latency "
    "(default 10 ms)",
    "--id ID": "the servo's current ID",
    "--new-id NEW_ID": "new ID (0-252)",
    "--new-baud NEW_BAUD": "new baud rate, e.g. 3000000",
    "--baud BAUD": "its current baud rate(s) to try (default: search)",
}
SCAN_HELP = {
    "--port PORT": SETUP_HELP["--port PORT"],
    "--reply-margin-ms REPLY_MARGIN_MS": SETUP_HELP["--reply-margin-ms REPLY_MARGIN_MS"],
    "--baud BAUD": "baud rate(s) to try, e.g. 57600,1000000 (default: all)",
    "--protocol {1,2}": "1 or 2 (default: both)",
    "--ids IDS": "IDs to ping, e.g. 1-10 (default 0-252)",
    "--json": "print JSON instead of a table",
    "--all-bauds": "go on after the first rate that answers",
}


def _parse(*argv: str) -> argparse.Namespace:
    return parse(build_parser(), list(argv))


def _refused(*argv: str) -> str:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), pytest.raises(SystemExit) as e:
        _parse(*argv)
    assert e.value.code == 2
    return err.getvalue()


def _help(command: str, monkeypatch: pytest.MonkeyPatch) -> dict[str, str]:
    """`tbg-hil COMMAND --help`, wide enough that each option's help is on one line: {option: help}."""
    monkeypatch.setenv("COLUMNS", "300")
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit) as e:
        _parse(command, "--help")
    assert e.value.code == 0
    text = out.getvalue()
    assert text.startswith(f"usage: tbg-hil {command} ")
    shown: dict[str, str] = {}
    last = ""
    for line in text.split("options:\n", 1)[1].splitlines():
        head, _, tail = line.strip().partition("  ")
        if not head.startswith("-"):  # a long option's help goes on the next line
            shown[last] = line.strip()
        elif not head.startswith("-h"):
            shown[head], last = tail.strip(), head
    return shown


def test_setup_defaults_and_types_as_a_command_line_gives_them() -> None:
    args = _parse("setup", "--id", "3")
    assert args.command == "setup" and args.id == 3
    assert {k: getattr(args, k) for k in SETUP_DEFAULTS} == SETUP_DEFAULTS
    args = _parse("setup", "--port", "/dev/ttyUSB0", "--id", "1", "--new-id", "7", "--new-baud",
                  "3000000", "--baud", "57600,1000000", "--reply-margin-ms", "2.5",
                  "--current-baud", "115200")  # fmt: skip
    got = (args.port, args.id, args.new_id, args.new_baud, args.baud, args.reply_margin_ms, args.current_baud)
    assert got == ("/dev/ttyUSB0", 1, 7, 3_000_000, "57600,1000000", 2.5, "115200")
    assert [type(v) for v in got] == [str, int, int, int, str, float, str]
    assert _parse("setup", "--id", "1", "--protocol", "2").protocol == 2


def test_setup_refuses_a_line_without_its_id_or_with_protocol_1() -> None:
    assert "the following arguments are required: --id" in _refused("setup")
    assert "--protocol: invalid choice: 1" in _refused("setup", "--id", "1", "--protocol", "1")
    assert "--new-id: invalid int value: 'x'" in _refused("setup", "--id", "1", "--new-id", "x")
    assert "--reply-margin-ms: invalid float value: 'ms'" in _refused(
        "setup", "--id", "1", "--reply-margin-ms", "ms"
    )


def test_scan_defaults_types_and_choices_as_a_command_line_gives_them() -> None:
    args = _parse("scan")
    assert args.command == "scan"
    assert {k: getattr(args, k) for k in SCAN_DEFAULTS} == SCAN_DEFAULTS
    args = _parse("scan", "--port", "COM3", "--baud", "57600", "--protocol", "1", "--ids", "1-10",
                  "--json", "--all-bauds", "--reply-margin-ms", "0")  # fmt: skip
    got = (args.port, args.baud, args.protocol, args.ids, args.json, args.all_bauds, args.reply_margin_ms)
    assert got == ("COM3", "57600", 1, "1-10", True, True, 0.0)
    assert type(args.protocol) is int and type(args.reply_margin_ms) is float
    assert _parse("scan", "--protocol", "2").protocol == 2
    assert "--protocol: invalid choice: 3 (choose from 1, 2)" in _refused("scan", "--protocol", "3")
    assert "unrecognized arguments: --new-id 1" in _refused("scan", "--new-id", "1")  # setup's, not scan's
    assert "unrecognized arguments: --ids 1" in _refused("setup", "--id", "1", "--ids", "1")


def test_each_option_shows_its_help_and_the_hidden_ones_do_not(monkeypatch: pytest.MonkeyPatch) -> None:
    assert _help("setup", monkeypatch) == SETUP_HELP  # --current-baud (old) and --protocol (2 only) hidden
    assert _help("scan", monkeypatch) == SCAN_HELP
    monkeypatch.setenv("COLUMNS", "300")
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit):
        _parse("--help")
    listed = {line.split(None, 1)[0]: line.split(None, 1)[1] for line in out.getvalue().splitlines()
              if line.startswith("    ") and len(line.split(None, 1)) == 2}  # fmt: skip
    assert listed["scan"] == "find servos: ID, model, firmware, protocol, baud rate"
    assert listed["setup"] == "set a servo's ID, baud rate and return delay, verified"


def test_the_parsed_lines_run_scan_and_setup_with_the_margin_checked() -> None:
    emu = build_bus(
        EmulatorConfig(ids=(1,), model="MX-28(2.0)", baud=57600), VirtualClock(), wire_timing=False
    )
    port = EmulatedPortHandler(emu)
    args = _parse("scan", "--baud", "57600", "--protocol", "2", "--ids", "0-2", "--json")
    args.port = port  # the emulator's SDK port in place of a device path
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert args.func(args) == 0
    assert '"servo_id": 1' in out.getvalue() and '"baudrate": 57600' in out.getvalue()
    args = _parse("setup", "--id", "1", "--new-id", "9", "--baud", "57600")
    args.port = port
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert args.func(args) == 0
    assert emu.servo(9).register("ID") == 9
    for command in (["scan"], ["setup", "--id", "1"]):
        args = _parse(*command, "--reply-margin-ms", "1001")
        with pytest.raises(UserError, match=r"^--reply-margin-ms 1001: outside 0\.\.1000 ms"):
            args.func(args)


def _hint(port: str, baud: str | None, n_ids: int, margin: float) -> str:
    args = argparse.Namespace(port=port, baud=baud, reply_margin_ms=margin)
    return hardware._scan_time_hint(args, list(range(n_ids)))


def test_the_no_servo_hint_gives_the_protocol_1_sweeps_time() -> None:
    # per rate and ID: two 6 B PING replies + the 10 B packet, 10 bits a byte, plus 2 latencies + the margin
    def sweep(bauds: list[int], n: int, lat_ms: float, margin_ms: float) -> float:
        return sum(n * (18 * 10 / b + (2 * lat_ms + margin_ms) / 1000) for b in bauds)

    tail = "`--protocol 2` skips it (an MX-28(2.0) answers 2.0), `--baud` and `--ids` narrow it"
    # a pty has no adapter behind it: 1 ms; 253 IDs at 57600 bps: 3.8 s, and 11.4 s at 16 ms
    assert sweep([57600], 253, 1, 10) == pytest.approx(3.8266, abs=1e-3)
    assert _hint("/dev/pts/91", "57600", 253, 10.0) == (
        f"the Protocol 1.0 sweep alone takes up to 4 s here (11 s at a 16 ms latency timer): {tail}"
    )
    # no latency timer to read (not a USB adapter): assumed 16 ms, as the FTDI default
    both = sweep([57600, 1_000_000], 100, 16, 30)
    assert both == pytest.approx(12.7305, abs=1e-3)
    assert _hint("/nonexistent/ttyUSB9", "57600,1000000", 100, 30.0).startswith(
        f"the Protocol 1.0 sweep alone takes up to {both:.0f} s here ({both:.0f} s at a 16 ms latency timer)"
    )
    # no --baud: all 8 standard rates, 9600 bps to 4.5 Mbps
    every = [9600, 57600, 115200, 1_000_000, 2_000_000, 3_000_000, 4_000_000, 4_500_000]
    assert sweep(every, 10, 1, 0) == pytest.approx(0.398, abs=1e-3)
    assert sweep(every, 10, 16, 0) == pytest.approx(2.798, abs=1e-3)
    assert _hint("/dev/pts/91", None, 10, 0.0).startswith(
        "the Protocol 1.0 sweep alone takes up to 0 s here (3 s "
    )


def test_a_ping_only_servo_is_named_with_the_command_that_fixes_it() -> None:
    emu = build_bus(
        EmulatorConfig(ids=(4,), model="MX-28(2.0)", baud=57600), VirtualClock(), wire_timing=False
    )
    bus = Bus.open(EmulatedPortHandler(emu), 57600, 2)
    err = hardware.ping_only(bus, 4)
    assert isinstance(err, UserError)
    assert str(err) == (
        f"servo ID 4 on {bus.name} answers PING but not READ: its Status Return Level is 0 (PING only; "
        f"another program may have set it). `tbg-hil setup --port {bus.name} --id 4` sets it back to 2 "
        "(`tbg-hil run` restores it when it configures the servo)"
    )
