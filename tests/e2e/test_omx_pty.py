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
Until 2026-12-22 an expected failure: the emulator fell 0.3-2 s behind real time (its idle ticks waited
1 ms after each 1 ms of integration, and the chain with its play cost about 0.6 ms of CPU per emulated
ms), and the driver's reply wait was a busy spin beside it. Measured since (`held_steps = 2`, ticks every
1 ms, reads that wait, the emulated servos at Return Delay 0 as the README's first hour sets real ones):
this test 4 of 4 beside two CPU burners and 5 of 5 beside one; the same run by hand 3 of 3 quiet
(settling 1.905-1.910 s, 9-39 of ~600 deadlines missed). With the default 500 us return delay one run of
12 missed (a SYNC READ of four then took 2.2 ms of the 5 ms cycle).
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
