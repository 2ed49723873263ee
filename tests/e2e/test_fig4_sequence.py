"""The Fig. 4 experiment on the emulator (true friction and quantization on): four starts in sequence, each
reached first, then the same tau_s = 3 s move to upright; the TBG law (Theorem 3.2, the paper's K_f) and
Polyakov's fixed-time law through the same loop, driver and emulator."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from hil.cli import main
from hil.config.app import AppConfig, load_config, with_overrides
from hil.figures.fig4 import Move, moves
from hil.runtime.run import RunResult
from hil.telemetry import COLUMN_INDEX, Phase

from .conftest import ROOT, virtual_experiment

C = COLUMN_INDEX
PERIOD = 1e-3


def _fig4_cfg() -> AppConfig:
    cfg = load_config(ROOT / "configs" / "paper_fig4.toml")
    return with_overrides(cfg, experiment={"realtime": False})


@pytest.fixture(scope="module")
def tbg_run() -> RunResult:
    return virtual_experiment(_fig4_cfg()).execute()


@pytest.fixture(scope="module")
def polyakov_run() -> RunResult:
    return virtual_experiment(with_overrides(_fig4_cfg(), controller={"law": "polyakov"})).execute()


def _reached_by(m: Move, t_check: float, tol_q: float = 0.01, tol_dq: float = 0.05) -> bool:
    """|theta - theta_d| < tol_q and |dtheta| < tol_dq at every cycle from t_check to the segment's end."""
    after = m.t >= t_check - 1e-9
    return bool(
        after.any()
        and np.all(np.abs(m.theta[after] - m.target) < tol_q)
        and np.all(np.abs(m.dtheta[after]) < tol_dq)
    )


def test_paper_config_is_the_papers_experiment() -> None:
    cfg = load_config(ROOT / "configs" / "paper_fig4.toml")
    assert cfg.sequence is not None and len(cfg.sequence.starts) == 4
    assert cfg.controller.law == "linear" and cfg.law_params["linear"].K_f == (11.0, 1.1)
    assert cfg.tbg.kind == "optimal" and cfg.tbg.degree == 8
    assert cfg.experiment.tau_s == 3.0 and cfg.experiment.theta_d == math.pi
    assert cfg.controller.friction_compensation == "reference"
    assert cfg.comparison.laws == ("polyakov",) and cfg.law_params["polyakov"].nominal_s == 3.0


def test_each_start_is_reached_then_moved_to_upright(tbg_run: RunResult) -> None:
    cfg = _fig4_cfg()
    assert cfg.sequence is not None
    assert tbg_run.summary["exit_reason"] == "completed", tbg_run.detail
    segs = tbg_run.summary["segments"]
    assert [g["phase"] for g in segs] == ["REACH", "MOVE"] * 4
    for reach, move, q0 in zip(segs[0::2], segs[1::2], cfg.sequence.starts, strict=True):
        assert reach["target"] == q0
        assert abs(move["e_i"][0] + math.pi - q0) < 0.01  # the move really starts from the start angle
        assert abs(move["e_i"][1]) < 0.05  # at rest
    phases = tbg_run.rows[:, C["state"]].astype(int)
    assert set(phases.tolist()) == {Phase.FIRST_READ, Phase.REACH, Phase.MOVE, Phase.HOLD}


def test_the_four_tbg_moves_reach_upright_at_tau_s_within_two_cycles_and_stay(tbg_run: RunResult) -> None:
    ms = list(moves(tbg_run))
    assert len(ms) == 4
    for m in ms:
        assert _reached_by(m, m.tau_s + 2 * PERIOD), f"q0 = {m.q0:.2f}: not at upright by tau_s + 2 ms"
        assert m.t[-1] > m.tau_s + 1.0  # and it stays for the whole hold, not just one sample
        assert m.settling_time is not None and m.settling_time <= m.tau_s + 2 * PERIOD


def test_polyakov_settles_at_times_that_depend_on_the_start(
    tbg_run: RunResult, polyakov_run: RunResult
) -> None:
    """The paper's claim for Fig. 4(c) against 4(b): the TBG's settling time does not depend on the start,
    Polyakov's does."""
    assert polyakov_run.summary["exit_reason"] == "completed", polyakov_run.detail
    tbg_ts = [m.settling_time for m in moves(tbg_run)]
    pol = list(moves(polyakov_run))
    pol_ts = [m.settling_time for m in pol]
    assert len(pol) == 4 and all(t is not None for t in pol_ts), pol_ts
    assert max(pol_ts) - min(pol_ts) > 0.5  # measured: 1.90, 2.33, 2.62, 2.70 s
    assert max(tbg_ts) - min(tbg_ts) < 0.1  # measured: 2.80 .. 2.87 s
    # Polyakov's law really ran (no reference trajectory: theta_ref is the target from t_i on) ...
    r = polyakov_run.rows
    in_move = r[:, C["state"]].astype(int) == Phase.MOVE
    assert np.all(r[in_move, C["theta_ref"]] == math.pi)
    # ... and asked for several times the TBG's peak torque from the first start, as the paper shows
    assert np.nanmax(np.abs(pol[0].tau)) > 2.0 * np.nanmax(np.abs(next(moves(tbg_run)).tau))


def test_without_the_reference_feed_forward_the_linear_law_stops_short() -> None:
    """Why friction_compensation = "reference" is the default: with the driver's measured-velocity
    compensation the paper's soft K_f leaves the bob short of upright at t_f (one start is enough)."""
    cfg = with_overrides(
        _fig4_cfg(),
        controller={"friction_compensation": "measured"},
        experiment={"hold_s": 0.2},
        sequence={"starts": (0.0,)},
    )
    (m,) = moves(virtual_experiment(cfg).execute())
    assert not _reached_by(m, m.tau_s + 2 * PERIOD)


def test_cli_writes_fig4_with_the_comparison(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """`tbg-hil run CONFIG --virtual-time --plot DIR`: both runs, the figure, Polyakov's tuning reported."""
    text = (ROOT / "configs" / "paper_fig4.toml").read_text()
    text = text.replace("starts = [0.0, 0.6, 1.2, 1.8]", "starts = [0.0, 1.2]").replace(
        "hold_s = 1.5 ", "hold_s = 0.3 "
    )
    cfg = tmp_path / "fig4.toml"
    cfg.write_text(text)
    code = main(["run", str(cfg), "--virtual-time", "--json", "--plot", str(tmp_path / "figs")])
    assert code == 0
    s = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    pol = s["comparison"]["polyakov"]
    assert s["exit_reason"] == "completed" and pol["exit_reason"] == "completed"
    assert [g["phase"] for g in pol["segments"]] == ["REACH", "MOVE"] * 2
    assert any("Polyakov ILF time scale" in n for n in pol["notes"])
    fig = tmp_path / "figs" / "fig4.png"
    assert s["figures"] == [str(fig)] and fig.stat().st_size > 20_000


def test_plot_of_a_single_run(tmp_path: Path) -> None:
    from hil.figures.fig4 import plot_run

    cfg = load_config(ROOT / "configs" / "pendulum.toml")
    cfg = with_overrides(cfg, experiment={"realtime": False, "hold_s": 0.2, "tau_s": 2.0})
    res = virtual_experiment(cfg).execute()
    path = plot_run(res, str(tmp_path / "figs"))
    assert path.name == "run.png" and path.stat().st_size > 10_000
    assert np.isfinite(res.rows[1:, C["tau"]]).all()
