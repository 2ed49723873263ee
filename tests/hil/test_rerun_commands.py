"""`--rerun` on `tbg-hil simulate` and `tbg-hil compare`: the saved recording, read back with rerun's own
reader, holds exactly what the command's CSV / JSON outputs hold; bad values fail before the work."""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hil.cli import main
from hil.telemetry.offline import SWEEP_SCALE, SWEEP_TIMELINE, default_is_off, rerun_spec
from hil.telemetry.rerun_sink import default_rerun_mode, read_rrd_scalars
from tests.hil.test_compare import SMALL as SMALL_COMPARE  # the same reduced sweep

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def _csv_columns(path: Path) -> dict[str, np.ndarray]:
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def _rrd_column(path: Path, entity: str, component: str, timeline: str) -> tuple[np.ndarray, list]:
    """(timeline values, component values) of one entity, from rerun's reader (for non-Scalars data)."""
    from rerun.chunk import RrdReader

    index: list[np.ndarray] = []
    values: list = []
    for chunk in RrdReader(str(path)).stream():
        if str(chunk.entity_path).lstrip("/") != entity:
            continue
        batch = chunk.to_record_batch()
        if component not in batch.schema.names:
            continue
        if timeline in batch.schema.names:
            index.append(batch.column(timeline).cast("int64").to_numpy(zero_copy_only=False))
        values.extend(batch.column(component).flatten().to_pylist())
    return (np.concatenate(index) if index else np.array([], dtype=np.int64)), values


def test_simulate_recording_matches_its_csv(tmp_path: Path) -> None:
    rrd, table = tmp_path / "sim.rrd", tmp_path / "sim.csv"
    argv = ["simulate", str(CONFIGS / "third_order.toml"), "--save", str(table), "--rerun", f"save={rrd}"]
    assert main(argv) == 0
    want = _csv_columns(table)
    got = read_rrd_scalars(rrd)
    n = len(want["t"])
    assert n == 1000  # 10 s stored every 10 ms
    for j in (1, 2, 3):
        t, v = got[f"simulate/e{j}"]
        assert v.shape == (n, 2)  # one sample per CSV row, e_j beside (H(t) e_i)_j
        np.testing.assert_allclose(t, want["t"], atol=1e-9)
        np.testing.assert_allclose(v[:, 0], want[f"e{j}"], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(v[:, 1], want[f"e{j}_ref"], rtol=1e-9, atol=1e-12)
    t, v = got["simulate/u"]
    np.testing.assert_allclose(t, want["t"], atol=1e-9)
    np.testing.assert_allclose(v[:, 0], want["u"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(v[:, 1], want["u_ff"], rtol=1e-9, atol=1e-12)
    _, docs = _rrd_column(rrd, "simulate/summary", "TextDocument:text", "sim_time")
    assert len(docs) == 1 and "super_twisting" in docs[0] and "settling_time" in docs[0]


def test_compare_recording_matches_its_table_and_summary(tmp_path: Path, capsys) -> None:
    cfg, out, rrd = tmp_path / "small.toml", tmp_path / "out", tmp_path / "cmp.rrd"
    cfg.write_text(SMALL_COMPARE)
    argv = ["compare", str(cfg), "--out", str(out), "--json", "--quiet", "--no-plot", "--rerun", str(rrd)]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    got = read_rrd_scalars(rrd)
    names = ["tbg", "twisting"]
    x1 = np.array(summary["controllers"]["tbg"]["x1_0"])
    for metric, key in (("settling_time", "settling_time_s"), ("max_abs_u", "max_abs_u")):
        t, v = got[f"compare/{metric}"]
        assert v.shape == (3, 2)  # one sample per x1(0), one series per controller
        np.testing.assert_allclose(t, x1, atol=1e-9)  # sim_time carries x1(0)
        for k, name in enumerate(names):
            want = np.array([np.nan if x is None else x for x in summary["controllers"][name][key]], float)
            np.testing.assert_allclose(v[:, k], want, rtol=1e-12, equal_nan=True)
    # never settled: a gap (NaN) in the plot exactly where the CSV says "settled = false"
    rows = list(csv.DictReader((out / "fig1.csv").open()))
    t_settle = got["compare/settling_time"][1]
    for r in rows:
        i = int(np.argmin(abs(x1 - float(r["x1_0"]))))
        assert math.isnan(t_settle[i, names.index(r["controller"])]) == (r["settled"] == "false")
    assert any(r["settled"] == "false" for r in rows)  # the small sweep has one such run
    np.testing.assert_allclose(got["compare/log10_max_abs_u"][1], np.log10(got["compare/max_abs_u"][1]))
    seq, _ = _rrd_column(rrd, "compare/settling_time", "Scalars:scalars", SWEEP_TIMELINE)
    assert sorted(seq.tolist()) == [round(SWEEP_SCALE * x) for x in x1]
    _, docs = _rrd_column(rrd, "compare/gains", "TextDocument:text", "sim_time")
    assert len(docs) == 1
    for name in names:
        assert summary["controllers"][name]["label"] in docs[0]
    for gain in summary["controllers"]["twisting"]["gains"]:
        assert f"{gain} = " in docs[0]


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["simulate", str(CONFIGS / "third_order.toml"), "--rerun", "save=plots.txt"], ".rrd"),
        (["simulate", str(CONFIGS / "third_order.toml"), "--rerun", "bogus"], "unknown mode"),
        (["simulate", str(CONFIGS / "third_order.toml"), "--rerun", "connect=http://x"], "rerun+http://"),
    ],
)
def test_bad_rerun_value_is_one_line_naming_the_fix(argv, needle, capsys) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err and "--rerun" in err


def test_bad_rerun_value_fails_before_the_sweep(tmp_path: Path, capsys) -> None:
    cfg, out = tmp_path / "small.toml", tmp_path / "out"
    cfg.write_text(SMALL_COMPARE)
    bad = str(tmp_path / "missing" / "x.rrd")
    assert main(["compare", str(cfg), "--out", str(out), "--quiet", "--no-plot", "--rerun", bad]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert not (out / "fig1.csv").exists()


@pytest.mark.parametrize(
    "env",
    [{}, {"DISPLAY": ":0"}, {"WAYLAND_DISPLAY": "w"}, {"DISPLAY": ":0", "CI": "1"}, {"CI": "true"}],
)
def test_default_off_follows_the_project_default(env) -> None:
    assert default_is_off(env) == (default_rerun_mode(env) == "off")
    assert (rerun_spec(None, env) is None) == default_is_off(env)


def test_off_never_loads_rerun(tmp_path: Path) -> None:
    cfg = str(CONFIGS / "third_order.toml")
    code = (
        "import sys; from hil.cli import main; "
        f"assert main(['simulate', {cfg!r}, 'simulation.t_end=1', '--json']) == 0; "
        f"assert main(['simulate', {cfg!r}, 'simulation.t_end=1', '--rerun', 'off']) == 0; "
        "print('rerun' in sys.modules)"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "False"
