"""Messages that do not mislead (issue 26, item 7), through the CLI: a Rerun port that is taken is said,
and another used; a supply that sags past SUPPLY_SAG during a run is warned in the summary."""

from __future__ import annotations

import json
import socket
import subprocess
from pathlib import Path

from hil.runtime.run import SUPPLY_SAG
from tests.e2e.test_realtime_pty import TBG_HIL


def tbg(*argv: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*TBG_HIL, *argv], capture_output=True, text=True, cwd=cwd, timeout=300)


def test_rerun_serve_on_a_taken_port_says_so_and_serves_on_another(tmp_path: Path) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        proc = tbg("run", "--virtual-time", "experiment.hold_s=0.2", "--rerun", f"serve=127.0.0.1:{port}",
                   cwd=tmp_path)  # fmt: skip
    text = proc.stdout + proc.stderr
    assert f"port {port} on 127.0.0.1 is taken" in text, text[-2000:]
    served = [line for line in text.splitlines() if "serving on" in line]
    assert served and f":{port}" not in served[0], served


def test_a_supply_sag_is_warned_in_the_summary(tmp_path: Path) -> None:
    """[emulator.supply] sags 12 V to 9 V (25 %) after torque on: the run may even complete, but the
    summary says the supply fell, by how much, past the stated fraction."""
    proc = tbg("run", "--virtual-time", "--json", "experiment.hold_s=0.5", "emulator.supply.sag_to_v=9.0",
               "emulator.supply.sag_time_s=0.5", cwd=tmp_path)  # fmt: skip
    out = json.loads(proc.stdout)
    notes = [n for n in out["notes"] if "supply sagged" in n]
    assert notes, out["notes"]
    assert "9.0 V" in notes[0] and f"{SUPPLY_SAG:.0%}" in notes[0]
    clean = json.loads(tbg("run", "--virtual-time", "--json", "experiment.hold_s=0.5", cwd=tmp_path).stdout)
    assert not [n for n in clean["notes"] if "supply sagged" in n]
