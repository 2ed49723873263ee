"""The pendulum controller: computed torque (27) with a TBG law per joint (Theorem 3.2 or 3.3, or any
registered law), for m independent pendulums, one per servo.

Per joint, angles are pendulum angles q (0 hanging): q = theta_servo - mount_angle - turn, where the turn
(a multiple of 2 pi) is chosen at activation so that the first reading is within pi of the first target
(the servo reports one turn at power-up: the shorter way round). Each segment arms a fresh law from the
error e_i = [q - target, dq] measured when it begins, on the TBG of its tau_s shifted to that time.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from drivers.state import JointStates
from hil.controllers.base import Command, Plan
from hil.controllers.feasibility import Feasibility, infeasible_text
from hil.controllers.schedule import Schedule, Segment, joint_targets, segment_entry, turn_offsets
from hil.laws.registry import Law, LawContext, LawEntry
from hil.laws.tbg import TBG
from hil.models.pendulum import FrictionCompensation, PendulumParams, computed_torque_scalar
from hil.telemetry.schema import Phase

FeasibilityCheck = Callable[[int, Segment, float, np.ndarray, float], Feasibility]
"""(joint index, segment, target, e_i, voltage) -> the planned reference's demand against capability."""


@dataclass(frozen=True, slots=True)
class LawChoice:
    """A registered law with its validated parameters (and what its `prepare` computed)."""

    entry: LawEntry
    params: Any
    prepared: Any = None


