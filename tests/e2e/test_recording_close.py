"""A recording that fails only when it is closed (issue 26, item 3; commit e1cf548): the run outran the
recorder's writer thread, so nothing was written during the run and the disk fills up at the final flush.
That run must end `recording_error` (exit 1, README exit-code table), with the safe stop done, and the
summary's saved-row count must be what the recording file on disk holds.

Deterministic: the writer thread is held idle until close (what a virtual-time run that outruns it does by
chance), and the journal file is a real file on disk that refuses bytes past a limit with ENOSPC, as a
full disk does (a partial write, then the error). Through `hil.cli.main` (the `tbg-hil` entry point) in
this process, since the failure is injected at the writer.
"""

from __future__ import annotations

import errno
import json
from pathlib import Path
from typing import Any

import pyarrow as pa
import pytest

from hil import cli
from hil.telemetry import load_recording, recorder
from hil.telemetry.recorder import BATCH_ROWS, RunRecorder

LIMIT = 150_000  # bytes the "disk" takes of the journal: a few 256-row batches, not the run's 5000 rows


class FullDiskFile:
    """A journal file on disk that takes `limit` bytes, then writes what fits and raises ENOSPC."""

    def __init__(self, path: str, limit: int) -> None:
        self._f = open(path, "wb")  # noqa: SIM115
        self.limit = limit
        self.n = 0
        self.refused = 0

    @property
    def closed(self) -> bool:
        return self._f.closed

    def write(self, data: Any) -> int:
        b = bytes(data)
        room = self.limit - self.n
        if len(b) > room:
            self._f.write(b[: max(room, 0)])
            self.n = self.limit
            self.refused += 1
            raise OSError(errno.ENOSPC, "No space left on device")
        self._f.write(b)
        self.n += len(b)
        return len(b)

    def flush(self) -> None:
        self._f.flush()

    def tell(self) -> int:
        return self.n

    def close(self) -> None:
        self._f.close()

    def writable(self) -> bool:
        return True


@pytest.fixture
def writer_fails_at_close(monkeypatch: pytest.MonkeyPatch) -> list[FullDiskFile]:
    """The writer thread never flushes during the run (it only waits for close), and the journal is a
    FullDiskFile: every row reaches the disk at the final flush, where the disk fills up."""
    files: list[FullDiskFile] = []
    real = pa.OSFile

    def os_file(path: str, mode: str = "rb") -> Any:
        if mode == "wb" and path.endswith(recorder.JOURNAL_SUFFIX):
            files.append(FullDiskFile(path, LIMIT))
            return files[-1]
        return real(path, mode)

    def idle_writer(self: RunRecorder) -> None:
        self._stop.wait()  # no periodic flush: close() flushes the whole run

    monkeypatch.setattr(recorder.pa, "OSFile", os_file)
    monkeypatch.setattr(RunRecorder, "_run", idle_writer)
    return files


def test_a_write_error_only_at_the_final_flush_is_a_recording_error(
    writer_fails_at_close: list[FullDiskFile], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    record = tmp_path / "late.parquet"
    code = cli.main(["run", "--virtual-time", "--json", "--record", str(record), "experiment.hold_s=1"])
    out = json.loads(capsys.readouterr().out)
    assert writer_fails_at_close and writer_fails_at_close[0].refused >= 1  # the disk did fill at close
    assert out["exit_reason"] == "recording_error", out["detail"]
    assert code == 1 and out["exit_code"] == 1  # README: recording_error is 1
    assert out["safe_stop"]["confirmed"] is True
    saved = out["recording_rows_saved"]
    # what the recording on disk holds, counted from the file, not from the recorder
    on_disk = len(load_recording(out["recording"])["t"])
    assert saved == on_disk
    assert 0 < saved < out["cycles"] and saved % BATCH_ROWS == 0  # whole batches fitted, the rest did not
    assert f"{saved} rows saved" in out["detail"]
    print(f"saved {saved} of {out['cycles']} cycles; detail: {out['detail']}")
    # the summary file next to the recording says the same
    written = json.loads(record.with_suffix(".json").read_text())
    assert written["exit_reason"] == "recording_error"
    assert written["recording"]["rows_saved"] == on_disk


def test_a_final_parquet_that_cannot_be_written_is_a_recording_error(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Every row reached the journal, but the final Parquet write fails (the disk filled at the very end):
    a recording_error naming the journal that holds the rows, never `completed`."""

    def no_room(table: Any, where: Any, **_kw: Any) -> None:
        Path(where).write_bytes(b"PAR1")  # a torn temporary file, as a full disk leaves
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(recorder.pq, "write_table", no_room)
    record = tmp_path / "end.parquet"
    code = cli.main(["run", "--virtual-time", "--json", "--record", str(record), "experiment.hold_s=1"])
    out = json.loads(capsys.readouterr().out)
    assert out["exit_reason"] == "recording_error", out["detail"]
    assert code == 1 and out["exit_code"] == 1
    assert not record.exists()  # no Parquet file claimed
    assert out["recording"].endswith(recorder.JOURNAL_SUFFIX)
    on_disk = len(load_recording(out["recording"])["t"])
    assert out["recording_rows_saved"] == on_disk == out["cycles"]
