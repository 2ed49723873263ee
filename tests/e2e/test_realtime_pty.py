"""Real time, two processes: `tbg-hil run --port PTY` against `tbg-hil emulate` serving a pty.

The servo's final state is checked through a second connection (the real driver on the same pty), as
a user would with `tbg-hil doctor`: Goal PWM 0 and torque off after a normal end, Ctrl-C or SIGTERM;
after SIGKILL of the run process the servo's Bus Watchdog has stopped it.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from drivers.dynamixel import Bus
from drivers.errors import CommError

ROOT = Path(__file__).resolve().parents[2]
TBG_HIL = [sys.executable, "-m", "hil"]
BAUD = 3_000_000

# real time over a pty, verdicts that depend on the host's scheduling: the `realtime` tier (pyproject.toml)
pytestmark = [
    pytest.mark.realtime,
    pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs Linux ptys"),
]


def short_config(tmp_path: Path, tau_s: float, hold_s: float) -> Path:
    """pendulum.toml with a shorter move, at 200 Hz: a pty between two processes on a shared 2-core VM
    has round trips of 1-3 ms, so 1 kHz is for the in-process emulator and real hardware."""
    text = (ROOT / "configs" / "pendulum.toml").read_text()
    for old, new in [
        ("tau_s = 3.0 ", f"tau_s = {tau_s} "),
        ("hold_s = 2.0 ", f"hold_s = {hold_s} "),
        ("rate_hz = 1000.0 ", "rate_hz = 200.0 "),
        ("max_missed_reads = 5 ", "max_missed_reads = 20 "),
    ]:
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "short.toml"
    path.write_text(text)
    return path


@contextlib.contextmanager
def emulator(tmp_path: Path, *args: str) -> Iterator[tuple[subprocess.Popen[str], str]]:
    """`tbg-hil emulate ARGS` serving a pty: (the process, the device path), SIGTERM at the end."""
    emu = subprocess.Popen(
        [*TBG_HIL, "emulate", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )
    try:
        assert emu.stdout is not None
        path = emu.stdout.readline().strip()
        assert path.startswith("/dev/"), emu.stderr.read() if emu.stderr else path
        yield emu, path
    finally:
        emu.send_signal(signal.SIGTERM)
        try:
            emu.wait(10)
        except subprocess.TimeoutExpired:
            emu.kill()
            emu.wait()


@pytest.fixture
def pty(tmp_path: Path) -> Iterator[str]:
    config = str(ROOT / "configs" / "pendulum.toml")
    with emulator(tmp_path, "--config", config, "--baud", str(BAUD)) as (_emu, path):
        yield path


def servo_registers(path: str, *names: str) -> dict[str, int]:
    """A second connection to the emulated servo (as `tbg-hil doctor` would make)."""
    bus = Bus.open(path, BAUD, 2)
    out: dict[str, int] = {}
    try:
        for name in names:
            for attempt in range(10):  # a pty round trip on a loaded VM sometimes outlasts the timeout
                try:
                    out[name] = bus.read_register(1, name)
                    break
                except CommError:
                    if attempt == 9:
                        raise
        return out
    finally:
        bus.close()


def start_run(pty: str, config: Path, tmp_path: Path, *extra: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [
            *TBG_HIL,
            "run",
            str(config),
            "--port",
            pty,
            "--json",
            "--record",
            str(tmp_path / "run.parquet"),
            *extra,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )


def wait_for_move(proc: subprocess.Popen[str], tmp_path: Path, timeout: float = 20.0) -> None:
    """Until the run's crash-safe journal exists and has grown (the loop is cycling)."""
    journal = tmp_path / "run.parquet.partial.arrows"
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        if journal.exists() and journal.stat().st_size > 20_000:
            return
        time.sleep(0.05)
    out, err = proc.communicate(timeout=30) if proc.poll() is not None else ("", "still running")
    raise AssertionError(f"the run never started cycling: rc={proc.returncode} {err} {out[-500:]}")


def test_run_completes_move_and_hold_on_a_pty(pty: str, tmp_path: Path) -> None:
    proc = start_run(pty, short_config(tmp_path, 2.0, 0.5), tmp_path)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["exit_reason"] == "completed"
    assert summary["tau_s"] == 2.0
    assert {"period_p50_us", "period_p99_us", "period_max_us", "overruns"} <= set(summary["loop"])
    regs = servo_registers(pty, "torque_enable", "goal_pwm")
    assert regs == {"torque_enable": 0, "goal_pwm": 0}


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_mid_run_leaves_the_servo_stopped(pty: str, tmp_path: Path, sig: int, code: int) -> None:
    proc = start_run(pty, short_config(tmp_path, 3.0, 2.0), tmp_path)
    wait_for_move(proc, tmp_path)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == code, err
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["exit_reason"] == ("interrupted" if sig == signal.SIGINT else "terminated")
    assert json.loads((tmp_path / "run.json").read_text())["exit_reason"] == summary["exit_reason"]
    regs = servo_registers(pty, "torque_enable", "goal_pwm")
    assert regs == {"torque_enable": 0, "goal_pwm": 0}


def test_sigkill_mid_run_the_bus_watchdog_stops_the_servo(pty: str, tmp_path: Path) -> None:
    proc = start_run(pty, short_config(tmp_path, 3.0, 2.0), tmp_path)
    wait_for_move(proc, tmp_path)
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=10)
    time.sleep(0.6)  # longer than the 0.3 s watchdog
    regs = servo_registers(pty, "bus_watchdog", "present_pwm")
    assert regs["bus_watchdog"] in (255, -1)  # tripped: reads -1
    assert regs["present_pwm"] == 0


def _fifo_permitted() -> bool:
    probe = "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))"
    return subprocess.run([sys.executable, "-c", probe], capture_output=True).returncode == 0


@pytest.mark.parametrize("extra", [(), ("--no-realtime",)])
def test_the_emulator_serves_at_real_time_priority_unless_told_not_to(tmp_path: Path, extra: tuple) -> None:
    """The emulated servos' firmware has no CPU of its own: on a busy host at normal priority its physics
    fell 0.25 s behind the clock in a 2 s move, and a run against it missed its target. The serving loop
    and the pty reader of `tbg-hil emulate` are SCHED_FIFO 60, above the run loop's 50."""
    if not _fifo_permitted():
        pytest.skip("SCHED_FIFO is not permitted to this user")
    with emulator(tmp_path, "--baud", str(BAUD), *extra) as (emu, path):
        servo_registers(path, "model_number")  # served: the reader thread is up
        tids = [int(t) for t in os.listdir(f"/proc/{emu.pid}/task")]
        fifo = {t for t in tids if os.sched_getscheduler(t) == os.SCHED_FIFO}
        assert all(os.sched_getparam(t).sched_priority == 60 for t in fifo)
        # the serving loop (the main thread) and the pty reader; the libraries' idle pool threads, started
        # at import, keep the normal policy
        assert fifo == (set() if extra else fifo | {emu.pid}) and len(fifo) == (0 if extra else 2)