class PendulumController:
    """See the module docstring. `move_law` drives MOVE segments; `reach_law` the REACH segments that
    bring each joint to a start (the move law itself when it follows a TBG, else Theorem 3.2)."""

    def __init__(
        self,
        joint_names: Sequence[str],
        models: Sequence[PendulumParams],
        segments: tuple[Segment, ...],
        move_law: LawChoice,
        reach_law: LawChoice,
        tbg_for: Callable[[float], TBG],
        sample_time: float | None = None,
        sampling: Any = None,
        friction: Sequence[FrictionCompensation | None] | None = None,
        feasibility: FeasibilityCheck | None = None,
    ) -> None:
        self.joint_names = tuple(joint_names)
        self.m = len(self.joint_names)
        self.models = tuple(models)
        if len(self.models) != self.m:
            raise ValueError(f"{self.m} joints but {len(self.models)} pendulum models")
        self.segments = segments
        self.move_law, self.reach_law = move_law, reach_law
        self.tbg_for = tbg_for
        self.sampling = sampling
        self.friction = tuple(friction) if friction is not None else (None,) * self.m
        self.feasibility = feasibility
        self.schedule = Schedule(segments)
        self.turn = np.zeros(self.m)
        self.mount = np.array([p.mount_angle for p in self.models])
        self.segment_log: list[dict[str, Any]] = []
        self._laws: list[Law] = []
        self._uses_ref = False
        self._windup = False
        self._follows_tbg = False
        self._target = np.zeros(self.m)
        self._zero_ref = (np.zeros(2), 0.0)

    # -- geometry ----------------------------------------------------------------------------------
    def targets(self, seg: Segment) -> np.ndarray:
        return joint_targets(seg, self.m)

    def joint_coordinates(self, states: JointStates) -> tuple[np.ndarray, np.ndarray]:
        """Pendulum angles q and speeds dq of every joint."""
        return states.theta - self.mount - self.turn, states.dtheta

    # -- activation --------------------------------------------------------------------------------
    def on_activate(self, states: JointStates) -> Plan:
        """Choose each joint's turn, then check every segment's plan: segment 0 from the measured state,
        each later one from rest at the previous target."""
        first = self.targets(self.segments[0])
        q_raw = states.theta - self.mount
        self.turn = turn_offsets(q_raw, first)
        if self.feasibility is None:
            return Plan()
        q, dq = self.joint_coordinates(states)
        problems: list[str] = []
        checks: list[dict[str, Any]] = []
        for j in range(self.m):
            start = (float(q[j]), float(dq[j]))
            for seg in self.segments:
                target = float(self.targets(seg)[j])
                law = self.move_law if seg.move_phase is Phase.MOVE else self.reach_law
                if law.entry.uses_tbg:
                    e_i = np.array([start[0] - target, start[1]])
                    feas = self.feasibility(j, seg, target, e_i, float(states.voltage[j]))
                    checks.append({"joint": self.joint_names[j], **feas.as_dict()})
                    if not feas.feasible:
                        problems.append(self._infeasible_text(j, start[0], target, seg, feas))
                start = (target, 0.0)
        return Plan(tuple(problems), tuple(checks))

    def _infeasible_text(self, j: int, q0: float, target: float, seg: Segment, feas: Feasibility) -> str:
        who = f"joint {self.joint_names[j]}: " if self.m > 1 else ""
        what = f"{who}the move from q = {q0:.3f} rad to {target:.3f} rad"
        hint = "none: the start state or the load alone needs more (check [model] and the start)"
        return infeasible_text(feas, what, seg.tau_s, hint)

    # -- the cycle ---------------------------------------------------------------------------------
    def _start_segment(self, idx: int, t: float, q: np.ndarray, dq: np.ndarray) -> None:
        seg = self.segments[idx]
        choice = self.move_law if seg.move_phase is Phase.MOVE else self.reach_law
        self._target = self.targets(seg)
        tbg = self.tbg_for(seg.tau_s).shifted(t) if choice.entry.uses_tbg else None
        self._follows_tbg = tbg is not None
        self._laws = []
        e_all = []
        for j in range(self.m):
            e_i = np.array([q[j] - self._target[j], dq[j]])
            e_all.append(e_i.tolist())
            ctx = LawContext(2, tbg, e_i, self.sampling if tbg is not None else None, choice.prepared)
            self._laws.append(choice.entry.build(choice.params, ctx))
        self._uses_ref = choice.entry.reference  # declared by the registry entry
        self._windup = choice.entry.anti_windup
        self.segment_log.append(segment_entry(idx, t, seg, self._target, e_all, choice.entry.name))

    def update(self, t: float, states: JointStates) -> Command:
        q, dq = self.joint_coordinates(states)
        idx = self.schedule.advance(t)
        if self.schedule.finished:
            return Command(np.zeros(self.m), q, dq, self.schedule.current.hold_phase, done=True)
        if idx is not None:
            self._start_segment(idx, t, q, dq)
        m = self.m
        tau = np.empty(m)
        v_out = np.empty(m)
        ref_q = np.empty(m)
        ref_dq = np.empty(m)
        for j in range(m):
            law = self._laws[j]
            e = np.array([q[j] - self._target[j], dq[j]])
            v = float(law.step(t, e))
            e_ref, _u_ff = law.reference(t) if self._uses_ref else self._zero_ref
            demand = computed_torque_scalar(self.models[j], float(q[j]), float(dq[j]), v)
            fr = self.friction[j]
            if fr is not None:  # the load's torque -(b dq + m g l sin q) for a load-dependent budget
                load = demand - self.models[j].inertia * v
                demand += fr.torque(float(e_ref[1]), float(e[0]), float(dq[j]), v, demand, -load)
            tau[j], v_out[j] = demand, v
            ref_q[j], ref_dq[j] = self._target[j] + float(e_ref[0]), float(e_ref[1])
        telemetry = {"theta_ref": ref_q, "dtheta_ref": ref_dq, "e1": q - self._target, "e2": dq, "v": v_out}
        tracking = q - ref_q if self._follows_tbg else None
        return Command(tau, q, dq, self.schedule.phase(t), telemetry=telemetry, tracking=tracking)

    def written(self, saturated: np.ndarray, tau: np.ndarray) -> None:
        """The actuator saturated (PWM limit or torque clamp) on joint j: tell its law the direction, so an
        integral (Theorem 3.3's v) does not wind up while the output cannot follow."""
        if not self._windup:  # the entry declares whether its laws integrate (hil.laws.registry)
            return
        for j, law in enumerate(self._laws):
            law.windup = float(np.sign(tau[j])) if saturated[j] else 0.0
