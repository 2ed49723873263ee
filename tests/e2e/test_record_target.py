"""`--record` never destroys a recording (issue 11, Deliver 7): an existing recording or summary is kept
byte for byte unless `--overwrite`, and a target that cannot take the recording (a directory, a
missing directory) is refused with exit 2 before the port is opened, so the servo is never armed."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest

from hil.cli import main
from hil.config.app import load_config
from hil.errors import UserError
from hil.telemetry import CYCLE_COLUMNS, RunRecorder, load_recording
from hil.wiring.experiment import RunOptions, build_experiment

ROOT = Path(__file__).resolve().parents[2]


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture
def old_recording(tmp_path: Path) -> Path:
    """A finished 5001-row recording with its summary, as an earlier run left them."""
    path = tmp_path / "run.parquet"
    rec = RunRecorder(path)
    rows = np.arange(5001 * len(CYCLE_COLUMNS), dtype=float).reshape(5001, len(CYCLE_COLUMNS))
    for row in rows:
        rec.append(row)
    rec.close()
    rec.write_summary({"exit_reason": "completed"})
    assert load_recording(path)["t"].size == 5001
    return path


def one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    return err[0]


@pytest.mark.parametrize("extra", [[], ["experiment.tau_s=0.3"]])  # also a run that would be refused
def test_an_existing_recording_survives_a_refused_run_byte_for_byte(
    old_recording: Path, capsys: pytest.CaptureFixture[str], extra: list[str]
) -> None:
    summary = old_recording.with_suffix(".json")
    before = digest(old_recording), digest(summary)
    assert main(["run", *extra, "--virtual-time", "--record", str(old_recording)]) == 2
    line = one_error_line(capsys)
    assert str(old_recording) in line and "--overwrite" in line
    assert (digest(old_recording), digest(summary)) == before
    assert load_recording(old_recording)["t"].size == 5001


def test_an_existing_summary_alone_is_kept_too(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    summary = tmp_path / "run.json"
    summary.write_text('{"exit_reason": "completed"}\n')
    assert main(["run", "--virtual-time", "--record", str(tmp_path / "run.parquet")]) == 2
    assert "run.json exists" in one_error_line(capsys)
    assert summary.read_text() == '{"exit_reason": "completed"}\n'


def test_the_refusal_comes_before_connecting(old_recording: Path) -> None:
    """build_experiment opens no port (execute() does): refused there, nothing reached the servo."""
    cfg = load_config(ROOT / "configs" / "pendulum.toml")
    with pytest.raises(UserError, match="--overwrite"):
        build_experiment(cfg, RunOptions(virtual_time=True, record=str(old_recording)))


def test_overwrite_replaces_it(old_recording: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["run", "--virtual-time", "--duration", "0.1", "--record", str(old_recording), "--overwrite"]
    assert main(args) == 0
    rows = load_recording(old_recording)["t"].size
    assert 100 <= rows < 200  # the new run's 0.1 s at 1 kHz, not the old 5001 rows


@pytest.mark.parametrize("which", ["run.parquet", "run.json"])
def test_a_directory_as_the_target_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], which: str
) -> None:
    (tmp_path / which).mkdir()
    assert main(["run", "--virtual-time", "--record", str(tmp_path / "run.parquet")]) == 2
    assert "is a directory" in one_error_line(capsys)
    assert not (tmp_path / "run.parquet.partial.arrows").exists()


def test_a_comparison_recording_is_checked_before_the_first_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """configs/paper_fig4.toml runs TBG, then Polyakov to NAME.polyakov.parquet: checked up front."""
    kept = tmp_path / "fig4.polyakov.parquet"
    kept.write_bytes(b"an earlier comparison run")
    args = ["run", str(ROOT / "configs" / "paper_fig4.toml"), "--virtual-time"]
    assert main([*args, "--record", str(tmp_path / "fig4.parquet")]) == 2
    assert "fig4.polyakov.parquet exists" in one_error_line(capsys)
    assert kept.read_bytes() == b"an earlier comparison run"
    assert not (tmp_path / "fig4.parquet").exists()  # the TBG run never started
