"""Present Current in a run's telemetry (issue 22): the `current` column [A] per joint, measured in the
cycle's one read. On a current-mode servo the emulator's ideal current loop makes the winding current
the Goal Current, so in the hold each cycle's Present Current is the previous cycle's torque over k_t,
within the two roundings (Goal Current to the unit, Present Current to the unit), through the move and
the hold; on the MX-28, which
senses no current, the column is NaN."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from hil.cli import main
from hil.telemetry.rerun_sink import rrd_cycle_columns
from hil.telemetry.schema import Phase

ROOT = Path(__file__).resolve().parents[2]
# XM430-W350 e-manual: stall 4.1 N m at 2.3 A (12 V), Present Current unit 2.69 mA
K_T = 4.1 / 2.3
UNIT = 2.69e-3


def _run(config: str, tmp_path: Path, *extra: str) -> dict:
    out, err = io.StringIO(), io.StringIO()
    argv = ["run", str(ROOT / "configs" / config), "--virtual-time", "--json", "--record",
            str(tmp_path / "run.parquet"), *extra, "experiment.realtime=false"]  # fmt: skip
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    summary = json.loads(out.getvalue().splitlines()[-1])
    assert code == 0 and summary["exit_reason"] == "completed", (summary["detail"], err.getvalue())
    return summary


def test_current_mode_recording_carries_present_current_equal_to_tau_over_k_t(tmp_path: Path) -> None:
    rrd = tmp_path / "run.rrd"
    # theta_d off upright, so that the hold carries gravity (m g l sin 2.5 = 0.13 N m, ~27 units): at pi the
    # hold band's linear law holds the upright pendulum with ~0 current and the check there would be vacuous
    _run("xm430.toml", tmp_path, "--rerun", f"save={rrd}", "experiment.theta_d=2.5")
    table = pq.read_table(tmp_path / "run.parquet")
    assert table.schema.field("current").metadata == {b"unit": b"A"}
    current, tau = table["current"].to_numpy(), table["tau"].to_numpy()
    state = table["state"].to_numpy()
    moving = np.flatnonzero((state == Phase.MOVE) | (state == Phase.HOLD))
    assert moving.size > 4000 and np.all(np.diff(moving) == 1)
    k = moving[1:]
    # the read at cycle k sees the current of the command written at cycle k - 1 (not cycle k's: in the
    # move the torque changes by up to ~13 units a cycle, so a recorded command would miss this bound)
    err = current[k] - tau[k - 1] / K_T
    assert np.max(np.abs(err)) <= UNIT + 1e-9, np.max(np.abs(err)) / UNIT
    assert np.all(np.abs(np.round(current[k] / UNIT) * UNIT - current[k]) < 1e-9)  # whole units
    hold = moving[state[moving] == Phase.HOLD]
    assert hold.size > 1000 and np.max(np.abs(current[hold])) > 3 * UNIT  # holding against gravity
    assert current[state == Phase.FIRST_READ][0] == 0.0  # read before torque on
    streamed = rrd_cycle_columns(rrd, ("current",))
    np.testing.assert_array_equal(streamed["current"], current)


def test_a_servo_without_current_sensing_records_nan(tmp_path: Path) -> None:
    _run("pendulum.toml", tmp_path)
    table = pq.read_table(tmp_path / "run.parquet")
    current = table["current"].to_numpy()
    assert current.size > 1000 and np.all(np.isnan(current))
