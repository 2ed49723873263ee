"""The safe stop over a pty, two processes, real time (issue 11): `tbg-hil run --port PTY` in a subprocess
against `tbg-hil emulate` in another, signals sent as a terminal or an SSH session sends them.

After the run exits, the servo is read through a second connection on the same pty (the real driver, as
`tbg-hil doctor` would): Torque Enable 0 and Goal PWM 0, and Bus Watchdog 0 (cleared only after torque off
was confirmed). The summary must be on disk (`--record FILE` -> FILE.json) with the reason.
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from drivers.dynamixel import Bus
from drivers.errors import CommError
from hil.runtime.outcome import STOP_UNCONFIRMED_EXIT
from tests.e2e.test_realtime_pty import BAUD, ROOT, TBG_HIL, short_config

# real time over a pty, verdicts that depend on the host's scheduling: the `realtime` tier (pyproject.toml)
pytestmark = [
    pytest.mark.realtime,
    pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs Linux ptys"),
]

TRIALS = 50
MAX_MISSED_READS = 20  # short_config's limits.max_missed_reads
JOURNAL_CYCLING = 8_000  # bytes of journal once the loop has recorded a few dozen cycles


def servo_registers(path: str, *names: str) -> dict[str, int]:
    """A second connection to the emulated servo, as `tbg-hil doctor` makes; a wide reply margin, since
    an emulator process on a loaded 2-core machine may answer late (the reads are retried anyway)."""
    out: dict[str, int] = {}
    with Bus.open(path, BAUD, 2, margin_ms=50.0) as bus:
        for name in names:
            for attempt in range(10):
                try:
                    out[name] = bus.read_register(1, name)
                    break
                except CommError:
                    if attempt == 9:
                        raise
    return out


def start_emulator(
    cwd: Path, config: Path = ROOT / "configs" / "pendulum.toml"
) -> tuple[subprocess.Popen[str], str]:
    emu = subprocess.Popen(
        [*TBG_HIL, "emulate", "--config", str(config), "--baud", str(BAUD)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=cwd,
    )
    assert emu.stdout is not None
    path = emu.stdout.readline().strip()
    assert path.startswith("/dev/"), emu.stderr.read() if emu.stderr else path
    return emu, path


def stop_emulator(emu: subprocess.Popen[str]) -> None:
    emu.send_signal(signal.SIGTERM)
    try:
        emu.wait(10)
    except subprocess.TimeoutExpired:
        emu.kill()
        emu.wait()


@pytest.fixture(scope="module")
def shared_pty(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    emu, path = start_emulator(tmp_path_factory.mktemp("emulate"))
    try:
        yield path
    finally:
        stop_emulator(emu)


@pytest.fixture(scope="module")
def config(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return short_config(tmp_path_factory.mktemp("config"), 3.0, 1.0)


def start_run(pty: str, config: Path, record: Path) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [*TBG_HIL, "run", str(config), "--port", pty, "--record", str(record)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=record.parent,
    )


def wait_cycling(proc: subprocess.Popen[str], record: Path, timeout: float = 30.0) -> None:
    """Until the run's crash-safe journal has grown past its header: the loop is cycling, torque on."""
    journal = record.with_name(record.name + ".partial.arrows")
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        if journal.exists() and journal.stat().st_size > JOURNAL_CYCLING:
            return
        time.sleep(0.005)
    out, err = proc.communicate(timeout=30) if proc.poll() is not None else ("", "still running")
    raise AssertionError(f"the run never started cycling: rc={proc.returncode} {err} {out[-500:]}")


def assert_stopped(pty: str, proc: subprocess.Popen[str], record: Path, reason: str, code: int) -> int:
    out, err = proc.communicate(timeout=60)
    assert "Traceback" not in err, err
    assert proc.returncode == code, (out, err)
    summary = json.loads(record.with_suffix(".json").read_text())
    assert summary["exit_reason"] == reason, summary["detail"]
    # confirmed (torque off read back); a lost reply on a loaded machine may have cost a retry
    assert summary["safe_stop"]["confirmed"] is True, summary["safe_stop"]
    assert "safe stop: confirmed" in out
    assert record.exists() and not record.with_name(record.name + ".partial.arrows").exists()
    regs = servo_registers(pty, "torque_enable", "goal_pwm", "bus_watchdog")
    assert regs == {"torque_enable": 0, "goal_pwm": 0, "bus_watchdog": 0}
    return len(summary["safe_stop"]["failures"])


