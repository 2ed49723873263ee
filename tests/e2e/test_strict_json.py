"""Strict JSON (issues 24 item 4, 26 item 6): every command's `--json` output parses with a parser that
rejects NaN and Infinity (as JavaScript's JSON.parse, jq or serde_json do), on success and on failure
exits; a value that has no number is null with its reason beside it."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

import pytest

from tests.e2e.test_hostile_files import bad_urdf
from tests.e2e.test_realtime_pty import BAUD, ROOT, TBG_HIL
from tests.e2e.test_stop_pty import stop_emulator


def _reject(token: str) -> Any:
    raise ValueError(f"not JSON: {token}")


def strict_loads(text: str) -> Any:
    return json.loads(text, parse_constant=_reject)


def tbg_json(*argv: str, cwd: Path) -> tuple[int, Any, str]:
    proc = subprocess.run([*TBG_HIL, *argv], capture_output=True, text=True, cwd=cwd, timeout=300)
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = [line for line in proc.stdout.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stdout[-3000:]
    return proc.returncode, strict_loads(lines[0]), proc.stderr


def test_the_strict_parser_rejects_what_python_prints() -> None:
    """The parser of these tests is the strict one (else they could not fail)."""
    with pytest.raises(ValueError):
        strict_loads('{"angle": NaN}')
    with pytest.raises(ValueError):
        strict_loads("[Infinity]")


def test_a_run_that_ends_before_its_first_cycle(tmp_path: Path) -> None:
    """tau_s = 0.3 is refused before torque on: no state to report, so final_error is null, with why."""
    code, out, _ = tbg_json("run", "--virtual-time", "--json", "experiment.tau_s=0.3", cwd=tmp_path)
    assert code == 2 and out["exit_code"] == 2
    assert out["exit_reason"] in ("infeasible", "setup_error")
    fe = out["final_error"]
    assert fe is None or (fe.get("angle") is None and "angle_null_reason" in fe), fe


def test_a_normal_run_and_its_recording(tmp_path: Path) -> None:
    code, out, _ = tbg_json(
        "run", "--virtual-time", "--json", "experiment.hold_s=0.2", "--record", str(tmp_path / "r.parquet"),
        cwd=tmp_path,
    )  # fmt: skip
    assert out["exit_code"] == code
    strict_loads((tmp_path / "r.json").read_text())


def test_a_bad_urdf(tmp_path: Path) -> None:
    cfg = bad_urdf(tmp_path, '<mass value="0.0963"/>', '<mass value="nan"/>')
    proc = subprocess.run(
        [*TBG_HIL, "run", str(cfg), "--virtual-time", "--json"], capture_output=True, text=True, cwd=tmp_path,
        timeout=120,
    )  # fmt: skip
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    for line in proc.stdout.splitlines():  # refused before any run: nothing, or strict JSON
        strict_loads(line)


def test_identify_stopped_at_once(tmp_path: Path) -> None:
    """identify's failure exit (its first leg leaves a tiny angle window): the stopped JSON."""
    code, out, _ = tbg_json(
        "identify", "--virtual-time", "--json", "experiment.realtime=false", "limits.speed_max=0.02",
        cwd=tmp_path,
    )  # fmt: skip
    assert code != 0 and out["exit_code"] == code


@pytest.mark.parametrize(
    "argv",
    [
        ["design", "--order", "2", "--tau", "3", "--json"],
        ["simulate", "--json", "simulation.t_end=2"],
        ["compare", "--out", "OUT", "--json", "--no-plot", "--quiet"],
    ],
    ids=["design", "simulate", "compare"],
)
def test_offline_commands(tmp_path: Path, argv: list[str]) -> None:
    argv = [str(tmp_path / "out") if a == "OUT" else a for a in argv]
    code, _out, err = tbg_json(*argv, cwd=tmp_path)
    assert code == 0, err


def test_scan_over_a_pty(tmp_path: Path) -> None:
    emu = subprocess.Popen(
        [*TBG_HIL, "emulate", "--baud", str(BAUD), "--config", str(ROOT / "configs" / "pendulum.toml")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
    )  # fmt: skip
    try:
        assert emu.stdout is not None
        pty = emu.stdout.readline().strip()
        _code, out, _ = tbg_json(
            "scan", "--port", pty, "--baud", str(BAUD), "--ids", "1", "--json", cwd=tmp_path
        )
    finally:
        stop_emulator(emu)
    assert out is not None
