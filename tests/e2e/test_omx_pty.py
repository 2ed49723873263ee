"""Real time, two processes: `tbg-hil emulate --config configs/omx.toml` serves the 4-joint chain on a pty,
`tbg-hil run configs/omx.toml --port PTY` drives it through the real driver, as a user would before powering
a real OMX. Rate 200 Hz (a pty between two processes on a shared 2-core VM has 1-3 ms round trips; 1 kHz is
for the in-process emulator and real hardware). The emulator is started seconds before the run arms it, so
this is also the bench situation of an arm switched on and left with its torque off: the arm rests in its
power-up pose until then (`[emulator.chain] rest_until_armed`); without that rest it had swung down to hang
at q_2 ~ pi (issue 27: the run then tripped joint 2's angle limit, reading 3.151 rad).

Afterwards a second connection reads every servo's Torque Enable (0) and Present Position: joint 1 (its axis
vertical: gravity does not turn it) still within 1e-2 rad of its reach pose; joints 2-4, no longer held,
sag under gravity as a real OMX does with its torque off, so at least one of them has left the reach pose.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from drivers.dynamixel import Bus
from drivers.errors import CommError
from tests.e2e.test_stop_pty import stop_emulator

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "configs" / "omx.toml"
TBG_HIL = [sys.executable, "-m", "hil"]
IDS = (11, 12, 13, 14)
TARGETS = (0.6, 0.3, -0.2, 0.5)

pytestmark = [
    pytest.mark.realtime,
    pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs Linux ptys"),
]


def _read(bus: Bus, dxl: int, name: str) -> int:
    for attempt in range(10):  # a pty round trip on a loaded VM sometimes outlasts the timeout
        try:
            return bus.read_register(dxl, name)
        except CommError:
            if attempt == 9:
                raise
    raise AssertionError("unreachable")


@pytest.mark.xfail(
    reason="issue 27: the 3.151 rad angle-limit trip is fixed (the arm fell before it was armed; "
    "tests/sim_backend/test_chain_rest.py); not yet seen passing: at load 10-13 on the shared 2-core VM a "
    "READ round trip to `emulate --config configs/omx.toml` measured p50 7-11 ms at rest and 11-20 ms armed "
    "(p99 28-60 ms) against the driver's ~13 ms reply timeout on a pty, so the set-up of four servos loses "
    "comm (also at experiment.rate_hz=125), and the emulator falls behind real time (it says so on stderr); "
    "to be judged alone on a quiet machine",
    strict=False,
)
def test_omx_on_a_pty_completes_and_ends_with_torque_off(tmp_path: Path) -> None:
    emu = subprocess.Popen(
        [*TBG_HIL, "emulate", "--config", str(CONFIG)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )
    try:
        assert emu.stdout is not None
        path = emu.stdout.readline().strip()
        assert path.startswith("/dev/"), emu.stderr.read() if emu.stderr else path
        run = subprocess.run(
            [*TBG_HIL, "run", str(CONFIG), "--port", path, "--json", "--rerun", "off",
             "experiment.rate_hz=200", "experiment.hold_s=1.0", "limits.max_missed_reads=20"],
            capture_output=True, text=True, timeout=120, cwd=tmp_path,
        )  # fmt: skip
        assert run.returncode == 0, run.stderr
        out = json.loads(run.stdout)
        assert out["exit_reason"] == "completed" and out["settled_within_tau_s"] is True, out["detail"]
        for j in out["joints"]:
            assert j["settled_within_tau_s"] and j["final_error"]["angle"] < 1e-2, j
        bus = Bus.open(path, 3_000_000, 2, margin_ms=10.0)
        try:
            assert [_read(bus, dxl, "torque_enable") for dxl in IDS] == [0, 0, 0, 0]
            # mount pi: 2048 ticks at q = 0
            q = [_read(bus, dxl, "present_position") * 2 * math.pi / 4096 - math.pi for dxl in IDS]
        finally:
            bus.close()
        assert abs(q[0] - TARGETS[0]) < 1e-2, q
        assert max(abs(a - b) for a, b in zip(q[1:], TARGETS[1:], strict=True)) > 0.05, q
    finally:
        stop_emulator(emu)
