"""A bus of mixed servo models plans each joint with its own model (issue 22, item 5).

Two pendulums on one bus: joint "a" an XM430-W350 in current mode, joint "b" an XL430-W250 (no current
sensing: PWM + motor model). Each joint's feasibility, its smallest feasible tau_s, its torque clamp and
its driver motor must be its own model's, written out here from the e-manual rows (drivers/models/*.toml):

- XM430-W350 at 12 V: stall 4.1 N m / 2.3 A, no load 46 rpm; Current Limit 1193 x 2.69 mA. Current mode:
  i = tau / k_t, the command max(|i| / Current Limit, |R i + k_e omega| / V); capability
  k_t min(I_lim, V / R).
- XL430-W250 at 12 V: stall 1.5 N m / 1.4 A, no load 61 rpm. PWM: d = (R tau / k_t + k_e omega) / V;
  capability k_t V / R.
with k_t = stall torque / stall current, R = V / stall current, k_e = V / no-load speed.

Bites: the old wiring took joint 1's model row for every joint (hil/wiring/servo_models.py `capability`
and `run_servo`: `cfg.joint_list()[0]`), so joint b was planned and clamped as an XM430 in current mode
(capability 4.1 N m instead of 1.5), and the driver motor of a joint of another model kept [motor]'s
friction in mode "reference" (counted twice with the loop's feed-forward).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from drivers.state import JointStates
from hil.config.app import AppConfig, loads_config, with_overrides
from hil.wiring.experiment import build_controller, capabilities, driver_motor_models

from .conftest import ROOT, virtual_experiment

RPM = 2.0 * math.pi / 60.0
V = 12.0
MARGIN = 0.8  # configs/xm430.toml [limits] feasibility_margin


def _consts(stall_nm: float, stall_a: float, rpm: float, volts: float) -> tuple[float, float, float]:
    """(k_t, R, k_e) from a datasheet stall point."""
    return stall_nm / stall_a, volts / stall_a, volts / (rpm * RPM)


XM430 = _consts(4.1, 2.3, 46.0, 12.0)
XM430_I_LIM = 1193 * 2.69e-3
XL430 = _consts(1.5, 1.4, 61.0, 12.0)
# the pendulums: [model] of configs/xm430.toml for a, the same bob with the XL430's rotor (8.7e-8 x 258.5^2)
PEND = {"a": (0.11, 0.20, 0.11, 1.087e-2), "b": (0.11, 0.20, 0.11, 5.81e-3)}

JOINTS = """
[[joint]]
name = "a"
id = 1
servo = "XM430-W350"

[[joint]]
name = "b"
id = 2
servo = "XL430-W250"

[joint.model]
mass = 0.11
length = 0.20
damping = 0.11
rotor_inertia = 5.81e-3

"""


def _mixed(tau_s: float = 3.0, friction: str = "off") -> AppConfig:
    text = (ROOT / "configs" / "xm430.toml").read_text()
    for old, new in (
        ('actuation = "current"', 'actuation = "auto"'),  # each joint's own: current on a, PWM on b
        ('model = "XM430-W350"\nbaud', "baud"),  # the emulator serves each joint's model
        ("tau_s = 3.0 ", f"tau_s = {tau_s} "),
        ('friction_compensation = "reference"', f'friction_compensation = "{friction}"'),
        ("[controller]", JOINTS + "[controller]"),
    ):
        assert old in text, old
        text = text.replace(old, new, 1)
    return loads_config(text, "xm430.toml + an XL430 joint")


def _demand(cfg: AppConfig, joint: str, tau_s: float, e1: float) -> tuple[np.ndarray, np.ndarray]:
    """(tau, dq) along the TBG reference from e_i = [e1, 0] to theta_d = pi: computed torque (27),
    J v + k l^2 dq + m g l sin q, J = m l^2 + rotor, written out from the pendulum's numbers."""
    mass, length, k, rotor = PEND[joint]
    tbg = cfg.tbg.build(2, tau_s, 0.0, cfg.source)
    t = np.linspace(tbg.t_i, tbg.t_f, 801)
    e_ref, v = tbg.reference(t, np.array([e1, 0.0]))
    q, dq = math.pi + e_ref[:, 0], e_ref[:, 1]
    tau = (mass * length**2 + rotor) * v + k * length**2 * dq + mass * 9.80665 * length * np.sin(q)
    return tau, dq


def _peak(cfg: AppConfig, joint: str, tau_s: float, e1: float) -> float:
    tau, dq = _demand(cfg, joint, tau_s, e1)
    if joint == "a":  # XM430, current mode
        k_t, R, k_e = XM430
        i = tau / k_t
        u = np.maximum(np.abs(i) / XM430_I_LIM, np.abs(R * i + k_e * dq) / V)
    else:  # XL430, PWM
        k_t, R, k_e = XL430
        u = np.abs((R * tau / k_t + k_e * dq) / V)
    return float(np.max(u))


