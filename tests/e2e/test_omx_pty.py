"""Real time, two processes: `tbg-hil emulate --config configs/omx.toml` serves the 4-joint chain on a pty,
`tbg-hil run configs/omx.toml --port PTY` drives it through the real driver, as a user would before powering
a real OMX. Rate 200 Hz (a pty between two processes on a shared 2-core VM has 1-3 ms round trips; 1 kHz is
for the in-process emulator and real hardware). Afterwards a second connection reads every servo's Torque
Enable (0) and Present Position (within 1e-2 rad of the reach pose, from the emulated truth via the encoder).
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from drivers.dynamixel import Bus
from drivers.errors import CommError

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
    reason="known bug, open (issue 27): over `emulate --config configs/omx.toml` the run trips joint 2's "
    "angle limit (reads 3.151 rad against the 1.5 rad window) where the in-process emulator completes; "
    "never seen passing",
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
        bus = Bus.open(path, 3_000_000, 2)
        try:
            for dxl, target in zip(IDS, TARGETS, strict=True):
                assert _read(bus, dxl, "Torque Enable") == 0
                ticks = _read(bus, dxl, "Present Position")
                q = ticks * 2 * math.pi / 4096 - math.pi  # mount pi: 2048 ticks at q = 0
                assert abs(q - target) < 1e-2, (dxl, q)
        finally:
            bus.close()
    finally:
        emu.send_signal(signal.SIGTERM)
        try:
            emu.wait(10)
        except subprocess.TimeoutExpired:
            emu.kill()
            emu.wait()
