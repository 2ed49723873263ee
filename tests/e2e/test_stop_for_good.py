"""A stop means stop (issue 26, item 1), over a pty: `tbg-hil run --port PTY` against `tbg-hil emulate
--torque-log FILE`, real time, two processes. The emulator's log of every Torque Enable change is the
bench's record of when the servo was armed, independent of what the run says about itself.

A config with a `[comparison]` (the Fig. 4 sequence's Polyakov run): a signal that arrives once the TBG run
has ended normally (`--duration`, so that the machine's load cannot decide the first run's verdict: its
`exit: duration` line printed, the comparison being built) must end the process's motion:
the comparison never arms, it is reported as skipped, and the exit code is the signal's.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.e2e.test_realtime_pty import BAUD, ROOT, TBG_HIL, short_config
from tests.e2e.test_stop_pty import servo_registers, stop_emulator

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs Linux ptys")


def torque_log(path: Path) -> list[tuple[float, int, int]]:
    """(t, id, value) per Torque Enable change, as the emulator wrote them."""
    out = []
    for line in path.read_text().splitlines():
        t, sid, value = line.split()
        out.append((float(t), int(sid), int(value)))
    return out


def start_logged_emulator(cwd: Path, log: Path) -> tuple[subprocess.Popen[str], str]:
    emu = subprocess.Popen(
        [*TBG_HIL, "emulate", "--config", str(ROOT / "configs" / "pendulum.toml"), "--baud", str(BAUD),
         "--torque-log", str(log)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=cwd,
    )  # fmt: skip
    assert emu.stdout is not None
    path = emu.stdout.readline().strip()
    assert path.startswith("/dev/"), emu.stderr.read() if emu.stderr else path
    return emu, path


def comparison_config(tmp_path: Path) -> Path:
    cfg = short_config(tmp_path, 3.0, 1.0)
    cfg.write_text(cfg.read_text() + '\n[comparison]\nlaws = ["polyakov"]\n\n[polyakov]\ntuning = "bound"\n')
    return cfg


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_a_signal_after_the_first_run_never_arms_the_comparison(tmp_path: Path, sig: signal.Signals) -> None:
    log = tmp_path / "torque.log"
    emu, pty = start_logged_emulator(tmp_path, log)
    try:
        proc = subprocess.Popen(
            [*TBG_HIL, "run", str(comparison_config(tmp_path)), "--port", pty, "--record",
             str(tmp_path / "run.parquet"), "--duration", "1"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
        )  # fmt: skip
        assert proc.stdout is not None
        lines = []
        for line in proc.stdout:  # as a user would: the first run's verdict appears, then the signal
            lines.append(line)
            if line.startswith("exit: "):
                proc.send_signal(sig)
                break
        rest, err = proc.communicate(timeout=60)
        out = "".join(lines) + rest
        time.sleep(0.2)  # the emulator's log is written as each instruction is executed
        changes = torque_log(log)
        regs = servo_registers(pty, "torque_enable", "goal_pwm")
    finally:
        stop_emulator(emu)
    assert lines[-1].startswith("exit: duration"), out + err  # the TBG run itself ended normally
    assert "Traceback" not in err, err
    code = 130 if sig == signal.SIGINT else 143
    assert proc.returncode == code, (out, err)
    # the servo was armed once (the TBG run) and switched off once; no Torque Enable 1 after that
    assert [v for _t, _id, v in changes] == [1, 0], changes
    assert "comparison polyakov: skipped, not armed" in err and sig.name in err, err
    assert regs == {"torque_enable": 0, "goal_pwm": 0}


def test_the_json_names_the_skipped_comparison_and_the_processes_exit_code(tmp_path: Path) -> None:
    """--json: the one object printed at the end carries the process's exit code and the skipped phase."""
    log = tmp_path / "torque.log"
    emu, pty = start_logged_emulator(tmp_path, log)
    try:
        cfg = comparison_config(tmp_path)
        proc = subprocess.Popen(
            [*TBG_HIL, "run", str(cfg), "--port", pty, "--json", "--record", str(tmp_path / "r.parquet"),
             "--duration", "1"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
        )  # fmt: skip
        assert proc.stderr is not None
        # the first run's stop: its summary file appears once the run has ended (written by the stop)
        deadline = time.monotonic() + 60
        while not (tmp_path / "r.json").exists() and time.monotonic() < deadline:
            time.sleep(0.002)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
        time.sleep(0.2)
        changes = torque_log(log)
    finally:
        stop_emulator(emu)
    summary = json.loads(out)
    assert summary["exit_code"] == proc.returncode == 143, (summary["exit_code"], err)
    assert summary["skipped"][0]["phase"] == "comparison polyakov"
    assert [v for _t, _id, v in changes] == [1, 0], changes