def _capability(joint: str) -> float:
    if joint == "a":
        k_t, R, _ = XM430
        return k_t * min(XM430_I_LIM, V / R)  # 4.1 N m: the supply bound binds below Current Limit
    k_t, R, _ = XL430
    return k_t * V / R  # 1.5 N m, the XL430's stall torque


@pytest.mark.parametrize("tau_s", [1.15, 3.0])
def test_each_joint_is_planned_with_its_own_model(tau_s: float) -> None:
    cfg = _mixed(tau_s)
    controller, _ = build_controller(cfg, capabilities(cfg, driver_motor_models(cfg)))
    theta0, z = 0.3, np.zeros(2)
    plan = controller.on_activate(
        JointStates(0.0, theta0 + z, z, z, z, V + z, 30 + z, np.zeros(2, dtype=int))
    )
    checks = {c["joint"]: c for c in plan.checks}
    assert sorted(checks) == ["a", "b"]
    e1 = theta0 - math.pi
    for name, c in checks.items():
        peak = _peak(cfg, name, tau_s, e1)
        assert c["peak_duty"] == pytest.approx(peak, rel=1e-9), name
        assert c["capability"] == pytest.approx(_capability(name), rel=1e-12), name
        assert c["feasible"] == (peak <= MARGIN), name
        # the smallest feasible tau_s on the 0.01 s grid, by the independent demand
        ts = c["min_tau_s"]
        assert _peak(cfg, name, ts, e1) <= MARGIN < _peak(cfg, name, round(ts - 0.01, 2), e1), name
    if tau_s == 1.15:  # the heavier XM430 pendulum is infeasible there, the XL430 one is not
        assert (checks["a"]["feasible"], checks["b"]["feasible"]) == (False, True)
        assert [p.split(":")[0] for p in plan.problems] == ["joint a"]


def test_each_joint_drives_its_own_motor_without_double_friction() -> None:
    """Mode "reference": the loop pushes [motor]'s friction, so every joint's driver motor has none; and
    each has its own model's constants."""
    cfg = _mixed(friction="reference")
    a, b = driver_motor_models(cfg)
    assert (a.k_t, a.R, a.k_e) == pytest.approx(XM430, rel=1e-12)
    assert (b.k_t, b.R, b.k_e) == pytest.approx(XL430, rel=1e-12)
    assert (a.friction_coulomb, a.friction_viscous, b.friction_coulomb, b.friction_viscous) == (0, 0, 0, 0)


def test_a_mixed_bus_completes_with_each_joint_clamped_at_its_own_capability() -> None:
    cfg = with_overrides(_mixed(friction="reference"), experiment={"hold_s": 1.0, "realtime": False})
    exp = virtual_experiment(cfg)
    res = exp.execute()
    assert res.summary["exit_reason"] == "completed", res.detail
    assert res.summary["settled_within_tau_s"] is True
    modes = [sv.true_state().operating_mode for sv in exp.emulator.servos]
    assert modes == [0, 16]  # current mode on the XM430, PWM on the XL430
    assert res.summary["torque_clamp"] == pytest.approx([_capability("a"), _capability("b")], rel=1e-9)
    checks = {c["joint"]: c for c in res.summary["feasibility"]}
    assert checks["b"]["capability"] == pytest.approx(1.5, rel=1e-9)


