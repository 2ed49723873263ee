"""The Fig. 4 experiment: four starts in sequence, each reached first, then the same tau_s move."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from hil.config import load_config
from hil.experiment import with_overrides
from hil.telemetry import COLUMN_INDEX, Phase

from .conftest import ROOT, virtual_experiment

C = COLUMN_INDEX


def test_each_start_is_reached_then_moved_to_upright_in_tau_s(tmp_path: Path) -> None:
    cfg = load_config(ROOT / "configs" / "paper_fig4.toml")
    assert cfg.sequence is not None and len(cfg.sequence.starts) == 4
    assert cfg.controller.law == "linear" and cfg.controller.K_f == (11.0, 1.1)  # the paper's law
    # the robust law (Theorem 3.3) on the emulated MX-28, whose gearbox friction the linear law cannot
    # overcome at rest (see the report); the sequence logic is the same
    cfg = with_overrides(
        cfg, controller={"law": "super_twisting"}, experiment={"realtime": False, "hold_s": 0.5}
    )
    res = virtual_experiment(cfg).execute()
    assert res.summary["exit_reason"] == "completed", res.detail
    segs = res.summary["segments"]
    assert [g["phase"] for g in segs] == ["REACH", "MOVE"] * 4
    for reach, move, q0 in zip(segs[0::2], segs[1::2], cfg.sequence.starts, strict=True):
        assert reach["target"] == q0
        assert abs(move["e_i"][0] + math.pi - q0) < 0.01  # the move really starts from the start angle
        assert abs(move["e_i"][1]) < 0.05  # at rest
        assert move["settled_within_tau_s"] is True
    phases = res.rows[:, C["state"]].astype(int)
    assert set(phases.tolist()) == {Phase.FIRST_READ, Phase.REACH, Phase.MOVE, Phase.HOLD}


def test_plot_writes_the_figure(tmp_path: Path) -> None:
    from hil.commands.run import plot_run

    cfg = load_config(ROOT / "configs" / "pendulum.toml")
    cfg = with_overrides(cfg, experiment={"realtime": False, "hold_s": 0.2, "tau_s": 2.0})
    res = virtual_experiment(cfg).execute()
    path = plot_run(res, str(tmp_path / "figs"))
    assert path.name == "run.png" and path.stat().st_size > 10_000
    assert np.isfinite(res.rows[1:, C["tau"]]).all()
