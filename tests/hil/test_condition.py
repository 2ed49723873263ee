"""Fig. 3's gains against Theorem 3.3's condition (hil.offline.condition): the paper's k2 = 3 is below
M = max |rho'| = 4 for rho = 2 (1 + sin 2t), and the run says so beside a corrected one."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hil.config.simulate import load_simulation
from hil.offline.condition import disturbance_slope, gain_condition

FIG3 = Path(__file__).resolve().parents[2] / "configs" / "third_order.toml"


def test_M_is_the_analytic_slope_bound_of_the_disturbance() -> None:
    cfg = load_simulation(FIG3, [])
    t = np.linspace(0.0, cfg.simulation.t_end, 100001)
    assert disturbance_slope(cfg) == pytest.approx(np.max(np.abs(4 * np.cos(2 * t))), rel=1e-6)  # 4 cos 2t
    cfg2 = load_simulation(FIG3, ["simulation.disturbance=3*sin(0.5*t)"])
    assert disturbance_slope(cfg2) == pytest.approx(1.5, rel=1e-6)


def test_fig3_config_keeps_the_papers_gains_reports_them_failing_and_the_corrected_run_converges() -> None:
    c = gain_condition(load_simulation(FIG3, []))
    assert c is not None
    assert (c["k1"], c["k2"]) == (5.0, 3.0)  # the paper's gains, kept
    assert c["k2_above_M"] is False and c["levant"] is False
    assert c["corrected"]["k2"] == pytest.approx(4.4)
    # the residual after t_f: millimetres with the paper's gains, micrometres once k2 > M
    assert c["run"]["max_abs_s_after_tf"] > 5e-3 and c["run"]["final_error"] > 1e-3
    assert c["corrected"]["max_abs_s_after_tf"] < 1e-5 and c["corrected"]["final_error"] < 1e-5


def test_gains_that_meet_the_condition_get_no_corrected_run() -> None:
    c = gain_condition(load_simulation(FIG3, ["controller.k1=20", "controller.k2=8"]))
    assert c is not None and c["levant"] is True and "corrected" not in c
