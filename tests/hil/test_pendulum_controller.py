"""hil.controllers.pendulum.PendulumController cycle by cycle, against what is written here.

The controller is given a probe law (a real LawEntry, built as the registry builds any law) whose output
is a known function of (t, e) and whose reference is a known function of t, so every number the controller
derives can be written out independently: per joint, q = theta - mount - turn; e = [q - target, dq];
tau = J v + b dq + m g l sin q (27) plus the friction feed-forward; theta_ref = target + e_ref_1,
dtheta_ref = e_ref_2; tracking = q - theta_ref while a TBG is followed; e_i of each segment measured when
it begins, the TBG shifted to that time; anti-windup told sign(tau) on a saturated joint."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import pytest

from drivers.state import JointStates
from hil.controllers.feasibility import Feasibility
from hil.controllers.pendulum import LawChoice, PendulumController
from hil.controllers.schedule import Segment
from hil.laws.registry import LawContext, LawEntry
from hil.laws.tbg import tbg_poly
from hil.models.pendulum import FrictionCompensation, PendulumParams
from hil.telemetry.schema import Phase

MODELS = (
    PendulumParams(mass=0.11, length=0.2, damping=0.11, mount_angle=0.3),
    PendulumParams(mass=0.2, length=0.15, damping=0.05, rotor_inertia=2e-3, mount_angle=-1.1),
)


@dataclass(frozen=True)
class ProbeParams:
    gain: float = 2.0


class Probe:
    """v = gain (0.5 - e_1) - 3 e_2 + 0.25 (t - t_i); reference e_ref = e_i (1 - s), s = (t - t_i) / tau_s."""

    built: ClassVar[list[Probe]] = []

    def __init__(self, p: ProbeParams, ctx: LawContext) -> None:
        self.p, self.ctx = p, ctx
        self.e_i = np.array(ctx.e_i, dtype=float)
        self.t_i = ctx.tbg.t_i if ctx.tbg is not None else 0.0
        self.tau_s = ctx.tbg.tau_s if ctx.tbg is not None else 1.0
        self.windup = 0.0
        self.steps: list[tuple[float, np.ndarray]] = []
        Probe.built.append(self)

    def step(self, t: float, e: np.ndarray) -> float:
        self.steps.append((t, np.array(e)))
        return self.p.gain * (0.5 - e[0]) - 3.0 * e[1] + 0.25 * (t - self.t_i)

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        return self.e_i * (1.0 - (t - self.t_i) / self.tau_s), np.zeros(1)


def _v(gain: float, t: float, t_i: float, e: np.ndarray) -> float:
    return gain * (0.5 - e[0]) - 3.0 * e[1] + 0.25 * (t - t_i)


def _choice(
    name: str, gain: float, *, uses_tbg: bool = True, reference: bool = True, windup: bool = False
) -> LawChoice:
    entry = LawEntry(name, ProbeParams, Probe, uses_tbg=uses_tbg, reference=reference, anti_windup=windup)
    return LawChoice(entry, ProbeParams(gain))


def _states(t: float, theta: Any, dtheta: Any, volts: Any = (12.0, 12.0)) -> JointStates:
    z = np.zeros(2)
    return JointStates(
        t,
        np.asarray(theta, float),
        np.asarray(dtheta, float),
        z,
        z,
        np.asarray(volts, float),
        30 + z,
        np.zeros(2, dtype=int),
    )


def _controller(segments: tuple[Segment, ...], **kw: Any) -> PendulumController:
    Probe.built = []
    move = kw.pop("move", _choice("probe_move", 2.0))
    reach = kw.pop("reach", _choice("probe_reach", 5.0))
    return PendulumController(
        ("a", "b"), MODELS, segments, move, reach, lambda tau_s: tbg_poly(2, tau_s), **kw
    )


def _tau(p: PendulumParams, q: float, dq: float, v: float) -> float:
    j = p.mass * p.length**2 + p.rotor_inertia
    return j * v + p.damping * p.length**2 * dq + p.mass * p.gravity * p.length * math.sin(q)


def test_every_cycle_is_the_computed_torque_of_the_laws_output_per_joint() -> None:
    seg = Segment((1.0, -0.5), tau_s=2.0, hold_s=1.0)
    ctl = _controller((seg,))
    theta0 = np.array([0.3 + 0.1 + 2 * math.pi, -1.1 + 0.2])  # joint a one turn up: the turn removes it
    ctl.on_activate(_states(0.0, theta0, [0.0, 0.0]))
    assert ctl.turn.tolist() == [2 * math.pi, 0.0]
    rng = np.random.default_rng(5)
    t_i = 0.5
    targets = np.array([1.0, -0.5])
    e_i = None
    for k in range(30):
        t = t_i + 0.1 * k
        theta, dtheta = theta0 + rng.uniform(-0.3, 0.3, 2), rng.uniform(-1.0, 1.0, 2)
        cmd = ctl.update(t, _states(t, theta, dtheta))
        q = theta - np.array([0.3, -1.1]) - np.array([2 * math.pi, 0.0])
        e = np.column_stack([q - targets, dtheta])
        if k == 0:
            e_i = e.copy()  # the segment's e_i: measured at its first cycle
        assert cmd.q.tolist() == pytest.approx(q.tolist(), abs=1e-12) and cmd.dq.tolist() == dtheta.tolist()
        for j in (0, 1):
            v = _v(2.0, t, t_i, e[j])
            assert cmd.tau[j] == pytest.approx(_tau(MODELS[j], q[j], dtheta[j], v), rel=1e-12), (k, j)
            assert cmd.telemetry["v"][j] == pytest.approx(v, rel=1e-12)
            e_ref = e_i[j] * (1.0 - (t - t_i) / 2.0)
            assert cmd.telemetry["theta_ref"][j] == pytest.approx(targets[j] + e_ref[0], rel=1e-12)
            assert cmd.telemetry["dtheta_ref"][j] == pytest.approx(e_ref[1], rel=1e-12)
            assert cmd.tracking is not None
            assert cmd.tracking[j] == pytest.approx(q[j] - targets[j] - e_ref[0], rel=1e-12, abs=1e-12)
        assert cmd.telemetry["e1"].tolist() == pytest.approx((q - targets).tolist(), abs=1e-12)
        assert cmd.telemetry["e2"].tolist() == dtheta.tolist()
        assert cmd.phase is (Phase.MOVE if t - t_i < 2.0 else Phase.HOLD) and not cmd.done
    # one law per joint, each from its own e_i on the TBG shifted to the segment's start
    laws = Probe.built
    assert len(laws) == 2
    for j, law in enumerate(laws):
        assert (
            law.ctx.n == 2 and law.ctx.tbg is not None and law.ctx.tbg.t_i == t_i and law.ctx.tbg.tau_s == 2.0
        )
        assert law.e_i.tolist() == pytest.approx(e_i[j].tolist(), abs=1e-12)
    entry = ctl.segment_log[0]
    assert (entry["index"], entry["t_i"], entry["targets"], entry["law"]) == (
        0,
        t_i,
        [1.0, -0.5],
        "probe_move",
    )
    done = ctl.update(t_i + 3.0, _states(t_i + 3.0, theta0, [0.05, -0.07]))
    assert done.done and done.tau.tolist() == [0.0, 0.0] and done.phase is Phase.HOLD
    q_end = theta0 - np.array([0.3, -1.1]) - np.array([2 * math.pi, 0.0])
    assert done.q.tolist() == pytest.approx(q_end.tolist(), abs=1e-12) and done.dq.tolist() == [0.05, -0.07]


def test_a_reach_segment_uses_the_reach_law_and_the_next_segment_restarts_from_its_own_e_i() -> None:
    reach = Segment((0.4,), tau_s=1.0, hold_s=0.5, move_phase=Phase.REACH, hold_phase=Phase.REACH)
    move = Segment((1.2,), tau_s=2.0, hold_s=0.5)
    ctl = _controller((reach, move))
    ctl.on_activate(_states(0.0, [0.3, -1.1], [0.0, 0.0]))
    c0 = ctl.update(0.0, _states(0.0, [0.3, -1.1], [0.0, 0.0]))  # both hanging: q = 0
    assert c0.phase is Phase.REACH
    for j in (0, 1):
        v = _v(5.0, 0.0, 0.0, np.array([-0.4, 0.0]))
        assert c0.tau[j] == pytest.approx(_tau(MODELS[j], 0.0, 0.0, v), rel=1e-12)
    theta = np.array([0.3 + 0.41, -1.1 + 0.38])
    c1 = ctl.update(1.5, _states(1.5, theta, [0.02, -0.01]))  # the reach's 1.5 s are over: the move starts
    q = np.array([0.41, 0.38])
    for j in (0, 1):
        e = np.array([q[j] - 1.2, [0.02, -0.01][j]])
        assert c1.tau[j] == pytest.approx(_tau(MODELS[j], q[j], e[1], _v(2.0, 1.5, 1.5, e)), rel=1e-12)
        assert Probe.built[2 + j].e_i.tolist() == pytest.approx(e.tolist(), abs=1e-12)
        assert Probe.built[2 + j].ctx.tbg.t_i == 1.5
    assert [s["law"] for s in ctl.segment_log] == ["probe_reach", "probe_move"]
    assert [s["t_i"] for s in ctl.segment_log] == [0.0, 1.5]
    assert c1.phase is Phase.MOVE


def test_a_law_without_a_tbg_or_reference_has_no_reference_and_no_tracking() -> None:
    free = _choice("probe_free", 3.0, uses_tbg=False, reference=False)
    ctl = _controller((Segment((0.5,), 1.0, 1.0),), move=free)
    ctl.on_activate(_states(0.0, [0.3, -1.1], [0.0, 0.0]))
    cmd = ctl.update(0.2, _states(0.2, [0.4, -1.0], [0.1, 0.2]))
    assert cmd.tracking is None
    assert Probe.built[0].ctx.tbg is None and Probe.built[0].ctx.sampling is None
    assert cmd.telemetry["theta_ref"].tolist() == [0.5, 0.5]  # the target itself
    assert cmd.telemetry["dtheta_ref"].tolist() == [0.0, 0.0]
    for j in (0, 1):
        e = np.array([0.1 - 0.5, (0.1, 0.2)[j]])
        assert cmd.tau[j] == pytest.approx(_tau(MODELS[j], 0.1, e[1], _v(3.0, 0.2, 0.0, e)), rel=1e-12)


def test_the_friction_feed_forward_is_added_with_the_reference_speed() -> None:
    fr = FrictionCompensation(coulomb=0.03, viscous=0.005, deadband=0.003)
    ctl = _controller((Segment((1.0,), 2.0, 1.0),), friction=(fr, None))
    ctl.on_activate(_states(0.0, [0.3, -1.1], [0.0, 0.0]))
    ctl.update(0.0, _states(0.0, [0.3, -1.1], [0.0, 0.0]))  # e_i = [-1, 0] on both joints
    cmd = ctl.update(0.4, _states(0.4, [0.5, -0.9], [0.3, 0.3]))
    e = np.array([0.2 - 1.0, 0.3])
    v = _v(2.0, 0.4, 0.0, e)
    dq_ref = 0.0 * (1 - 0.4 / 2.0)  # e_i's speed is 0: the probe's reference speed is 0 (regulation)
    want_a = _tau(MODELS[0], 0.2, 0.3, v) + fr.torque(dq_ref, e[0], 0.3, v)
    assert cmd.tau[0] == pytest.approx(want_a, rel=1e-12)
    assert abs(fr.torque(dq_ref, e[0], 0.3, v)) > 0.01  # the feed-forward is there on joint a ...
    assert cmd.tau[1] == pytest.approx(_tau(MODELS[1], 0.2, 0.3, v), rel=1e-12)  # ... and not on b


def test_anti_windup_tells_each_saturated_joint_the_sign_of_its_torque() -> None:
    ctl = _controller((Segment((1.0,), 2.0, 1.0),), move=_choice("probe_iw", 2.0, windup=True))
    ctl.on_activate(_states(0.0, [0.3, -1.1], [0.0, 0.0]))
    ctl.update(0.0, _states(0.0, [0.3, -1.1], [0.0, 0.0]))
    a, b = Probe.built
    ctl.written(np.array([True, False]), np.array([-0.7, 0.4]))
    assert (a.windup, b.windup) == (-1.0, 0.0)
    ctl.written(np.array([False, True]), np.array([-0.7, 0.4]))
    assert (a.windup, b.windup) == (0.0, 1.0)
    plain = _controller((Segment((1.0,), 2.0, 1.0),))  # a law that does not integrate is never told
    plain.on_activate(_states(0.0, [0.3, -1.1], [0.0, 0.0]))
    plain.update(0.0, _states(0.0, [0.3, -1.1], [0.0, 0.0]))
    plain.written(np.array([True, True]), np.array([-0.7, 0.4]))
    assert [law.windup for law in Probe.built] == [0.0, 0.0]


def test_activation_checks_every_segment_from_the_previous_target_and_names_the_infeasible_joint() -> None:
    seen: list[tuple[int, float, list[float], float]] = []

    def check(j: int, seg: Segment, target: float, e_i: np.ndarray, volts: float) -> Feasibility:
        seen.append((j, target, e_i.tolist(), volts))
        ok = not (j == 1 and target == 1.2)
        return Feasibility(
            seg.tau_s, 0.5, 0.9 if not ok else 0.3, 2.5, volts, 0.8, ok, 3.25 if not ok else None
        )

    reach = Segment((0.4,), 1.0, 0.5, move_phase=Phase.REACH, hold_phase=Phase.REACH)
    move = Segment((1.2,), 2.0, 0.5)
    ctl = _controller((reach, move), feasibility=check)
    plan = ctl.on_activate(_states(0.0, [0.3 + 0.1, -1.1 - 0.2], [0.5, -0.25], volts=(12.0, 9.5)))
    assert seen == [
        (0, 0.4, pytest.approx([0.1 - 0.4, 0.5]), 12.0),
        (0, 1.2, pytest.approx([0.4 - 1.2, 0.0]), 12.0),  # from rest at the previous target
        (1, 0.4, pytest.approx([-0.2 - 0.4, -0.25]), 9.5),
        (1, 1.2, pytest.approx([0.4 - 1.2, 0.0]), 9.5),
    ]
    assert [c["joint"] for c in plan.checks] == ["a", "a", "b", "b"]
    assert plan.problems == (
        "joint b: the move from q = 0.400 rad to 1.200 rad in tau_s = 2 s needs 90.0 % duty (peak 0.500 N m "
        "of "
        "2.50 N m) but the limit is 80 % at 9.5 V; smallest feasible tau_s: 3.25 s",
    )
    assert not plan.feasible


def test_activation_skips_laws_without_a_tbg_and_a_single_joint_is_not_named() -> None:
    calls: list[int] = []

    def check(j: int, seg: Segment, target: float, e_i: np.ndarray, volts: float) -> Feasibility:
        calls.append(j)
        return Feasibility(seg.tau_s, 0.5, 0.95, 2.5, volts, 0.8, False, None)

    free = _choice("probe_free", 3.0, uses_tbg=False, reference=False)
    ctl = _controller((Segment((1.0,), 2.0, 0.5),), move=free, feasibility=check)
    assert ctl.on_activate(_states(0.0, [0.3, -1.1], [0.0, 0.0])).checks == () and calls == []
    one = PendulumController(
        ("solo",), MODELS[:1], (Segment((1.0,), 2.0, 0.5),), _choice("p", 2.0), _choice("r", 2.0),
        lambda tau_s: tbg_poly(2, tau_s), feasibility=check,
    )  # fmt: skip
    z = np.zeros(1)
    st = JointStates(0.0, np.array([0.3]), z, z, z, np.array([12.0]), 30 + z, np.zeros(1, dtype=int))
    (problem,) = one.on_activate(st).problems
    assert problem.startswith("the move from q = 0.000 rad to 1.000 rad in tau_s = 2 s needs 95.0 % duty")
    assert problem.endswith(
        "smallest feasible tau_s: none: the start state or the load alone needs more "
        "(check [model] and the start)"
    )


def test_a_model_per_joint_is_required() -> None:
    with pytest.raises(ValueError, match=r"^2 joints but 1 pendulum models$"):
        PendulumController(
            ("a", "b"),
            MODELS[:1],
            (Segment((1.0,), 2.0, 0.5),),
            _choice("p", 2.0),
            _choice("r", 2.0),
            tbg_poly,
        )


def test_each_law_gets_the_sampling_only_with_a_tbg_and_its_entrys_prepared_value() -> None:
    sampling = object()
    tbg_law = LawChoice(_choice("probe_s", 2.0).entry, ProbeParams(2.0), prepared="tuned")
    free = LawChoice(_choice("probe_f", 2.0, uses_tbg=False, reference=False).entry, ProbeParams(2.0), "w")
    reach = Segment((0.4,), 1.0, 0.5, move_phase=Phase.REACH, hold_phase=Phase.REACH)
    ctl = _controller((reach, Segment((1.0,), 2.0, 0.5)), move=tbg_law, reach=free, sampling=sampling)
    ctl.on_activate(_states(0.0, [0.3, -1.1], [0.0, 0.0]))
    ctl.update(0.0, _states(0.0, [0.3, -1.1], [0.0, 0.0]))  # the reach segment: the free law
    ctl.update(1.5, _states(1.5, [0.7, -0.7], [0.0, 0.0]))  # the move: the TBG law
    (r0, r1, m0, m1) = Probe.built
    assert r0.ctx.tbg is None and r0.ctx.sampling is None and r0.ctx.prepared == "w"
    assert m0.ctx.tbg is not None and m0.ctx.sampling is sampling and m0.ctx.prepared == "tuned"
    assert m1.ctx.sampling is sampling and r1.ctx.sampling is None


def test_activation_checks_a_reach_segment_with_the_reach_law() -> None:
    """A reach law without a TBG (nothing to plan) is not checked; the move law's segment is."""
    calls: list[float] = []

    def check(j: int, seg: Segment, target: float, e_i: np.ndarray, volts: float) -> Feasibility:
        calls.append(target)
        return Feasibility(seg.tau_s, 0.1, 0.1, 2.5, volts, 0.8, True, None)

    free = _choice("probe_f", 2.0, uses_tbg=False, reference=False)
    reach = Segment((0.4,), 1.0, 0.5, move_phase=Phase.REACH, hold_phase=Phase.REACH)
    ctl = _controller((reach, Segment((1.2,), 2.0, 0.5)), reach=free, feasibility=check)
    ctl.on_activate(_states(0.0, [0.3, -1.1], [0.0, 0.0]))
    assert calls == [1.2, 1.2]  # per joint, the move only


def test_the_friction_feed_forward_sees_the_angle_error_not_the_speed() -> None:
    """At the target (e_1 = 0, inside the deadband) while moving at 0.3 rad/s in regulation: no
    compensation (FrictionCompensation.torque's deadband is on e_1)."""
    fr = FrictionCompensation(coulomb=0.03, viscous=0.005, deadband=0.003)
    ctl = _controller((Segment((1.0,), 2.0, 1.0),), friction=(fr, None))
    ctl.on_activate(_states(0.0, [0.3, -1.1], [0.0, 0.0]))
    ctl.update(0.0, _states(0.0, [0.3, -1.1], [0.0, 0.0]))
    cmd = ctl.update(0.4, _states(0.4, [1.3, -0.1], [0.3, 0.3]))  # both joints at q = 1.0
    v = _v(2.0, 0.4, 0.0, np.array([0.0, 0.3]))
    assert fr.torque(0.0, 0.0, 0.3, v) == 0.0
    assert cmd.tau[0] == pytest.approx(_tau(MODELS[0], 1.0, 0.3, v), rel=1e-12)
