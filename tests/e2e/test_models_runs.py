"""The shipped per-model configs run in current mode through the real driver and the emulated model:
configs/xm430.toml, mx64.toml, xl330.toml (5 V) and arm2_xm430.toml each complete within tau_s; the
servos really are in Operating Mode 0 with the model's Goal Current; a wrong `servo` key is refused at
connect with the model found, and nothing moved."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from hil.config.app import load_config, with_overrides
from hil.telemetry import COLUMN_INDEX

from .conftest import ROOT, virtual_experiment

CONFIGS = {
    # config: (model number, supply [V]) from the e-manual pages (tests/drivers/test_models.py)
    "xm430.toml": (1020, 12.0),
    "mx64.toml": (311, 12.0),
    "xl330.toml": (1200, 5.0),
    "arm2_xm430.toml": (1020, 12.0),
}


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_config_completes_within_tau_s_in_current_mode(name: str) -> None:
    number, volts = CONFIGS[name]
    cfg = load_config(ROOT / "configs" / name)
    exp = virtual_experiment(cfg)
    res = exp.execute()
    assert res.summary["exit_reason"] == "completed", res.detail
    assert res.summary["settled_within_tau_s"] is True
    for sv in exp.emulator.servos:
        t = sv.true_state()
        assert sv.register("Model Number") == number and t.operating_mode == 0
        assert t.voltage == pytest.approx(volts, abs=0.3)
    if len(exp.emulator.servos) == 1:  # no PWM duty in current mode: the column stays NaN
        assert np.all(np.isnan(res.rows[:, COLUMN_INDEX["duty"]]))


def test_goal_current_is_the_commanded_torque_over_k_t() -> None:
    """Mid-run, the Goal Current register holds round((tau + tau_f) / k_t / unit) of the torque the loop
    recorded, k_t being the XM430's stall torque over stall current (4.1 N m / 2.3 A, e-manual). The shipped
    config as it is: friction "reference" puts the friction feed-forward in the recorded tau and keeps the
    driver's own compensation off, so Goal Current is tau / k_t alone (friction "off" no longer completes
    within tau_s since the config runs with the XM430's datasheet play: settled 3.049 s, issue 22)."""
    from .conftest import CycleHook

    seen: dict[str, float] = {}

    def grab(exp) -> None:
        seen["goal"] = exp.emulator.servo(1).register("Goal Current")

    cfg = load_config(ROOT / "configs" / "xm430.toml")
    assert cfg.controller.friction_compensation == "reference"
    hook = CycleHook(1500, grab)
    res = virtual_experiment(cfg, hook=hook).execute()
    assert res.summary["exit_reason"] == "completed", res.detail
    tau = res.rows[1499, COLUMN_INDEX["tau"]]
    assert seen["goal"] == round(tau / (4.1 / 2.3) / 2.69e-3)
    assert abs(tau) > 0.05  # the check is not at zero torque


def test_a_wrong_servo_key_is_refused_at_connect_without_moving() -> None:
    cfg = load_config(ROOT / "configs" / "xm430.toml")
    cfg = with_overrides(cfg, experiment={"servo": "XL330-M288"})
    exp = virtual_experiment(cfg)
    res = exp.execute()
    assert res.summary["exit_reason"] != "completed"
    assert "XM430-W350" in res.detail and "XL330-M288" in res.detail
    t = exp.emulator.servo(1).true_state()
    assert not t.torque_enable and abs(t.omega) < 1e-9


def test_cli_json_run_of_the_xl330_config_at_5_v() -> None:
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "hil",
            "run",
            str(ROOT / "configs" / "xl330.toml"),
            "--virtual-time",
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
    )
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout)
    assert summary["exit_reason"] == "completed" and summary["settled_within_tau_s"] is True
    # the torque clamp is the XL330's at 5 V: k_t min(Current Limit, V / R) = 0.52 N m (its stall torque)
    assert summary["torque_clamp"] == pytest.approx(0.52, abs=0.01)
    assert math.isfinite(summary["settling_time"]) and summary["settling_time"] <= summary["tau_s"]
