"""The shipped current-mode configs with the servo's datasheet gear play (issue 22): configs/xm430.toml and
mx64.toml no longer pin `backlash = 0`, and each run completes within tau_s with a final error below
1e-2 rad, on the nominal plant, at the bob mass +-20 % and at the e2e TRUE_PLANT corner (motor constants
12 % off, friction 15 % up; conftest.py), through the real driver and the emulated model.

The play is the e-manual's backlash figure, written here: XM430-W350 0.25 deg, MX-64(2.0) 0.33 deg (the
MX-28's, as sim_backend/firmware_models.py has it). Before issue 22's current-mode law the XM430 ended
missed_target here (a ~27 Hz limit cycle of super-twisting in the play) and the MX-64 settled at 3.645 s.
"""

from __future__ import annotations

import math
from typing import Any

import pytest

from hil.config.app import load_config, with_overrides

from .conftest import ROOT, virtual_experiment

RPM = 2.0 * math.pi / 60.0
# config: (datasheet play [rad], stall torque [N m], stall current [A], no-load speed [rpm], supply [V],
#          [motor] friction_coulomb, friction_viscous of the config)
SERVOS = {
    "xm430.toml": (math.radians(0.25), 4.1, 2.3, 46.0, 12.0, 0.03, 0.005),
    "mx64.toml": (math.radians(0.33), 6.0, 4.1, 63.0, 12.0, 0.0904, 0.0117),
}


def _corner(name: str) -> dict[str, Any]:
    """TRUE_PLANT's corner for this servo: k_t +12 %, k_e +12 %, R -12 % of the stall-point constants
    (k_t = stall torque / stall current, R = V / stall current, k_e = V / no-load speed), friction +15 %."""
    _, tau, amps, rpm, volts, coulomb, viscous = SERVOS[name]
    return {
        "motor": {
            "k_t": 1.12 * tau / amps,
            "k_e": 1.12 * volts / (rpm * RPM),
            "resistance": 0.88 * volts / amps,
        },
        "friction": {"coulomb": 1.15 * coulomb, "viscous": 1.15 * viscous},
    }


PLANTS = {
    "nominal": lambda name: {},
    "bob -20 %": lambda name: {"pendulum": {"mass": 0.8 * 0.11}},
    "bob +20 %": lambda name: {"pendulum": {"mass": 1.2 * 0.11}},
    "TRUE_PLANT corner": _corner,
}


@pytest.mark.parametrize("plant", sorted(PLANTS))
@pytest.mark.parametrize("name", sorted(SERVOS))
def test_current_mode_config_completes_with_the_datasheet_play(name: str, plant: str) -> None:
    cfg = load_config(ROOT / "configs" / name)
    assert cfg.experiment.actuation == "current"
    over = PLANTS[plant](name)
    if over:
        cfg = with_overrides(cfg, emulator={"plant": over})
    exp = virtual_experiment(cfg)
    servo = exp.emulator.servos[0]
    assert servo.physics.params.friction.backlash == pytest.approx(SERVOS[name][0], rel=1e-12)
    res = exp.execute()
    s = res.summary
    assert servo.true_state().operating_mode == 0  # Goal Current, the whole run
    assert s["exit_reason"] == "completed", res.detail
    assert s["settled_within_tau_s"] is True
    assert s["settling_time"] <= cfg.experiment.tau_s
    assert abs(s["final_error"]["angle"]) < 1e-2


def test_the_arm_on_two_xm430s_with_their_play_completes() -> None:
    """configs/arm2_xm430.toml on [emulator.chain] (its coupled emulator has no play model): both joints
    with the XM430's datasheet 0.25 deg (the chain's default), both in current mode, complete within
    tau_s (super-twisting k1 5, k2 10 ended missed_target here, the shoulder settled at 2.567 s)."""
    from hil.config.app import loads_config
    from hil.config.emulator import emulator_config

    text = (ROOT / "configs" / "arm2_xm430.toml").read_text()
    start, end = text.index("[emulator.arm]"), text.index("[emulator.plant.friction]")
    text = text[:start] + '[emulator.chain]\nurdf = "arm2"\n' + text[end:]
    cfg = with_overrides(loads_config(text, "arm2_xm430.toml on the chain"), experiment={"hold_s": 1.0})
    exp = virtual_experiment(cfg)
    servos = exp.emulator.servos
    emulated = emulator_config(cfg.emulator, "arm2_xm430.toml on the chain")
    assert emulated.chain is not None and emulated.chain.backlash == (math.radians(0.25),) * 2
    assert servos[0].physics.plant.play_joints == [0, 1]  # both joints are two bodies: the play acts
    res = exp.execute()
    s = res.summary
    assert [sv.true_state().operating_mode for sv in servos] == [0, 0]
    assert s["exit_reason"] == "completed", res.detail
    assert s["settled_within_tau_s"] is True
    assert abs(s["final_error"]["angle"]) < 1e-2
