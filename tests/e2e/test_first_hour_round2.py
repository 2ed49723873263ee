"""Issue 25 end to end, in virtual time on the in-process emulator: `run` before `setup` (item 3), Homing
Offset left by another program (item 8), the adapter unplugged mid-run (item 7)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hil.cli import main
from hil.config.app import AppConfig
from hil.runtime.outcome import STOP_UNCONFIRMED_EXIT, ExitReason
from tests.e2e.conftest import ROOT, CycleHook, virtual_experiment

PENDULUM = ROOT / "configs" / "pendulum.toml"


def _config(tmp_path: Path, emulator_baud: int, protocol: int = 2) -> Path:
    """pendulum.toml (experiment at 3 Mbps) with the emulated servo at `emulator_baud` and `protocol`."""
    text = PENDULUM.read_text()
    old = "baud = 3000000 "
    assert old in text
    text = text.replace(old, f"baud = {emulator_baud} ", 1)
    text = text.replace("[emulator] ", f"[emulator]\nprotocol = {protocol}\n", 1)
    path = tmp_path / "servo_elsewhere.toml"
    path.write_text(text)
    return path


def _err_line(capsys: pytest.CaptureFixture[str]) -> tuple[str, str]:
    captured = capsys.readouterr()
    return captured.err.strip().splitlines()[-1], captured.out + captured.err


def test_run_before_setup_says_where_the_servo_answers_and_is_no_unconfirmed_stop(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Item 3: a factory-new servo (57600) and the config at 3 Mbps. Was: two retries, then "safe stop NOT
    confirmed ... Bus Watchdog is left armed" for a servo never armed, exit 2 (the README: unconfirmed is
    exit 4). Now: setup_error, exit 2, where it answers and the command that fixes it."""
    code = main(["run", str(_config(tmp_path, 57600)), "--virtual-time"])
    line, everything = _err_line(capsys)
    assert code == ExitReason.SETUP_ERROR.exit_code == 2
    assert "not found on emu" in line and "at 3 Mbps" in line
    assert "it answers at 57600 bps (the factory rate)" in line and "tbg-hil setup" in line
    assert "--new-baud 3000000" in line
    assert "NOT" not in everything and "unconfirmed" not in everything


def test_run_before_setup_on_a_1_0_firmware_names_the_firmware(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Item 3's other case: a 1.0-firmware MX-28 at the factory rate, the config at 3 Mbps: the firmware and
    its fix, not "not found", and no unconfirmed stop."""
    code = main(["run", str(_config(tmp_path, 57600, protocol=1)), "--virtual-time"])
    line, everything = _err_line(capsys)
    assert code == 2
    assert "Protocol 1.0 firmware" in line  # the firmware is named, not "not found"
    assert "NOT" not in everything and "unconfirmed" not in everything


def test_run_against_a_silent_bus_names_the_factory_rate(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Nothing answers at any rate (the servo muted): "not found at 3 Mbps; the factory rate is 57600: run
    `tbg-hil setup`", the words the issue asked for."""
    path = tmp_path / "muted.toml"
    path.write_text(_config(tmp_path, 57600).read_text() + "\n[emulator.faults]\nmute_ids = [1]\n")
    code = main(["run", str(path), "--virtual-time"])
    line, everything = _err_line(capsys)
    assert code == 2, line
    assert (
        "not found on emu://bus0 at 3 Mbps, protocol 2; the factory rate is 57600: run `tbg-hil setup" in line
    )
    assert "NOT" not in everything and "unconfirmed" not in everything


def test_a_homing_offset_left_by_another_program_is_refused_before_torque_on(
    base_cfg: AppConfig, tmp_path: Path
) -> None:
    """Item 8: Homing Offset 1024 made the run end missed_target (settled at 4.5 s) with no hint. Now it is
    refused before torque on, with the value and the fix."""
    exp = virtual_experiment(base_cfg)
    exp.emulator.servo(1).poke("Homing Offset", 1024)
    res = exp.execute()
    assert res.reason is ExitReason.SETUP_ERROR and res.exit_code == 2
    assert "Homing Offset is 1024 ticks (90.0 deg)" in res.detail and "tbg-hil setup" in res.detail
    assert exp.emulator.servo(1).register("Torque Enable") == 0
    assert res.summary["safe_stop"]["confirmed"] is True


def test_an_unplugged_adapter_is_one_line_saying_the_watchdog_stops_the_motor(
    base_cfg: AppConfig, tmp_path: Path
) -> None:
    """Item 7: the same I/O error was printed 9 times (1.6 kB of stderr, repeated in the summary). Now the
    stop's report is one line: the adapter is gone, the Bus Watchdog stops the motor."""
    hook = CycleHook(200, lambda e: e.emulator.faults.close_port())
    exp = virtual_experiment(base_cfg, tmp_path / "run.parquet", hook)
    res = exp.execute()
    assert res.reason is ExitReason.COMM_LOST and res.exit_code == STOP_UNCONFIRMED_EXIT
    (line,) = res.summary["safe_stop"]["failures"]
    assert "the adapter is gone" in line and "Bus Watchdog stops the motor" in line
    summary = json.loads((tmp_path / "run.json").read_text())
    assert summary["safe_stop"]["failures"] == [line]
    text = json.dumps(summary)
    # the run's detail and the stop's line, each also in its event: 4 (it was 9 stop lines, and each again
    # in the event and the printed summary)
    assert text.count("Attempting to use a port that is not open") == 4


def test_a_baud_rate_the_bus_cannot_carry_at_the_loop_rate_is_refused_before_a_port_opens(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Item 4: experiment.baudrate = 57600 at 1 kHz armed, then overran 3857 deadlines in 222 cycles. The
    cycle counted here from the e-manual's packet layout: READ 14 B, its status 11 + 16 B, WRITE of Goal PWM
    14 B; 10 bits a byte."""
    cycle_bytes = 14 + (11 + 16) + 14
    cycle_ms = cycle_bytes * 10 / 57600 * 1e3  # 9.55 ms
    max_hz = int(57600 / (cycle_bytes * 10))  # 104 Hz
    code = main(["run", str(_config(tmp_path, 57600)), "--virtual-time", "experiment.baudrate=57600"])
    line, everything = _err_line(capsys)
    assert code == 2
    assert f"({cycle_bytes} B) take {cycle_ms:.1f} ms on the wire, longer than the 1 ms period" in line
    assert f"carries at most {max_hz} Hz" in line and "tbg-hil setup --new-baud 1000000" in line
    assert "armed" not in everything  # refused before torque on (before any port is opened)
    # the rate it carries runs (and 1 Mbps carries 1 kHz: 55 B = 0.55 ms)
    args = ["run", str(_config(tmp_path, 57600)), "--virtual-time", "--json", "experiment.baudrate=57600"]
    assert main([*args, f"experiment.rate_hz={max_hz}", "--duration", "0.2"]) == 0, capsys.readouterr().err
