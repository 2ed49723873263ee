"""Through a pseudo-terminal served by `tbg-hil emulate` (real time, wire timing): the Bus opens a device
path like a U2D2, and the `scan`, `doctor`, `setup` commands behave as users rely on (exit 2, one line)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import serial

from drivers.dynamixel import Bus
from drivers.servo import DriverSettings, ServoSettings, TorqueServo
from hil.cli import main

Emulate = Callable[..., str]
# The emulator behind the pty is a Python process on a shared 2-core host, competing with the SDK's
# busy-polling client: give its replies generous slack (a U2D2 needs ~1.5 ms, the CLI default is 10 ms).
MARGIN_MS = 50.0
M = ["--reply-margin-ms", str(MARGIN_MS)]


@pytest.fixture(scope="module")
def emulate(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Emulate]:
    """Start `tbg-hil emulate` in a subprocess; returns its pty path."""
    procs: list[subprocess.Popen[str]] = []

    def start(ids: str = "1,2", protocol: int = 2, baud: int = 57600, *extra: str) -> str:
        link = tmp_path_factory.mktemp("pty") / "ttyDXL"
        cmd = [sys.executable, "-m", "hil", "emulate", "--ids", ids, "--protocol", str(protocol)]
        cmd += ["--baud", str(baud), "--link", str(link), *extra]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        procs.append(proc)
        assert proc.stdout is not None
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/"), f"tbg-hil emulate printed {path!r}"
        assert os.path.realpath(link) == path
        with Bus.open(str(link), baud, protocol, margin_ms=200.0) as bus:  # wait out the emulator's start-up
            assert bus.ping(int(ids.split(",")[0])) is not None
        return str(link)

    yield start
    for proc in procs:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()


@pytest.fixture(scope="module")
def two_servos(emulate: Emulate) -> str:
    return emulate("1,2", 2, 57600)


def _one_error_line(capsys: pytest.CaptureFixture[str], command: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f"tbg-hil {command}: error: ")
    assert "Traceback" not in err[0]
    return err[0]


def test_scan_json_lists_both_servos(two_servos: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scan", *M, "--port", two_servos, "--baud", "1000000,57600", "--ids", "0-3", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [(r["servo_id"], r["model_number"], r["protocol"], r["baudrate"]) for r in rows] == [
        (1, 30, 2, 57600),
        (2, 30, 2, 57600),
    ]
    assert rows[0]["model_name"] == "MX-28(2.0)" and rows[0]["firmware"] is not None


def test_scan_prints_a_table(two_servos: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scan", *M, "--port", two_servos, "--baud", "57600", "--protocol", "2", "--ids", "1,2"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split() == ["ID", "model", "number", "firmware", "protocol", "baud"]
    assert [ln.split()[:3] for ln in lines[1:]] == [["1", "MX-28(2.0)", "30"], ["2", "MX-28(2.0)", "30"]]


def test_torque_servo_over_the_pty(two_servos: str) -> None:
    # The emulator behind a pty is a Python process on a shared host: give its replies the slack the CLI
    # commands use instead of the 1.5 ms the 1 kHz loop assumes for a U2D2.
    bus = Bus.open(two_servos, 57600, 2, margin_ms=MARGIN_MS)
    # and a watchdog far longer than the 1 kHz loop's: this test is not paced, and the emulator process can
    # be descheduled for 100 ms on a loaded machine (a trip then is the test rig's, not the driver's)
    servo = TorqueServo(bus, [ServoSettings(id=1, pwm_limit=0.5)], settings=DriverSettings(watchdog_s=2.0))
    try:
        servo.configure()
        servo.enable()
        state = servo.read_all()[0]
        assert 10.0 < state.voltage < 14.0
        cmd = servo.command_torques((5.0,))[0]  # far beyond the limit: saturates at the PWM limit
        assert cmd.saturated and cmd.telemetry_value("goal_pwm") == round(0.5 * 885)
        servo.read_all()[0]
        assert bus.read_register(1, "goal_pwm") == cmd.telemetry_value(
            "goal_pwm"
        )  # the un-acknowledged write landed
        servo.safe_stop()
        assert bus.read_register(1, "goal_pwm") == 0 and bus.read_register(1, "torque_enable") == 0
    finally:
        servo.safe_stop()
        bus.close()


def test_doctor_reports_each_setting(two_servos: str, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["doctor", *M, "--port", two_servos, "--id", "2", "--baud", "57600", "--protocol", "2"])
    out = capsys.readouterr().out
    assert code == 1  # a fresh servo: 57600 bps and 500 us return delay need fixing
    for item in ("latency timer", "baud rate", "return delay", "status return level", "operating mode",
                 "PWM limit", "bus watchdog", "voltage", "temperature", "hardware errors"):  # fmt: skip
        assert item in out, item
    assert "FIX return delay" in out and "500 us" in out
    assert "FIX baud rate" in out and "tbg-hil setup" in out
    assert "OK  hardware errors" in out


def test_missing_port(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(["scan", *M, "--port", str(tmp_path / "ttyUSB9")]) == 2
    assert "does not exist" in _one_error_line(capsys, "scan")


def test_busy_port(two_servos: str, capsys: pytest.CaptureFixture[str]) -> None:
    with serial.Serial(two_servos, 57600, exclusive=True):
        assert main(["scan", *M, "--port", two_servos, "--ids", "1", "--baud", "57600"]) == 2
    assert "is busy" in _one_error_line(capsys, "scan")


def test_no_servo_at_these_ids(two_servos: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scan", *M, "--port", two_servos, "--baud", "57600", "--ids", "10-12"]) == 2
    assert "no servo answered" in _one_error_line(capsys, "scan")


@pytest.mark.parametrize(
    "args",
    [["--baud", "1000000", "--protocol", "2"], ["--baud", "57600", "--protocol", "1"]],
    ids=["wrong-baud", "wrong-protocol"],
)
def test_wrong_baud_or_protocol(two_servos: str, capsys: pytest.CaptureFixture[str], args: list[str]) -> None:
    assert main(["doctor", *M, "--port", two_servos, "--id", "1", *args]) == 2
    line = _one_error_line(capsys, "doctor")
    assert "servo ID 1 not found" in line and "tbg-hil scan" in line


def test_protocol_1_firmware_is_one_clear_line(emulate: Emulate, capsys: pytest.CaptureFixture[str]) -> None:
    port = emulate("1", 1, 1_000_000)
    assert main(["doctor", *M, "--port", port, "--id", "1", "--baud", "1000000"]) == 2
    line = _one_error_line(capsys, "doctor")
    assert "Protocol 1.0 firmware" in line and "DYNAMIXEL Wizard 2.0" in line


def test_setup_changes_id_and_baud_and_verifies(emulate: Emulate, capsys: pytest.CaptureFixture[str]) -> None:
    port = emulate("1", 2, 57600)
    assert main(["setup", *M, "--port", port, "--id", "1", "--new-id", "7", "--new-baud", "1000000",
                 "--baud", "57600"]) == 0  # fmt: skip
    assert "servo ID 7" in capsys.readouterr().out
    with Bus.open(port, 1_000_000, 2, margin_ms=MARGIN_MS) as bus:
        assert bus.ping(1) is None and bus.ping(7) == 30
        assert bus.read_register(7, "return_delay_time") == 0
        assert bus.read_register(7, "baud_rate") == 3


def test_setup_refuses_an_id_in_use(two_servos: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["setup", *M, "--port", two_servos, "--id", "1", "--new-id", "2", "--baud", "57600"]) == 2
    assert "already taken" in _one_error_line(capsys, "setup")


def test_doctor_and_setup_know_other_models(emulate: Emulate, capsys: pytest.CaptureFixture[str]) -> None:
    """An XM430-W350 (`emulate --model`): doctor names it and the current mode the driver will set; setup
    changes its baud rate. An XL330-M288 has no 4.5 Mbps (its Baud Rate stops at code 6, 4 Mbps)."""
    port = emulate("1", 2, 57600, "--model", "XM430-W350")
    code = main(["doctor", *M, "--port", port, "--id", "1", "--baud", "57600", "--protocol", "2"])
    out = capsys.readouterr().out
    assert code == 1 and "XM430-W350 v" in out
    assert "switches it to 0 (current)" in out
    assert main(["setup", *M, "--port", port, "--id", "1", "--baud", "57600", "--new-baud", "1000000"]) == 0
    capsys.readouterr()
    with Bus.open(port, 1_000_000, 2, margin_ms=MARGIN_MS) as bus:
        assert bus.ping(1) == 1020
    port = emulate("1", 2, 57600, "--model", "XL330-M288")
    assert main(["setup", *M, "--port", port, "--id", "1", "--baud", "57600", "--new-baud", "4500000"]) == 2
    line = _one_error_line(capsys, "setup")
    assert "4500000" in line and "4000000" in line
