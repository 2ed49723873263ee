"""configs/omx.toml end to end in virtual time: four servos on one bus driving one coupled 4-joint plant
(sim_backend.chain on hil/data/omx.urdf), through the real driver and dynamixel-sdk.

The claims are checked against the emulator's physical truth (bus.servo(i).true_state()), not the
driver's readings: every joint within 1e-2 rad of its reach pose from t_arm + tau_s to the end of the hold,
with the true links as the URDF and 20 % lighter or heavier (Theorem 3.3's robustness)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hil.config.app import load_config, with_overrides
from hil.runtime.outcome import ExitReason
from tests.e2e.conftest import ROOT, CycleHook, virtual_experiment

CONFIG = ROOT / "configs" / "omx.toml"
IDS = (11, 12, 13, 14)


@pytest.mark.parametrize("scale", [0.8, 1.2])
def test_every_joint_holds_its_reach_pose_from_tau_s_with_masses_20_percent_off(scale: float) -> None:
    cfg = load_config(CONFIG)
    cfg = with_overrides(
        cfg, experiment={"realtime": False, "hold_s": 1.0}, emulator={"chain": {"mass_scale": [scale] * 4}}
    )
    targets = np.array([j.theta_d for j in cfg.joint_list()])
    mount = np.array(cfg.arm["mount"])
    truth: list[tuple[float, np.ndarray]] = []

    class Truth(CycleHook):
        def append(self, row: np.ndarray) -> None:
            truth.append((bus.clock.now(), np.array([bus.servo(i).true_state().theta for i in IDS])))

    exp = virtual_experiment(cfg, hook=Truth(0, lambda e: None))
    bus = exp.emulator
    plant = bus.servos[0].physics.plant
    nominal = load_config(CONFIG)  # the controller's URDF masses, read by pinocchio there
    from hil.controllers.arm import arm_model

    model, _, _ = arm_model(nominal)
    for k in range(1, 5):
        assert plant.model.inertias[k].mass == pytest.approx(scale * model.model.inertias[k].mass)
    result = exp.execute()
    assert result.reason is ExitReason.COMPLETED, result.detail
    t_arm, tau_s = result.summary["t_arm"], cfg.experiment.tau_s
    t = np.array([a for a, _ in truth])
    q = np.array([b for _, b in truth]) - mount
    after = t >= t_arm + tau_s
    assert after.sum() >= 900  # the whole 1 s hold is checked
    err = np.abs(q[after] - targets)
    assert err.max() < 1e-2, err.max(axis=0)
    assert np.all(np.abs(q[0] - targets) > 0.4)  # every joint had a real move to make
    assert all(j["settled_within_tau_s"] for j in result.summary["joints"])


def test_cli_run_of_omx_json_completed_settled_within_tau_s(capsys) -> None:
    from hil.cli import main

    argv = ["run", str(CONFIG), "--virtual-time", "--json", "--rerun", "off", "experiment.hold_s=0.5"]
    assert main([*argv, "experiment.realtime=false"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["exit_reason"] == "completed" and out["settled_within_tau_s"] is True
    assert [j["name"] for j in out["joints"]] == ["joint1", "joint2", "joint3", "joint4"]
    for j in out["joints"]:
        assert j["settled_within_tau_s"] and j["settling_time"] <= out["tau_s"]
        assert j["final_error"]["angle"] < 1e-2
