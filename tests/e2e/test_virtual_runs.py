"""The pendulum reaches upright in tau_s from several starts, through the real driver and emulator.

Virtual time in lock step with the emulated physics; encoder and velocity quantization on (the
emulator's control table); the true bob mass and damping 20 % off the controller's model; the robust
super-twisting law of Theorem 3.3 on the optimal TBG of Prop. 3.5.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hil.config.app import AppConfig, load_config, with_overrides
from hil.telemetry import COLUMN_INDEX, Phase

from .conftest import ROOT, virtual_experiment

C = COLUMN_INDEX


def mismatched(cfg: AppConfig, theta0: float, mass_factor: float, damping_factor: float) -> AppConfig:
    plant = dict(cfg.emulator.get("plant", {}))
    pend = dict(plant.get("pendulum", {}))
    pend["mass"] = cfg.model.mass * mass_factor
    pend["damping"] = cfg.model.damping * damping_factor
    plant["pendulum"] = pend
    return with_overrides(cfg, emulator={"theta0": theta0, "plant": plant})


@pytest.mark.parametrize(
    ("theta0", "swing_s", "mass_factor", "damping_factor"),
    [
        (0.0, 0.0, 1.2, 1.2),  # hanging at rest
        (1.2, 0.0, 0.8, 1.2),  # displaced, at rest
        (-0.9, 0.0, 1.2, 0.8),  # displaced the other way
        pytest.param(0.6, 0.15, 1.2, 1.2, id="moving"),  # released 0.15 s before the first read
    ],
)
def test_upright_within_tau_s_from_any_start_despite_model_error(
    base_cfg: AppConfig, theta0: float, swing_s: float, mass_factor: float, damping_factor: float
) -> None:
    cfg = mismatched(base_cfg, theta0, mass_factor, damping_factor)
    exp = virtual_experiment(cfg)
    exp.clock.advance(swing_s)  # type: ignore[attr-defined]  # the pendulum swings freely meanwhile
    res = exp.execute()
    assert res.summary["exit_reason"] == "completed", res.detail
    rows = res.rows
    seg = res.summary["segments"][0]
    if swing_s:
        assert abs(seg["e_i"][1]) > 0.5  # it really was moving when the law armed
    t_i, tau_s = seg["t_i"], seg["tau_s"]
    after = rows[rows[:, C["t"]] >= t_i + tau_s]
    assert after.shape[0] >= 0.99 * cfg.experiment.hold_s * cfg.experiment.rate_hz
    assert np.max(np.abs(after[:, C["theta"]] - math.pi)) < 0.01
    assert np.max(np.abs(after[:, C["dtheta"]])) < 0.05
    assert res.summary["settled_within_tau_s"] is True
    # the emulator's truth agrees with what the driver reported
    true = exp.emulator.servo(1).true_state()
    assert abs(math.remainder(true.theta - cfg.model.mount_angle - math.pi, 2 * math.pi)) < 0.01


# Motor corners (k_t, k_e, R at +-12 %, friction at +-15 % from [motor]) where the former gains
# k1 = 5, k2 = 10 ended `limit` (tracking error) on the default run and from a moving start: k_e above the
# model with k_t / R at or below it, and the reverse. Theorem 3.3 needs k2 above the slope of the mismatch.
CORNERS = {
    "k_e_high_k_t_low": {"k_t": 0.88, "k_e": 1.12, "resistance": 1.12, "friction": 1.15},
    "k_e_low_k_t_high": {"k_t": 1.12, "k_e": 0.88, "resistance": 0.88, "friction": 0.85},
}


@pytest.mark.parametrize("corner", list(CORNERS))
@pytest.mark.parametrize(("theta0", "swing_s"), [(0.0, 0.0), (0.6, 0.15)], ids=["rest", "moving"])
def test_the_shipped_gains_settle_within_tau_s_at_the_motor_corners(
    corner: str, theta0: float, swing_s: float
) -> None:
    f = CORNERS[corner]
    cfg = load_config(ROOT / "configs" / "pendulum.toml")
    m = cfg.motor
    plant = {
        "motor": {
            "k_t": m["k_t"] * f["k_t"],
            "k_e": m["k_e"] * f["k_e"],
            "resistance": m["R"] * f["resistance"],
        },
        "friction": {
            "coulomb": m["friction_coulomb"] * f["friction"],
            "viscous": m["friction_viscous"] * f["friction"],
        },
    }
    cfg = with_overrides(
        cfg, emulator={"plant": plant, "theta0": theta0}, experiment={"hold_s": 1.0, "realtime": False}
    )
    exp = virtual_experiment(cfg)
    exp.clock.advance(swing_s)  # type: ignore[attr-defined]
    res = exp.execute()
    assert res.summary["exit_reason"] == "completed", res.detail
    assert res.summary["settled_within_tau_s"] is True
    seg = res.summary["segments"][0]
    after = res.rows[res.rows[:, C["t"]] >= seg["t_i"] + seg["tau_s"]]
    assert np.max(np.abs(after[:, C["theta"]] - math.pi)) < 0.01


def test_the_move_follows_the_tbg_reference_and_phases_are_in_order(base_cfg: AppConfig) -> None:
    res = virtual_experiment(base_cfg).execute()
    rows = res.rows
    phases = rows[:, C["state"]].astype(int)
    order = [int(p) for p in dict.fromkeys(phases.tolist())]
    assert order == [Phase.FIRST_READ, Phase.MOVE, Phase.HOLD]
    move = rows[phases == Phase.MOVE]
    # the tracking error e - H(t) e_i stays small: the TBG, not a fixed-gain transient, shapes the move
    assert np.max(np.abs(move[:, C["theta"]] - move[:, C["theta_ref"]])) < 0.05
    # no command before a valid state: the first row is the read, with no torque
    assert phases[0] == Phase.FIRST_READ and np.isnan(rows[0, C["tau"]])
