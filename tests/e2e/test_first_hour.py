"""The first hour on real hardware, through the emulator: a latched overload cleared by `tbg-hil reboot`
and the next `run` working (on a pty, real time), a Protocol 1.0 servo in `run` (in process), and the bad
inputs of that hour (no pty for `emulate`, an endless reply margin): one line, exit 2."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from hil.cli import main
from hil.clock import RealClock
from hil.config.emulator import emulator_config
from sim_backend.transport import build_bus
from tests.drivers.pty_thread import served

ROOT = Path(__file__).resolve().parents[2]
PENDULUM = ROOT / "configs" / "pendulum.toml"
OVERLOAD = 0x20  # Hardware Error Status bit 5 (MX-28(2.0) e-manual)
linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs Linux ptys")


def _one_error_line(err: str, command: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"tbg-hil {command}: error: ") and "Traceback" not in err
    return lines[0]


def _short_config(tmp_path: Path) -> Path:
    """pendulum.toml with a 2 s move and 0.3 s hold at 200 Hz (a pty to another process on a shared VM
    has round trips of 1-3 ms: 1 kHz is for the in-process emulator and real hardware)."""
    text = PENDULUM.read_text()
    for old, new in [
        ("tau_s = 3.0 ", "tau_s = 2.0 "),
        ("hold_s = 2.0 ", "hold_s = 0.3 "),
        ("rate_hz = 1000.0 ", "rate_hz = 200.0 "),
        ("max_missed_reads = 5 ", "max_missed_reads = 20 "),
    ]:
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "short.toml"
    path.write_text(text)
    return path


def _run(config: Path, port: str, tmp_path: Path) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-m", "hil", "run", str(config), "--port", port, "--json"]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, timeout=120)


@pytest.mark.realtime  # a 200 Hz run over a pty, judged on its target: the host's scheduling decides it
@linux_only
def test_reboot_clears_an_overload_and_the_next_run_works(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    table = tomllib.loads(PENDULUM.read_text())["emulator"]
    bus = build_bus(emulator_config(table, str(PENDULUM)), RealClock())
    bus.faults.raise_hardware_error(1, OVERLOAD)
    config = _short_config(tmp_path)
    with served(bus) as pty:
        first = _run(config, pty, tmp_path)
        assert first.returncode == 2, first.stderr
        line = _one_error_line(first.stderr.splitlines()[-1], "run")
        assert "overload" in line and "tbg-hil reboot --id 1" in line

        main(["doctor", "--port", pty, "--id", "1", "--baud", "3000000", "--reply-margin-ms", "50"])
        doctor = next(x for x in capsys.readouterr().out.splitlines() if "hardware errors" in x)
        assert "FIX" in doctor and "overload" in doctor and f"tbg-hil reboot --port {pty} --id 1" in doctor

        code = main(["reboot", "--port", pty, "--id", "1", "--baud", "3000000", "--reply-margin-ms", "50"])
        out = capsys.readouterr().out
        assert code == 0, out
        assert "0x20 (overload)" in out and "cleared" in out
        assert bus.servo(1).register("Hardware Error Status") == 0

        second = _run(config, pty, tmp_path)
    assert second.returncode == 0, second.stderr
    assert json.loads(second.stdout.strip().splitlines()[-1])["exit_reason"] == "completed"


@linux_only
def test_reboot_says_when_the_error_comes_back(capsys: pytest.CaptureFixture[str]) -> None:
    """The cause still there (an overload the emulator re-latches at once): not "cleared"."""
    table = tomllib.loads(PENDULUM.read_text())["emulator"]
    bus = build_bus(emulator_config(table, str(PENDULUM)), RealClock())
    servo = bus.servo(1)
    bus.faults.raise_hardware_error(1, OVERLOAD)
    power_up = servo.power_up

    def relatch() -> None:
        power_up()
        servo.raise_hardware_error(OVERLOAD)

    servo.power_up = relatch  # type: ignore[method-assign]
    with served(bus) as pty:
        code = main(["reboot", "--port", pty, "--id", "1", "--baud", "3000000", "--reply-margin-ms", "50"])
    captured = capsys.readouterr()
    assert code == 2
    assert "cleared" not in captured.out
    line = _one_error_line(captured.err, "reboot")
    assert "is back" in line and "overload" in line


def test_run_against_a_protocol_1_servo_names_the_firmware_fix(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = PENDULUM.read_text().replace("[emulator] ", "[emulator]\nprotocol = 1\n", 1)
    assert "protocol = 1\n" in text
    config = tmp_path / "p1.toml"
    config.write_text(text)
    assert main(["run", str(config), "--virtual-time"]) == 2
    line = _one_error_line(capsys.readouterr().err.splitlines()[-1], "run")
    assert "Protocol 1.0 firmware" in line and "2.0 firmware" in line
    assert "DYNAMIXEL Wizard 2.0" in line and "Firmware Recovery" in line
    assert "not found" not in line


def test_emulate_without_a_pty_is_one_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.delattr(os, "openpty")  # as on Windows
    assert main(["emulate"]) == 2
    line = _one_error_line(capsys.readouterr().err, "emulate")
    assert "pseudo-terminal" in line and "WSL" in line


def test_emulate_without_termios_is_one_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.delitem(sys.modules, "sim_backend.pty_server", raising=False)
    monkeypatch.setitem(sys.modules, "termios", None)  # `import termios` raises ImportError
    assert main(["emulate"]) == 2
    assert "pseudo-terminal" in _one_error_line(capsys.readouterr().err, "emulate")


@pytest.mark.parametrize("value", ["nan", "1e9", "inf", "-1"])
@pytest.mark.parametrize("command", ["scan", "doctor", "setup", "reboot"])
def test_reply_margin_is_bounded(command: str, value: str, capsys: pytest.CaptureFixture[str]) -> None:
    argv = [command, "--port", "/dev/null", f"--reply-margin-ms={value}"]
    if command in ("setup", "reboot"):
        argv += ["--id", "1"]
    assert main(argv) == 2
    line = _one_error_line(capsys.readouterr().err, command)
    assert "--reply-margin-ms" in line and "0..1000 ms" in line
