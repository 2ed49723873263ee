"""Fig. 1's shape (paper Sec. IV.A.1) and the `tbg-hil compare` command."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from hil.cli import main
from hil.offline.compare import CompareConfig, SweepConfig, run_comparison


@pytest.fixture(scope="module")
def fig1():
    # Reduced sweep: x1(0) in {1, 34, 67, 100}; 20 s is enough to see settling beyond 15 s.
    cfg = CompareConfig(sweep=SweepConfig(x1_min=1.0, x1_max=100.0, points=4, t_end=20.0))
    return run_comparison(cfg)


def test_tbg_settles_within_its_predefined_time_everywhere(fig1):
    T = fig1.result("tbg").settling_time
    assert np.all((T >= 5.5) & (T <= 6.0)), T


def test_baselines_are_tuned_to_6_s_at_x1_equal_1(fig1):
    for r in fig1.results:
        if r.name != "tbg":
            assert abs(r.settling_time[0] - 6.0) < 0.1, (r.name, r.settling_time[0])
            assert r.time_scale is not None and r.gains


@pytest.mark.parametrize("name", ["twisting", "continuous_twisting", "bhat_bernstein"])
def test_finite_time_laws_settle_later_and_later(name, fig1):
    T = fig1.result(name).settling_time
    # nan: not settled by t_end = 20 s, i.e. later than 15 s as well.
    assert not T[-1] <= 15.0, T
    finite = T[np.isfinite(T)]
    assert np.all(np.diff(finite) > 0), T


@pytest.mark.parametrize("name", ["polyakov", "zuo", "polyakov_explicit"])
def test_fixed_time_laws_stay_bounded_but_pay_in_control(name, fig1):
    r = fig1.result(name)
    assert np.all(r.settling_time < 15.0), r.settling_time
    if name != "polyakov_explicit":
        assert r.max_abs_u[-1] >= 100 * fig1.result("tbg").max_abs_u[-1]


def test_tbg_control_grows_about_linearly(fig1):
    u = fig1.result("tbg").max_abs_u
    slope = (u[-1] - u[0]) / (fig1.x1[-1] - fig1.x1[0])
    assert 0.1 < slope < 0.25 and u[-1] < 20


SMALL = """
controllers = ["tbg", "twisting"]
[sweep]
x1_min = 0.0
x1_max = 4.0
points = 3
t_end = 9.0
[tuning]
candidates = 8
"""


def test_compare_command_writes_table_summary_and_json(tmp_path, capsys):
    cfg = tmp_path / "small.toml"
    cfg.write_text(SMALL)
    out = tmp_path / "out"
    assert main(["compare", str(cfg), "--out", str(out), "--json", "--quiet", "--no-plot"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert set(summary["controllers"]) == {"tbg", "twisting"}
    tw = summary["controllers"]["twisting"]
    assert tw["x1_0"] == [0.0, 2.0, 4.0] and "r1" in tw["gains"] and len(tw["max_abs_u"]) == 3
    assert json.loads((out / "summary.json").read_text()) == summary
    rows = list(csv.DictReader((out / "fig1.csv").open()))
    assert len(rows) == 6 and {r["controller"] for r in rows} == {"tbg", "twisting"}
    for r in rows:  # a run that never settles is reported as such, not as a number
        assert (r["settled"] == "true") == math.isfinite(float(r["settling_time_s"]))
    assert all(r["settled"] == "true" for r in rows if r["controller"] == "tbg")


def test_compare_command_draws_the_figure(tmp_path):
    pytest.importorskip("matplotlib")
    cfg = tmp_path / "small.toml"
    cfg.write_text(SMALL.replace('["tbg", "twisting"]', '["tbg"]'))
    assert main(["compare", str(cfg), "--out", str(tmp_path), "--quiet"]) == 0
    assert (tmp_path / "fig1.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("[sweep]\ndt = -1.0\n", "sweep.dt"),
        ("[sweep]\npoint = 5\n", "sweep.point"),
        ('controllers = ["tbg", "pid"]\n', "controllers"),
        ("[tbg]\nK_f = [2.0]\n", "tbg.K_f"),
        ("[sweep]\nx1_min = 5.0\nx1_max = 1.0\n", "sweep"),
    ],
)
def test_bad_config_is_one_line_naming_the_key(tmp_path, capsys, text, key):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    assert main(["compare", str(cfg), "--out", str(tmp_path / "o"), "--quiet", "--no-plot"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(cfg) in err and key in err


def test_missing_config_file_is_a_user_error(tmp_path, capsys):
    assert main(["compare", str(tmp_path / "nope.toml"), "--out", str(tmp_path), "--quiet"]) == 2
    assert "no such config file" in capsys.readouterr().err