@pytest.mark.timeout(1800)  # 50 runs of a few s each; on a loaded 2-core host each start-up takes longer
def test_fifty_double_ctrl_c_at_random_gaps_all_stop_the_servo(
    shared_pty: str, config: Path, tmp_path: Path
) -> None:
    rng = random.Random(11)  # seeded: the same gaps every run
    gaps = [rng.uniform(0.0, 0.010) for _ in range(TRIALS)]
    t0 = time.monotonic()
    retried = 0
    for i, gap in enumerate(gaps):
        record = tmp_path / f"trial{i}.parquet"
        proc = start_run(shared_pty, config, record)
        wait_cycling(proc, record)
        proc.send_signal(signal.SIGINT)
        time.sleep(gap)
        proc.send_signal(signal.SIGINT)
        try:
            retried += assert_stopped(shared_pty, proc, record, "interrupted", 130) > 0
        except AssertionError as exc:
            raise AssertionError(
                f"trial {i}, second SIGINT {gap * 1e3:.2f} ms after the first: {exc}"
            ) from exc
    print(f"{TRIALS} double Ctrl-C trials in {time.monotonic() - t0:.1f} s, {retried} with a stop retry")


@pytest.mark.parametrize("sig", [signal.SIGHUP, signal.SIGQUIT])
def test_a_closed_terminal_goes_through_the_safe_stop(
    shared_pty: str, config: Path, tmp_path: Path, sig: signal.Signals
) -> None:
    record = tmp_path / "run.parquet"
    proc = start_run(shared_pty, config, record)
    wait_cycling(proc, record)
    proc.send_signal(sig)
    assert_stopped(shared_pty, proc, record, "terminated", 143)
    summary = json.loads(record.with_suffix(".json").read_text())
    assert summary["detail"] == f"received {sig.name}"


def test_an_unplugged_pty_is_comm_lost_within_one_cycle(config: Path, tmp_path: Path) -> None:
    """The emulator process dies (the adapter is pulled): the run's next read or write fails with EIO,
    which is `comm_lost` at once, not after max_missed_reads missed reads."""
    emu, pty = start_emulator(tmp_path)
    try:
        record = tmp_path / "run.parquet"
        proc = start_run(pty, config, record)
        wait_cycling(proc, record)
        os.kill(emu.pid, signal.SIGKILL)
        emu.wait(10)
        out, err = proc.communicate(timeout=60)
    finally:
        if emu.poll() is None:
            stop_emulator(emu)
    assert "Traceback" not in err, err
    summary = json.loads(record.with_suffix(".json").read_text())
    assert summary["exit_reason"] == "comm_lost", summary["detail"]
    # the port's own error ends the run at once: not the missed-read counter reaching its limit (the
    # reads that time out while the dying emulator process is torn down, before EIO, are counted)
    assert summary["detail"].startswith(f"port {pty}: "), summary["detail"]
    assert summary["missed_reads"] < MAX_MISSED_READS
    # no servo to confirm torque off: said so, and exit 4 (its watchdog stops the real servo)
    assert summary["safe_stop"]["confirmed"] is False and proc.returncode == STOP_UNCONFIRMED_EXIT
    assert "safe stop: NOT CONFIRMED" in out


LATE_FAULTS = """
[emulator.faults]
seed = 11
delay_reply = 0.03
delay_ms = 100.0
late_replies = "next_request"
"""


@pytest.mark.parametrize("seed", [11, 12])
def test_replies_100_ms_late_are_missed_reads_never_a_hardware_error(
    config: Path, tmp_path: Path, seed: int
) -> None:
    """`tbg-hil emulate` holds 3 % of its status packets 100 ms and delivers each inside a later
    transaction, ahead of that one's reply (set-up included: v1 said "model number 21248" there, and
    "servo reset itself" in the loop)."""
    emu_config = tmp_path / "late.toml"
    text = (ROOT / "configs" / "pendulum.toml").read_text()
    emu_config.write_text(text + LATE_FAULTS.replace("seed = 11", f"seed = {seed}"))
    emu, pty = start_emulator(tmp_path, emu_config)
    try:
        record = tmp_path / "run.parquet"
        proc = subprocess.run(
            [*TBG_HIL, "run", str(config), "--port", pty, "--record", str(record), "--duration", "1.0"],
            capture_output=True, text=True, cwd=tmp_path, timeout=120,
        )  # fmt: skip
    finally:
        stop_emulator(emu)
    assert "Traceback" not in proc.stderr, proc.stderr
    summary = json.loads(record.with_suffix(".json").read_text())
    assert summary["exit_reason"] in ("duration", "comm_lost"), summary["detail"]
    assert summary["exit_reason"] == "comm_lost" or summary["missed_reads"] > 0
    assert "model number" not in summary["detail"] and "reset itself" not in summary["detail"]
    assert summary["safe_stop"]["confirmed"] is True
