"""`tbg-hil gains` over every shipped config (issue 24): it prints its figures or refuses with one line,
never a traceback; and a config that leaves k_t, k_e, R to its servo model's row is bounded with that
row's constants (the ones the run's driver uses), not with the MX-28's nor a KeyError."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
SHIPPED = sorted(CONFIGS.glob("*.toml"))


def gains(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "hil", "gains", *args],
        cwd=CONFIGS.parent,
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.mark.parametrize("config", SHIPPED, ids=[p.name for p in SHIPPED])
def test_gains_prints_its_figures_or_refuses_with_one_line(config: Path) -> None:
    res = gains(str(config.relative_to(CONFIGS.parent)))
    assert "Traceback" not in res.stderr, res.stderr[-3000:]
    if res.returncode == 0:
        assert res.stderr.strip() == "", res.stderr
        text = res.stdout
        assert "M = max |rho'| = " in text and "config k1 = " in text, text
    else:
        lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
        assert res.returncode == 2, (res.returncode, res.stderr[-3000:])
        assert len(lines) == 1 and config.name in lines[0], res.stderr


@pytest.mark.parametrize(("name", "servo"), [("mx64.toml", "MX-64(2.0)"), ("xm430.toml", "XM430-W350")])
def test_gains_bounds_with_the_servo_models_own_motor_constants(name: str, servo: str) -> None:
    from drivers.models import model_by_name
    from hil.config.app import load_config
    from hil.controllers.disturbance_bound import MotorNominal, Uncertainty, slope_bound

    res = gains(f"configs/{name}", "--json")
    assert res.returncode == 0, res.stderr[-3000:]
    out = json.loads(res.stdout)
    cfg = load_config(CONFIGS / name)
    assert "k_t" not in cfg.motor  # the premise: the row supplies it
    row = model_by_name(servo).motor_model()
    motor = MotorNominal(
        row.k_t, row.k_e, row.R, cfg.motor["friction_coulomb"], cfg.motor["friction_viscous"]
    )
    tbg = cfg.tbg.build(2, cfg.experiment.tau_s, 0.0, cfg.source)
    want = max(
        slope_bound(cfg.model, motor, Uncertainty(), tbg, np.array([e, 0.0]), cfg.experiment.theta_d).M
        for e in (-math.pi, math.pi)
    )
    assert out["M"] == pytest.approx(want, rel=1e-9)
    # ratio 2: k2 = 2 M_d, k1^2 = 4 M_d (3 M_d) / M_d = 12 M_d, with M_d = 1.2 M
    assert out["k2"] == pytest.approx(2 * 1.2 * want, rel=1e-9)
    assert out["k1"] == pytest.approx(math.sqrt(12 * 1.2 * want), rel=1e-9)
