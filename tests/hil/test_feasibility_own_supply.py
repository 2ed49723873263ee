"""Feasibility uses each joint's own supply (issue 28): two joints with the same plan, one at 12 V and one
at a sagged supply, through the wiring's real checks (hil.wiring.experiment.build_controller for the
pendulum joints, hil.controllers.arm.check_coupled for the arm).

The independent relation, from the motor equation d = (tau R / k_t + k_e omega) / V: for the same torque and
speed along the same reference, the duty scales as 1 / V and the stall capability k_t V / R as V. So two
identical joints planned identically have peak_duty_1 V_1 = peak_duty_2 V_2 and capability_1 / V_1 =
capability_2 / V_2, and each is feasible exactly when its own duty is within the margin.

Bites (checked by hand, issue 28): with every joint checked at the first joint's voltage
(hil/controllers/pendulum.py on_activate `float(states.voltage[0])`, and separately check_coupled's duty at
`voltage[0]` for every joint), the matching test fails (the 8 V joint checked at 12 V and passed; the
arm's elbow duty 12/8 too low); reverted.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from drivers.motor_model import MotorModel
from drivers.state import JointStates
from hil.config.app import loads_config
from hil.controllers.arm import check_coupled
from hil.laws.tbg import tbg_poly
from hil.models.rigid_body import RigidBodyModel
from hil.models.robots import ARM2_URDF
from hil.wiring.experiment import build_controller

ROOT = Path(__file__).resolve().parents[2]
TWO_JOINTS = """
[[joint]]
name = "left"
id = 1

[[joint]]
name = "right"
id = 2
"""


def _states(theta: np.ndarray, voltage: np.ndarray) -> JointStates:
    z = np.zeros(2)
    return JointStates(0.0, theta, z, z, z, voltage, 30 + z, np.zeros(2, dtype=int))


def test_each_pendulum_joint_is_checked_at_its_own_supply() -> None:
    # tau_s = 1.8 s: 56 % of the duty at 12 V, 85 % at 8 V
    text = (ROOT / "configs" / "pendulum.toml").read_text().replace(
        "tau_s = 3.0 ", "tau_s = 1.8 "
    ) + TWO_JOINTS
    assert "tau_s = 1.8 " in text
    cfg = loads_config(text, "pendulum.toml + two joints")
    controller, _ = build_controller(cfg, [MotorModel()] * 2)
    volts = np.array([12.0, 8.0])
    plan = controller.on_activate(_states(np.zeros(2), volts))  # both hanging, the same move to theta_d
    left = [c for c in plan.checks if c["joint"] == "left"]
    right = [c for c in plan.checks if c["joint"] == "right"]
    assert left and len(left) == len(right)
    margin = cfg.limits.feasibility_margin
    verdicts = set()
    for a, b in zip(left, right, strict=True):
        assert (a["voltage"], b["voltage"]) == (12.0, 8.0)
        assert math.isclose(a["peak_duty"] * 12.0, b["peak_duty"] * 8.0, rel_tol=1e-9)
        assert math.isclose(a["peak_torque"], b["peak_torque"], rel_tol=1e-12)
        assert math.isclose(a["capability"] / 12.0, b["capability"] / 8.0, rel_tol=1e-12)
        for c in (a, b):
            assert c["feasible"] == (c["peak_duty"] <= margin)
            verdicts.add(c["feasible"])
    # the plan's problems name exactly the joints whose own duty is over the margin
    over = {c["joint"] for c in plan.checks if c["peak_duty"] > margin}
    assert verdicts == {True, False} and over == {"right"}  # the sagged joint alone is infeasible
    assert {p.split(":")[0].removeprefix("joint ") for p in plan.problems} == over


def test_each_arm_joint_is_checked_at_its_own_supply() -> None:
    model = RigidBodyModel(ARM2_URDF, gravity=9.80665)
    model.model.armature = np.full(2, 3.24e-3)
    motor = MotorModel()
    q_d, e_i = np.array([1.0, 0.8]), np.array([[-1.0, 0.0], [-0.8, 0.0]])

    def check(volts: list[float]):  # type: ignore[no-untyped-def]
        return check_coupled(
            model, lambda ts: tbg_poly(2, ts), 0.8, e_i, q_d, [motor] * 2, np.array(volts), 0.8
        )

    both12 = check([12.0, 12.0])
    sag = check([12.0, 8.0])
    assert math.isclose(sag[0].peak_duty, both12[0].peak_duty, rel_tol=1e-12)  # the shoulder keeps 12 V
    assert math.isclose(sag[1].peak_duty, both12[1].peak_duty * 12.0 / 8.0, rel_tol=1e-9)
    assert (sag[0].voltage, sag[1].voltage) == (12.0, 8.0)
    assert math.isclose(sag[1].capability, both12[1].capability * 8.0 / 12.0, rel_tol=1e-12)
    for f in sag:
        assert f.feasible == (f.peak_duty <= 0.8)
