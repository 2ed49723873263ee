"""hil.controllers.arm beyond the delivered torque (tests/hil/test_arm_computed_torque.py): the controller
cycle by cycle with a probe law, its activation checks, the friction part of the coupled feasibility, and
the `[arm]` config's refusals.

Independent computations written here or in the imported test helpers: Spong's closed form of the arm with
the URDF's numbers and the armature (`spong_terms`), the probe law's v and reference
(tests/hil/test_pendulum_controller.py), q = theta - mount - turn, the reference q_ref = target + e_ref_1,
and the friction feed-forward c sign(dq_ref) + b dq_ref added to the demand."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from drivers.motor_model import MotorModel
from drivers.state import JointStates
from hil.config.app import load_config, loads_config, with_overrides
from hil.controllers.arm import ArmController, build_arm_controller, check_coupled, coupled_demand
from hil.controllers.feasibility import Feasibility
from hil.controllers.pendulum import LawChoice
from hil.controllers.schedule import Segment
from hil.errors import ConfigError
from hil.laws.tbg import tbg_poly
from hil.models.pendulum import FrictionCompensation
from hil.models.rigid_body import RigidBodyModel
from hil.models.robots import ARM2_URDF
from hil.telemetry.schema import Phase
from hil.wiring.experiment import TBGCache, segments_for
from tests.hil.test_arm_computed_torque import ARMATURE, spong_terms
from tests.hil.test_pendulum_controller import Probe, _choice, _v

ROOT = Path(__file__).resolve().parents[2]
MOUNT = np.array([0.2, -0.3])


def _model() -> RigidBodyModel:
    model = RigidBodyModel(ARM2_URDF, gravity=9.80665)
    model.model.armature = np.full(2, ARMATURE)
    return model


def _states(t: float, theta: object, dtheta: object, volts: object = (12.0, 12.0)) -> JointStates:
    z = np.zeros(2)
    return JointStates(
        t, np.asarray(theta, float), np.asarray(dtheta, float), z, z, np.asarray(volts, float), 30 + z,
        np.zeros(2, dtype=int),
    )  # fmt: skip


def _arm(segments: tuple[Segment, ...], **kw: object) -> ArmController:
    Probe.built = []
    law = kw.pop("law", _choice("probe_arm", 2.0))
    return ArmController(
        ("shoulder", "elbow"), _model(), segments, law, lambda ts: tbg_poly(2, ts), MOUNT, **kw
    )  # type: ignore[arg-type]


def test_each_cycle_is_b_v_plus_c_dq_plus_g_of_the_laws_output() -> None:
    seg = Segment((1.0, 0.7), tau_s=2.0, hold_s=0.5)
    ctl = _arm((seg,))
    theta0 = MOUNT + np.array([0.1, -0.05 - 2 * math.pi])  # the elbow one turn down: the turn removes it
    assert ctl.on_activate(_states(0.0, theta0, [0.0, 0.0])).checks == ()
    assert ctl.turn.tolist() == [0.0, -2 * math.pi]
    targets = np.array([1.0, 0.7])
    rng = np.random.default_rng(9)
    t_i = 0.25
    e_i = None
    for k in range(12):
        t = t_i + 0.2 * k
        theta, dtheta = theta0 + rng.uniform(-0.4, 0.4, 2), rng.uniform(-3.0, 3.0, 2)
        cmd = ctl.update(t, _states(t, theta, dtheta))
        q = theta - MOUNT - np.array([0.0, -2 * math.pi])
        e = np.column_stack([q - targets, dtheta])
        if k == 0:
            e_i = e.copy()
        v = np.array([_v(2.0, t, t_i, e[j]) for j in (0, 1)])
        b, cdq, g = spong_terms(q, dtheta)
        want = b @ v + cdq + g
        for j in (0, 1):
            assert cmd.tau[j] == pytest.approx(want[j], rel=1e-9, abs=1e-12), (k, j)
            e_ref = e_i[j] * (1.0 - (t - t_i) / 2.0)
            assert cmd.telemetry["theta_ref"][j] == pytest.approx(targets[j] + e_ref[0], rel=1e-12)
            assert cmd.telemetry["dtheta_ref"][j] == pytest.approx(e_ref[1], rel=1e-12)
            assert cmd.tracking is not None
            assert cmd.tracking[j] == pytest.approx(q[j] - targets[j] - e_ref[0], abs=1e-12)
        assert cmd.telemetry["v"].tolist() == pytest.approx(v.tolist(), rel=1e-12)
        assert cmd.telemetry["e1"].tolist() == pytest.approx((q - targets).tolist(), abs=1e-12)
        assert cmd.phase is (Phase.MOVE if t - t_i < 2.0 else Phase.HOLD)
    for j, law in enumerate(Probe.built):
        assert law.ctx.tbg.t_i == t_i and law.ctx.tbg.tau_s == 2.0
        assert law.e_i.tolist() == pytest.approx(e_i[j].tolist(), abs=1e-12)
    log = ctl.segment_log[0]
    assert (log["t_i"], log["targets"], log["law"]) == (t_i, [1.0, 0.7], "probe_arm")
    done = ctl.update(t_i + 2.5, _states(t_i + 2.5, theta0, [0.0, 0.0]))
    assert done.done and done.tau.tolist() == [0.0, 0.0]


def test_a_law_without_a_reference_tracks_the_target_and_friction_is_added_per_joint() -> None:
    fr = FrictionCompensation(coulomb=0.03, viscous=0.005, deadband=0.003)
    ctl = _arm(
        (Segment((1.0, 0.7), 2.0, 0.5),), law=_choice("probe_noref", 3.0, reference=False), friction=(fr, fr)
    )
    ctl.on_activate(_states(0.0, MOUNT, [0.0, 0.0]))
    q, dq = np.array([0.4, 0.2]), np.array([0.6, -0.4])
    cmd = ctl.update(0.0, _states(0.0, MOUNT + q, dq))
    e1 = q - np.array([1.0, 0.7])
    v = np.array([_v(3.0, 0.0, 0.0, np.array([e1[j], dq[j]])) for j in (0, 1)])
    b, cdq, g = spong_terms(q, dq)
    ff = np.array([fr.torque(0.0, e1[j], dq[j], v[j]) for j in (0, 1)])
    assert np.all(np.abs(ff) > 0.01)  # moving: the feed-forward opposes the losses
    np.testing.assert_allclose(cmd.tau, b @ v + cdq + g + ff, rtol=1e-9)
    assert cmd.telemetry["theta_ref"].tolist() == [1.0, 0.7]
    assert cmd.tracking is not None and cmd.tracking.tolist() == pytest.approx(e1.tolist())  # uses a TBG


def test_anti_windup_reaches_each_saturated_joints_law() -> None:
    ctl = _arm((Segment((1.0,), 2.0, 0.5),), law=_choice("probe_iw", 2.0, windup=True))
    ctl.on_activate(_states(0.0, MOUNT, [0.0, 0.0]))
    ctl.update(0.0, _states(0.0, MOUNT, [0.0, 0.0]))
    ctl.written(np.array([False, True]), np.array([0.5, -0.2]))
    assert [law.windup for law in Probe.built] == [0.0, -1.0]
    plain = _arm((Segment((1.0,), 2.0, 0.5),))
    plain.on_activate(_states(0.0, MOUNT, [0.0, 0.0]))
    plain.update(0.0, _states(0.0, MOUNT, [0.0, 0.0]))
    plain.written(np.array([True, True]), np.array([0.5, -0.2]))
    assert [law.windup for law in Probe.built] == [0.0, 0.0]


def test_activation_checks_each_segment_from_the_previous_target_and_names_the_joint() -> None:
    seen: list[tuple[list[list[float]], list[float], list[float]]] = []

    def check(seg: Segment, e_i: np.ndarray, q_d: np.ndarray, volts: np.ndarray) -> list[Feasibility]:
        seen.append((e_i.tolist(), q_d.tolist(), volts.tolist()))
        bad = seg.tau_s == 1.0
        return [
            Feasibility(seg.tau_s, 0.4, 0.5, 2.5, float(volts[0]), 0.8, True, None),
            Feasibility(seg.tau_s, 0.3, 0.95 if bad else 0.2, 1.9, float(volts[1]), 0.8, not bad, 1.37),
        ]

    segs = (Segment((0.5, 0.2), 2.0, 0.5), Segment((1.0, 0.7), 1.0, 0.5))
    ctl = _arm(segs, feasibility=check)
    plan = ctl.on_activate(_states(0.0, MOUNT + np.array([0.1, -0.1]), [0.3, -0.2], volts=(12.0, 9.0)))
    assert [(q_d, v) for _e, q_d, v in seen] == [([0.5, 0.2], [12.0, 9.0]), ([1.0, 0.7], [12.0, 9.0])]
    np.testing.assert_allclose(seen[0][0], [[0.1 - 0.5, 0.3], [-0.1 - 0.2, -0.2]], atol=1e-12)
    np.testing.assert_allclose(seen[1][0], [[0.5 - 1.0, 0.0], [0.2 - 0.7, 0.0]], atol=1e-12)  # from rest
    assert [c["joint"] for c in plan.checks] == ["shoulder", "elbow", "shoulder", "elbow"]
    assert plan.problems == (
        "joint elbow: the coupled move to 0.700 rad (from 0.200 rad) in tau_s = 1 s needs 95.0 % duty "
        "(peak 0.300 N m of 1.90 N m) but the limit is 80 % at 9.0 V; smallest feasible tau_s: 1.37 s",
    )


def test_the_friction_feed_forward_is_part_of_the_coupled_demand() -> None:
    model, motor = _model(), MotorModel()
    q_d, e_i = np.array([1.0, 0.8]), np.array([[-1.0, 0.0], [-0.8, 0.0]])
    fr = FrictionCompensation(coulomb=0.05, viscous=0.02)
    plain = check_coupled(
        model, lambda ts: tbg_poly(2, ts), 1.5, e_i, q_d, (motor, motor), np.full(2, 12.0), 0.8
    )
    with_fr = check_coupled(
        model, lambda ts: tbg_poly(2, ts), 1.5, e_i, q_d, (motor, motor), np.full(2, 12.0), 0.8, (fr, fr)
    )
    tau, dq, _ = coupled_demand(model, tbg_poly(2, 1.5), e_i, q_d)
    tau = tau + 0.05 * np.sign(dq) + 0.02 * dq
    duty = (tau * motor.R / motor.k_t + motor.k_e * dq) / 12.0
    for j in (0, 1):
        assert with_fr[j].peak_torque == pytest.approx(np.abs(tau[:, j]).max(), rel=1e-12)
        assert with_fr[j].peak_duty == pytest.approx(np.abs(duty[:, j]).max(), rel=1e-9)
        assert with_fr[j].peak_torque > plain[j].peak_torque
        assert with_fr[j].capability == pytest.approx(motor.k_t * 12.0 / motor.R, rel=1e-12)
        assert (with_fr[j].voltage, with_fr[j].margin, with_fr[j].tau_s) == (12.0, 0.8, 1.5)


# ---------------------------------------------------------------- the [arm] config


def _refused(text: str) -> ConfigError:
    cfg = loads_config(text, str(ROOT / "configs" / "arm2.toml"))
    with pytest.raises(ConfigError) as info:
        build_arm_controller(cfg, (MotorModel(),) * 2, TBGCache(cfg), segments_for(cfg), None)
    return info.value


BASE = (ROOT / "configs" / "arm2.toml").read_text()


@pytest.mark.parametrize(
    ("old", "new", "key", "words"),
    [
        ('urdf = "arm2"', 'urdf = "no_such.urdf"', "arm.urdf", "no such file"),
        (
            "armature = [3.24e-3, 3.24e-3]",
            "armature = [3.24e-3]",
            "arm.armature",
            "give 2 values, one per [[joint]]",
        ),
        ("mount = [0.0, 0.0]", "mount = [0.0, 0.0, 0.0]", "arm.mount", "give 2 values, one per [[joint]]"),
        (
            "armature = [3.24e-3, 3.24e-3]",
            "armature = [3.24e-3, -1e-3]",
            "arm.armature",
            "rotor inertias are >= 0",
        ),
        ("theta_d = 0.7854 ", "theta_d = 3.0 ", "joint[1].theta_d", "arm2.urdf joint"),
        (
            "mount = [0.0, 0.0]",
            "mount = [0.0, 0.0]\nq_i = [0.0, 0.0]",
            "arm.q_i",
            "is a `tbg-hil simulate` config",
        ),
        ("\n[arm] ", '\n[[joint]]\nname = "wrist"\nid = 3\n\n[arm] ', "joint", "arm2.urdf has 2 joints"),
        (
            "[controller]",
            "[sequence]\nstarts = [0.0]\n\n[controller]",
            "sequence",
            "the arm runs one move and hold",
        ),
    ],
)
def test_a_bad_arm_config_is_refused_naming_the_key(old: str, new: str, key: str, words: str) -> None:
    assert old in BASE
    err = _refused(BASE.replace(old, new, 1))
    assert err.key == key and words in str(err)


def test_a_law_without_a_tbg_is_refused_for_the_arm() -> None:
    text = BASE.replace('law = "super_twisting"', 'law = "polyakov"', 1)
    err = _refused(text.replace("\n[tbg]", '\n[polyakov]\ntuning = "bound"\n\n[tbg]', 1))
    assert err.key == "controller.law" and "the arm needs a TBG law: 'linear' or 'super_twisting'" in str(err)


def test_the_shipped_arm_config_builds_with_its_armature_and_mounts() -> None:
    cfg = load_config(ROOT / "configs" / "arm2.toml")
    cfg = with_overrides(cfg, controller={"friction_compensation": "off"})
    ctl = build_arm_controller(cfg, (MotorModel(),) * 2, TBGCache(cfg), segments_for(cfg), None)
    assert ctl.model.model.armature.tolist() == [3.24e-3, 3.24e-3]
    assert ctl.mount.tolist() == [0.0, 0.0] and ctl.joint_names == ("shoulder", "elbow")
    assert ctl.sampling is not None  # sampling = "zoh"
    plan = ctl.on_activate(_states(0.0, [0.0, 0.0], [0.0, 0.0]))
    assert [c["joint"] for c in plan.checks] == ["shoulder", "elbow"] and plan.feasible


def test_the_turn_is_chosen_from_the_angle_past_the_mount_and_the_done_command_holds_the_state() -> None:
    mount = np.array([3.0, -2.5])
    Probe.built = []
    ctl = ArmController(
        ("shoulder", "elbow"), _model(), (Segment((1.0, 0.7), 1.0, 0.5),), _choice("probe_arm", 2.0),
        lambda ts: tbg_poly(2, ts), mount,
    )  # fmt: skip
    ctl.on_activate(_states(0.0, mount + np.array([0.1, 0.2]), [0.0, 0.0]))
    assert ctl.turn.tolist() == [0.0, 0.0]  # q = 0.1, 0.2: within pi of the targets, no turn
    cmd = ctl.update(0.0, _states(0.0, mount + np.array([0.1, 0.2]), [0.3, -0.4]))
    assert cmd.q.tolist() == pytest.approx([0.1, 0.2]) and cmd.dq.tolist() == [0.3, -0.4]
    assert cmd.telemetry["e2"].tolist() == [0.3, -0.4]
    assert ctl.segment_log[0]["index"] == 0
    done = ctl.update(1.5, _states(1.5, mount + np.array([1.0, 0.7]), [0.01, -0.02]))
    assert done.done and done.phase is Phase.HOLD
    assert done.q.tolist() == pytest.approx([1.0, 0.7]) and done.dq.tolist() == [0.01, -0.02]


def test_each_joints_law_gets_n_2_the_sampling_and_the_prepared_value() -> None:
    sampling = object()
    law = LawChoice(_choice("probe_arm", 2.0).entry, _choice("probe_arm", 2.0).params, prepared="tuned")
    ctl = _arm((Segment((1.0, 0.7), 1.0, 0.5),), law=law, sampling=sampling)
    ctl.on_activate(_states(0.0, MOUNT, [0.0, 0.0]))
    ctl.update(0.0, _states(0.0, MOUNT, [0.0, 0.0]))
    assert [(p.ctx.n, p.ctx.sampling, p.ctx.prepared) for p in Probe.built] == [(2, sampling, "tuned")] * 2


def test_a_law_without_a_tbg_has_no_tracking_and_an_infeasible_plan_without_a_tau_s_says_so() -> None:
    free = _choice("probe_free", 2.0, uses_tbg=False, reference=False)
    ctl = _arm((Segment((1.0, 0.7), 1.0, 0.5),), law=free)
    ctl.on_activate(_states(0.0, MOUNT, [0.0, 0.0]))
    assert ctl.update(0.0, _states(0.0, MOUNT, [0.0, 0.0])).tracking is None

    def never(seg: Segment, e_i: np.ndarray, q_d: np.ndarray, volts: np.ndarray) -> list[Feasibility]:
        return [Feasibility(seg.tau_s, 3.0, 1.4, 2.5, float(v), 0.8, False, None) for v in volts]

    plan = _arm((Segment((1.0, 0.7), 1.0, 0.5),), feasibility=never).on_activate(_states(0.0, MOUNT, [0, 0]))
    assert len(plan.problems) == 2
    assert all(p.endswith("smallest feasible tau_s: none (check [arm] and the start)") for p in plan.problems)


@pytest.mark.parametrize(
    ("old", "new", "key", "value", "fix"),
    [
        ("mount = [0.0, 0.0]", "mount = [0.0, 0.0]\nq_d = [0.0, 0.0]", "arm.q_d", [0.0, 0.0],
         "an [arm] with q_i and q_d is a `tbg-hil simulate` config (Fig. 2): simulate it, or give "
         "`tbg-hil run` [[joint]] tables with theta_d"),
        ("armature = [3.24e-3, 3.24e-3]", "armature = [3.24e-3, -1e-3]", "arm.armature", [3.24e-3, -1e-3],
         "rotor inertias are >= 0 [kg m^2]"),
        ("mount = [0.0, 0.0]", "mount = [0.0]", "arm.mount", [0.0], "give 2 values, one per [[joint]]"),
        ("theta_d = 0.7854 ", "theta_d = 2.61 ", "joint[1].theta_d", 2.61,
         "arm2.urdf joint elbow allows [-2.600, 2.600] rad"),
        ("[controller]", "[sequence]\nstarts = [0.0]\n\n[controller]", "sequence", "...",
         "the arm runs one move and hold: drop [sequence]"),
    ],
)  # fmt: skip
def test_each_refusal_names_the_file_the_key_the_value_and_the_fix(
    old: str, new: str, key: str, value: object, fix: str
) -> None:
    err = _refused(BASE.replace(old, new, 1))
    assert (err.where, err.key, err.value, err.fix) == (str(ROOT / "configs" / "arm2.toml"), key, value, fix)


def test_the_defaults_the_limits_inclusive_and_the_wiring_of_the_shipped_arm() -> None:
    text = BASE.replace("armature = [3.24e-3, 3.24e-3]", "").replace("mount = [0.0, 0.0]", "")
    text = text.replace("theta_d = 0.7854 ", "theta_d = 2.6 ")  # the URDF's upper limit exactly: allowed
    cfg = loads_config(text, str(ROOT / "configs" / "arm2.toml"))
    fr = FrictionCompensation(coulomb=0.03, viscous=0.005)
    ctl = build_arm_controller(cfg, (MotorModel(),) * 2, TBGCache(cfg), segments_for(cfg), (fr, fr))
    assert ctl.model.model.armature.tolist() == [3.24e-3, 3.24e-3]  # the MX-28's reflected rotor
    assert ctl.mount.tolist() == [0.0, 0.0] and ctl.mount.dtype == np.float64
    assert ctl.friction == (fr, fr) and ctl.law.entry.name == "super_twisting"
    assert ctl.sampling is not None and (ctl.sampling.dt, ctl.sampling.plant) == (1e-3, "zoh")
    plan = ctl.on_activate(_states(0.0, [0.0, 0.0], [0.0, 0.0]))
    with_fr = [c["peak_torque"] for c in plan.checks]
    bare = build_arm_controller(cfg, (MotorModel(),) * 2, TBGCache(cfg), segments_for(cfg), None)
    without = [c["peak_torque"] for c in bare.on_activate(_states(0.0, [0.0, 0.0], [0.0, 0.0])).checks]
    assert all(a > b for a, b in zip(with_fr, without, strict=True))  # the feed-forward is in the plan
    off = loads_config(
        text.replace('sampling = "zoh"', 'sampling = "none"'), str(ROOT / "configs" / "arm2.toml")
    )
    assert (
        build_arm_controller(off, (MotorModel(),) * 2, TBGCache(off), segments_for(off), None).sampling
        is None
    )
