"""Feasibility of configs/xl330.toml (XL330-M288, current mode) at its 5 V supply and sagged to 3.5 V,
through the wiring's real check, against the demand written out here.

XL330-M288 e-manual row: stall 0.52 N m / 1.47 A, no load 103 rpm at 5 V; Current Limit 1750 x 1 mA;
k_t = 0.52 / 1.47, R = 5 / 1.47, k_e = 5 / (103 rpm). Along the TBG reference (Lemma 3.1) the computed
torque (27) is tau = J v + k l^2 dq + m g l sin q (J = m l^2 + rotor), i = tau / k_t, and the current-mode
command max(|i| / Current Limit, |R i + k_e dq| / V) must stay within the margin.

Bites: drivers/motor_model.py's supply floor (min_voltage, 3.7 V on the XL330) checked the 3.5 V joint at
3.7 V: a smaller demand and a 6 % larger capability than the servo has.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from drivers.state import JointStates
from hil.config.app import AppConfig, load_config, with_overrides
from hil.wiring.experiment import build_controller, capabilities, driver_motor_models

ROOT = Path(__file__).resolve().parents[2]
K_T, R, K_E = 0.52 / 1.47, 5.0 / 1.47, 5.0 / (103.0 * 2 * math.pi / 60)
I_LIM = 1750 * 1e-3
MASS, LENGTH, DAMPING, ROTOR = 0.11, 0.20, 0.11, 1.8e-3  # configs/xl330.toml [model]
MARGIN = 0.8


def _peak(cfg: AppConfig, tau_s: float, e1: float, volts: float) -> float:
    tbg = cfg.tbg.build(2, tau_s, 0.0, cfg.source)
    t = np.linspace(tbg.t_i, tbg.t_f, 801)
    e_ref, v = tbg.reference(t, np.array([e1, 0.0]))
    q, dq = math.pi + e_ref[:, 0], e_ref[:, 1]
    tau = (MASS * LENGTH**2 + ROTOR) * v + DAMPING * LENGTH**2 * dq + MASS * 9.80665 * LENGTH * np.sin(q)
    i = tau / K_T
    return float(np.max(np.maximum(np.abs(i) / I_LIM, np.abs(R * i + K_E * dq) / volts)))


@pytest.mark.parametrize("volts", [5.0, 3.5])
def test_xl330_feasibility_at_its_supply_is_the_written_out_demand(volts: float) -> None:
    cfg = load_config(ROOT / "configs" / "xl330.toml")
    cfg = with_overrides(cfg, controller={"friction_compensation": "off"}, experiment={"tau_s": 0.9})
    controller, _ = build_controller(cfg, capabilities(cfg, driver_motor_models(cfg)))
    z = np.zeros(1)
    plan = controller.on_activate(JointStates(0.0, z, z, z, z, volts + z, 30 + z, np.zeros(1, dtype=int)))
    e1 = -math.pi  # hanging, the target upright (the start exactly pi away: the way round is - pi)
    [check] = [c for c in plan.checks if c["tau_s"] == 0.9]
    peak = _peak(cfg, 0.9, e1, volts)
    assert check["voltage"] == volts
    assert check["peak_duty"] == pytest.approx(peak, rel=1e-9)
    assert check["capability"] == pytest.approx(K_T * min(I_LIM, volts / R), rel=1e-12)
    assert check["feasible"] == (peak <= MARGIN)
    ts = check["min_tau_s"]
    assert _peak(cfg, ts, e1, volts) <= MARGIN < _peak(cfg, round(ts - 0.01, 2), e1, volts)
