"""No recording lost in silence (issue 26, item 3), through the CLI: a crash journal is never replaced
without --overwrite and `tbg-hil recover` turns it into the Parquet file; a full disk stops the run safely
with its own reason and says how many rows were saved; two runs on one --record path: the second refused.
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

from hil.telemetry import load_recording
from tests.e2e.test_realtime_pty import TBG_HIL

JOURNAL = ".partial.arrows"


def tbg(*argv: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*TBG_HIL, *argv], capture_output=True, text=True, cwd=cwd, timeout=300)


def start(*argv: str, cwd: Path) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [*TBG_HIL, *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=cwd
    )


def wait_for(path: Path, size: int, proc: subprocess.Popen[str], timeout: float = 60) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        if path.exists() and path.stat().st_size > size:
            return
        time.sleep(0.005)
    raise AssertionError(f"{path} never grew past {size} bytes (rc {proc.poll()})")


def test_a_crash_journal_is_kept_and_recovered(tmp_path: Path) -> None:
    record = tmp_path / "k.parquet"
    journal = record.with_name(record.name + JOURNAL)
    proc = start("run", "--record", str(record), "experiment.realtime=false", cwd=tmp_path)
    wait_for(journal, 40_000, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait(30)
    before = journal.read_bytes()
    rows = len(load_recording(journal)["t"])
    assert rows > 10
    again = tbg("run", "--virtual-time", "--record", str(record), cwd=tmp_path)
    assert again.returncode == 2 and "crash journal" in again.stderr and "tbg-hil recover" in again.stderr
    assert journal.read_bytes() == before and not record.exists()  # untouched, the servo never armed
    rec = tbg("recover", str(record), cwd=tmp_path)
    assert rec.returncode == 0, rec.stderr
    assert f"recovered {rows} rows" in rec.stdout
    assert len(load_recording(record)["t"]) == rows and not journal.exists()


def test_two_runs_on_one_record_path_the_second_is_refused(tmp_path: Path) -> None:
    record = tmp_path / "c.parquet"
    first = start("run", "--virtual-time", "--record", str(record), "experiment.hold_s=50",
                  cwd=tmp_path)  # fmt: skip
    try:
        wait_for(record.with_name(record.name + JOURNAL), 20_000, first)
        second = tbg("run", "--virtual-time", "--overwrite", "--record", str(record), cwd=tmp_path)
        assert first.poll() is None  # still recording while the second was refused
    finally:
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=60)
    assert second.returncode == 2, second.stderr
    assert "another tbg-hil run is recording to it" in second.stderr
    assert "armed" not in second.stdout + second.stderr
    summary = json.loads(record.with_suffix(".json").read_text())  # the first run's, whole
    assert summary["exit_reason"] == "interrupted" and first.returncode == 130, summary["detail"]
    assert summary["recording"]["rows"] == len(load_recording(record)["t"])


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    """A 300 kB tmpfs: a full disk a run meets part way through (root only; else skipped)."""
    if not sys.platform.startswith("linux") or os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root on Linux")
    where = tmp_path / "disk"
    where.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=300k", "tmpfs", str(where)]).returncode != 0:
        pytest.skip("cannot mount a tmpfs here")
    try:
        yield where
    finally:
        with contextlib.suppress(Exception):
            subprocess.run(["umount", str(where)], check=False)


def test_a_full_disk_stops_the_run_safely_and_says_how_many_rows_were_saved(small_disk: Path) -> None:
    record = small_disk / "full.parquet"
    proc = tbg("run", "--virtual-time", "--json", "--record", str(record), cwd=small_disk.parent)
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.returncode == 1, proc.stderr
    out = json.loads(proc.stdout)
    assert out["exit_reason"] == "recording_error", out["detail"]
    assert out["safe_stop"]["confirmed"] is True
    saved = out["recording_rows_saved"]
    assert 0 < saved < out["cycles"]
    assert f"{saved} rows saved" in out["detail"]
    # what the summary names exists and holds at least the rows it says were saved
    assert Path(out["recording"]).exists()
    assert len(load_recording(out["recording"])["t"]) >= saved


def test_a_disk_full_from_the_start_is_a_recording_error_not_a_completed_run(small_disk: Path) -> None:
    """The disk full before the first row: either refused before the run (no journal can be created), or
    stopped at the writer's first failed flush with 0 rows saved; never `completed`, always a safe stop."""
    (small_disk / "filler").write_bytes(b"\0" * (300 * 1024))  # fills it (tmpfs rounds to pages)
    proc = tbg("run", "--virtual-time", "--json", "--record", str(small_disk / "r.parquet"),
               cwd=small_disk.parent)  # fmt: skip
    assert "Traceback" not in proc.stderr, proc.stderr
    if proc.returncode == 2:
        assert "cannot write the journal" in proc.stderr
        return
    out = json.loads(proc.stdout)
    assert proc.returncode == 1 and out["exit_reason"] == "recording_error", out["detail"]
    assert out["recording_rows_saved"] == 0 and "0 rows saved" in out["detail"]
    assert out["safe_stop"]["confirmed"] is True
