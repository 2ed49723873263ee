"""Real time, two processes: SIGTERM ends `tbg-hil run configs/omx.toml --port PTY` promptly, with torque
off confirmed on every servo, while `tbg-hil emulate --config configs/omx.toml` is behind real time (the pty
sibling of tests/e2e/test_omx_stop_behind.py).

Behind on any machine: as soon as the run has armed a servo (the emulator's own `--torque-log`), the
emulator process is stopped (SIGSTOP) for `STALL_S`, as a loaded host deschedules it, the run gets SIGTERM,
and the emulator is resumed. The safe stop's packets then meet an emulator with `STALL_S` of physics to
catch up (0.5 ms of CPU per emulated ms for the armed chain, more on a loaded core). The signal comes early
(while the run arms its servos) because at load 10-13 the set-up of four servos over the pty sometimes
loses comm by itself before arming all four, which is not this test's subject. Before the pty's catch-up was
bounded, every one of those packets waited for the backlog, longer than the client's reply timeout, and
the stop could not be confirmed within its budget. Checked: exit 143 within `BOUND_S` of the signal, the
summary's safe stop confirmed, the emulator's torque log ending with Torque Enable 0 for every ID (the
emulator's register, not the driver's word), and the emulator saying on stderr that it fell behind with
torque on.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.e2e.test_stop_pty import stop_emulator

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "configs" / "omx.toml"
TBG_HIL = [sys.executable, "-m", "hil"]
IDS = (11, 12, 13, 14)
STALL_S = 0.2  # [s] the emulator process stopped, its physics left behind by as much (the safe stop's
# read-back budget is 0.5 s: the stop's packets wait out the stall, then meet the backlog)
BOUND_S = 5.0  # [s] SIGTERM -> the run exited (a prompt stop is well under 1 s; the machine may be loaded)

pytestmark = [
    pytest.mark.realtime,
    pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs Linux ptys"),
]


def _torque_log(path: Path) -> list[tuple[float, int, int]]:
    rows = []
    for line in path.read_text().splitlines():
        t, i, v = line.split()
        rows.append((float(t), int(i), int(v)))
    return rows


def test_sigterm_over_a_pty_to_an_emulator_behind_real_time_stops_with_torque_off(tmp_path: Path) -> None:
    log = tmp_path / "torque.log"
    emu = subprocess.Popen(
        [*TBG_HIL, "emulate", "--config", str(CONFIG), "--torque-log", str(log)],
        stdout=subprocess.PIPE,
        stderr=open(tmp_path / "emu.err", "w"),  # noqa: SIM115 (the child's; closed with the test)
        text=True,
        cwd=tmp_path,
    )
    run = None
    try:
        assert emu.stdout is not None
        path = emu.stdout.readline().strip()
        assert path.startswith("/dev/"), (tmp_path / "emu.err").read_text()
        run = subprocess.Popen(
            [*TBG_HIL, "run", str(CONFIG), "--port", path, "--json", "--rerun", "off",
             "experiment.rate_hz=200", "limits.max_missed_reads=1000"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
        )  # fmt: skip
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and run.poll() is None:
            if log.exists() and any(v == 1 for _, _, v in _torque_log(log)):
                break  # the run is arming: it drives at least one servo
            time.sleep(0.005)
        assert run.poll() is None, run.communicate()
        assert time.monotonic() < deadline, "the run armed no servo within 60 s"
        os.kill(emu.pid, signal.SIGSTOP)
        sent = time.monotonic()
        run.send_signal(signal.SIGTERM)
        time.sleep(STALL_S)
        os.kill(emu.pid, signal.SIGCONT)
        out, err = run.communicate(timeout=60)
        took = time.monotonic() - sent
        assert run.returncode == 143, err
        assert took < BOUND_S, took
        summary = json.loads(out)
        # the reason may be the stall's missed replies (comm_lost) or the signal: the stop is the subject
        assert summary["safe_stop"]["confirmed"] is True, (summary["exit_reason"], summary["safe_stop"])
        last = {i: v for _, i, v in _torque_log(log)}  # the IDs that were ever armed (the others never)
        assert last and set(last) <= set(IDS) and set(last.values()) == {0}, _torque_log(log)
    finally:
        if run is not None and run.poll() is None:
            run.kill()
            run.wait()
        os.kill(emu.pid, signal.SIGCONT)
        stop_emulator(emu)
    said = (tmp_path / "emu.err").read_text()
    m = re.search(r"fell ([0-9.]+) s behind real time .*; ([0-9.]+) s of it with torque on", said)
    assert m is not None, said
    assert float(m.group(2)) > 0.0, m.group(0)