def test_the_arm_checks_each_joint_through_its_own_model() -> None:
    """configs/arm2_xm430.toml with the elbow an XL430-W250 (PWM): the coupled demand (computed torque (27)
    on the URDF, hil.controllers.arm.coupled_demand, itself checked in tests/hil/test_arm_feasibility.py)
    through each joint's own relation above; the capabilities 4.1 and 1.5 N m."""
    from hil.controllers.arm import arm_model, coupled_demand

    text = (ROOT / "configs" / "arm2_xm430.toml").read_text()
    for old, new in (
        ('actuation = "current"', 'actuation = "auto"'),
        ('name = "elbow"\nid = 2\n', 'name = "elbow"\nid = 2\nservo = "XL430-W250"\n'),
        ('friction_compensation = "reference"', 'friction_compensation = "off"'),
    ):
        assert old in text, old
        text = text.replace(old, new, 1)
    cfg = loads_config(text, "arm2_xm430.toml, elbow XL430")
    controller, tbgs = build_controller(cfg, capabilities(cfg, driver_motor_models(cfg)))
    z = np.zeros(2)
    plan = controller.on_activate(JointStates(0.0, z, z, z, z, V + z, 30 + z, np.zeros(2, dtype=int)))
    shoulder, elbow = plan.checks
    q_d = np.array([j.theta_d for j in cfg.joint_list()])
    model, _, _ = arm_model(cfg)
    tau, dq, _ = coupled_demand(model, tbgs(cfg.experiment.tau_s), np.stack([-q_d, z], axis=1), q_d)
    k_t, R, k_e = XM430
    i = tau[:, 0] / k_t
    u_sh = np.maximum(np.abs(i) / XM430_I_LIM, np.abs(R * i + k_e * dq[:, 0]) / V)
    k_t, R, k_e = XL430
    u_el = np.abs((R * tau[:, 1] / k_t + k_e * dq[:, 1]) / V)
    assert shoulder["peak_duty"] == pytest.approx(float(u_sh.max()), rel=1e-9)
    assert elbow["peak_duty"] == pytest.approx(float(u_el.max()), rel=1e-9)
    assert (shoulder["capability"], elbow["capability"]) == pytest.approx((4.1, 1.5), rel=1e-9)
    for c, u in ((shoulder, u_sh), (elbow, u_el)):
        assert c["feasible"] == (float(u.max()) <= MARGIN)


def _mixed_arm_text() -> str:
    text = (ROOT / "configs" / "arm2_xm430.toml").read_text()
    for old, new in (
        ('actuation = "current"', 'actuation = "auto"'),
        ('name = "elbow"\nid = 2\n', 'name = "elbow"\nid = 2\nservo = "XL430-W250"\n'),
        ('model = "XM430-W350"\nids', "ids"),  # the emulator serves each joint's model
        ("realtime = true", "realtime = false"),
    ):
        assert old in text, old
        text = text.replace(old, new, 1)
    return text


def test_the_two_link_closed_form_refuses_servos_of_different_models() -> None:
    """sim_backend.coupled drives both links with one motor: a mixed bus there would emulate the XL430
    elbow with the XM430's motor, so the config is refused, naming the key and the way out."""
    from hil.errors import ConfigError

    cfg = loads_config(_mixed_arm_text(), "arm2_xm430.toml, elbow XL430")
    with pytest.raises(ConfigError, match=r"emulator\.models.*\[emulator\.chain\]"):
        virtual_experiment(cfg)


def _mixed_chain_cfg(play: str) -> AppConfig:
    text = _mixed_arm_text()
    start = text.index("[emulator.arm]")
    end = text.index("[emulator.plant.friction]")
    text = text[:start] + f'[emulator.chain]\nurdf = "arm2"\n{play}\n' + text[end:]
    return with_overrides(
        loads_config(text, "arm2_xm430.toml, elbow XL430, chain"), experiment={"hold_s": 1.0}
    )


# The XM430 shoulder runs in current mode: with its datasheet play (the chain's default) the current loop,
# whose back-EMF follows the gear side, leaves the gear-load contact undamped and super-twisting keeps a
# limit cycle going, as on the single XM430 (issue 22, docs/gains.md: configs/xm430.toml pins it too).
RIGID = "backlash = [0.0, 0.0]  # current mode with play: issue 22"


def test_a_mixed_arm_on_the_chain_emulator_completes() -> None:
    """The same arm on [emulator.chain] (each joint its own true motor): it completes within tau_s, each
    servo in its own mode, each joint clamped at its own capability under the URDF's effort limit (2.5 N m,
    hil/data/arm2.urdf: the MX-28's stall torque)."""
    exp = virtual_experiment(_mixed_chain_cfg(RIGID))
    res = exp.execute()
    assert res.summary["exit_reason"] == "completed", res.detail
    assert res.summary["settled_within_tau_s"] is True
    assert [sv.true_state().operating_mode for sv in exp.emulator.servos] == [0, 16]
    effort = 2.5
    clamp = [min(_capability("a"), effort), min(_capability("b"), effort)]  # 2.5 and 1.5 N m
    assert res.summary["torque_clamp"] == pytest.approx(clamp, rel=1e-9)


@pytest.mark.xfail(
    strict=True,
    reason="issue 22: current mode with the XM430's datasheet play limit-cycles under super-twisting "
    "(the shoulder settled at 2.386 s for tau_s 2 s); an XPASS means a current-mode law or a measured "
    "contact damping has fixed it: drop RIGID",
)
def test_a_mixed_arm_with_the_shoulder_s_datasheet_play_completes() -> None:
    res = virtual_experiment(_mixed_chain_cfg("")).execute()
    assert res.summary["exit_reason"] == "completed", res.detail
