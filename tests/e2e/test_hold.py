"""The hold of the shipped pendulum config on the emulated servo with the datasheet backlash: it completes,
the Goal PWM stays within +-2 counts over the last second, and the per-cycle torque steps stay within 3x
those of Theorem 3.2's linear law on the same plant (each figure computed here from the recorded rows)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hil.clock import VirtualClock
from hil.config.app import load_config
from hil.telemetry.schema import COLUMN_INDEX as C
from hil.telemetry.schema import Phase
from hil.wiring.experiment import RunOptions, build_experiment

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "pendulum.toml"
BACKLASH = "emulator.plant.friction.backlash=0.00576"  # the datasheet's 0.33 deg


def _run(*overrides: str) -> tuple[dict[str, Any], np.ndarray]:
    cfg = load_config(CONFIG, [BACKLASH, "experiment.realtime=false", *overrides])
    res = build_experiment(cfg, RunOptions(virtual_time=True), clock=VirtualClock()).execute()
    rows = res.rows
    hold = rows[rows[:, C["state"]] == Phase.HOLD]
    return res.summary, hold[hold[:, C["t"]] > hold[-1, C["t"]] - 1.0]


def _p99_step(w: np.ndarray) -> float:
    return float(np.percentile(np.abs(np.diff(w[:, C["tau"]])), 99))


@pytest.fixture(scope="module")
def linear() -> tuple[dict[str, Any], np.ndarray]:
    return _run("controller.law=linear")


def test_shipped_hold_with_backlash_is_still_and_reported(linear: tuple[dict[str, Any], np.ndarray]) -> None:
    s, w = _run()
    assert s["exit_reason"] == "completed", s["detail"]
    assert s["settled_within_tau_s"] is True
    pwm = w[:, C["goal_pwm"]]
    assert np.abs(pwm).max() <= 2, f"Goal PWM {pwm.min():.0f}..{pwm.max():.0f} counts in the last 1 s"
    assert _p99_step(w) <= 3 * max(_p99_step(linear[1]), 0.46e-3)  # linear: 0.46 mN m, one quantum
    h = s["hold"]  # the summary's figures are the rows' own
    assert h["pwm_pp"] == np.ptp(pwm)
    assert h["tau_pp"] == pytest.approx(np.ptp(w[:, C["tau"]]), abs=1e-12)
    assert h["tau_step_p99"] == pytest.approx(_p99_step(w), abs=1e-12)
    assert h["window_s"] == pytest.approx(1.0, abs=2e-3)


def test_the_papers_law_without_the_hold_hunts_on_the_same_plant() -> None:
    # hold_band = 0 and schedule_floor = 1 are the paper's (12) throughout: it must fail these checks
    s, w = _run("controller.hold_band=0", "controller.schedule_floor=1")
    assert np.ptp(w[:, C["goal_pwm"]]) > 4 or s["exit_reason"] != "completed"
