"""Telemetry of a whole `run` (virtual time, real driver, in-process emulator): the .rrd streamed by
the Rerun sink holds the same samples as the Parquet recording of the same run, and a stalled Rerun
sink changes neither the loop's deadlines nor the recording."""

from __future__ import annotations

import io
import threading
from pathlib import Path

import numpy as np

from hil.clock import VirtualClock
from hil.config.app import AppConfig
from hil.telemetry import load_recording
from hil.telemetry.rerun_sink import RerunSink, rrd_cycle_columns
from hil.telemetry.schema import CYCLE_COLUMNS
from hil.wiring.experiment import RunOptions, build_experiment
from tests.e2e.conftest import virtual_experiment

# per-phase CPU times are real (perf_counter) costs, different in every run; everything else is virtual
DETERMINISTIC = [c for c in CYCLE_COLUMNS if c not in ("t_read", "t_compute", "t_write", "t_log")]


def test_rrd_of_a_run_matches_its_parquet_recording(base_cfg: AppConfig, tmp_path: Path) -> None:
    rrd = tmp_path / "run.rrd"
    exp = virtual_experiment(base_cfg, record=tmp_path / "run.parquet", rerun="save", rerun_target=str(rrd))
    res = exp.execute()
    assert res.reason.value == "completed"
    parquet = load_recording(tmp_path / "run.parquet")
    streamed = rrd_cycle_columns(rrd)
    assert parquet["t"].size == res.rows.shape[0] > 4000
    for name in CYCLE_COLUMNS:
        assert streamed[name].size == parquet[name].size, name
        if name == "t":
            np.testing.assert_allclose(streamed[name], parquet[name], rtol=0, atol=1e-9)
        else:
            np.testing.assert_array_equal(streamed[name], parquet[name], err_msg=name)


class _StalledSink(RerunSink):
    """A real Rerun sink whose sender hangs on its first batch (a viewer that stopped reading)."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        self.release = threading.Event()
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]

    def _send_batch(self, rows: np.ndarray, events: list) -> None:
        self.release.wait()
        super()._send_batch(rows, events)


def test_a_stalled_rerun_sink_leaves_the_run_and_recording_untouched(
    base_cfg: AppConfig, tmp_path: Path
) -> None:
    ref = virtual_experiment(base_cfg, record=tmp_path / "ref.parquet").execute()
    stalled = _StalledSink("save", str(tmp_path / "s.rrd"), capacity=512, out=io.StringIO())
    options = RunOptions(virtual_time=True, record=str(tmp_path / "run.parquet"))
    exp = build_experiment(base_cfg, options, clock=VirtualClock(), extra_sinks=[stalled])
    res = exp.execute()
    stalled.release.set()
    stalled.close()
    assert res.reason.value == "completed"
    assert stalled.dropped > 0  # the sink lagged and said so, instead of holding the loop
    got, want = load_recording(tmp_path / "run.parquet"), load_recording(tmp_path / "ref.parquet")
    assert got["t"].size == want["t"].size == ref.rows.shape[0]
    for name in DETERMINISTIC:
        np.testing.assert_array_equal(got[name], want[name], err_msg=name)
