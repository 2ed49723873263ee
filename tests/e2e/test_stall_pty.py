"""A process stall the run did not see, the user's case (issue 26, item 7): `tbg-hil run --port PTY`
against `tbg-hil emulate`, the run process stopped with SIGSTOP for 500 ms, then continued. The servo's
300 ms Bus Watchdog (pendulum.toml) trips; the run ends `watchdog` with the stall in its loop figures
(from the clock: before, a 36 ms max period) and its detail names a stalled process, never "packets held
up on the way" (said in 2 of 6 runs before).
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from pathlib import Path

import pytest

from tests.e2e.test_realtime_pty import short_config
from tests.e2e.test_stop_pty import servo_registers, start_emulator, start_run, stop_emulator, wait_cycling

pytestmark = [
    pytest.mark.realtime,
    pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs Linux ptys"),
]

TRIALS = 6
STOP_S = 0.5


@pytest.mark.timeout(900)
def test_a_sigstop_of_half_a_second_is_in_the_figures_and_named(tmp_path: Path) -> None:
    config = short_config(tmp_path, 3.0, 1.0)
    emu, pty = start_emulator(tmp_path)
    seen: list[tuple[float, str]] = []
    try:
        for i in range(TRIALS):
            record = tmp_path / f"stall{i}.parquet"
            proc = start_run(pty, config, record)
            wait_cycling(proc, record)
            os.kill(proc.pid, signal.SIGSTOP)
            time.sleep(STOP_S)
            os.kill(proc.pid, signal.SIGCONT)
            out, err = proc.communicate(timeout=60)
            assert "Traceback" not in err, err
            summary = json.loads(record.with_suffix(".json").read_text())
            loop, detail = summary["loop"], summary["detail"]
            seen.append((loop["period_max_us"] / 1e3, summary["exit_reason"]))
            assert summary["exit_reason"] == "watchdog", (i, detail)
            assert proc.returncode == 1, (i, out, err)
            # the stop as the clock saw it: at least the time the process was stopped
            assert loop["period_max_us"] >= STOP_S * 1e6, (i, loop)
            assert loop["stall_max_ms"] >= STOP_S * 1e3, (i, loop)
            assert "the process was stalled" in detail and "held up on the way" not in detail, (i, detail)
            assert summary["safe_stop"]["confirmed"] is True
            regs = servo_registers(pty, "torque_enable", "goal_pwm")
            assert regs == {"torque_enable": 0, "goal_pwm": 0}
    finally:
        stop_emulator(emu)
    print(f"{TRIALS} SIGSTOP {STOP_S * 1e3:.0f} ms trials: (period_max_ms, reason) {seen}")
