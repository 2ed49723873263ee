"""The arm controller: computed torque (27) on a URDF rigid-body model, u = B(q) v + C(q, q') q' + g(q),
with one registered TBG law per joint (Theorem 3.2 or 3.3) stacked into v, as the paper's Sec. IV.A.2 does
for the PA10, here on m Dynamixels of one bus (a `[[joint]]` per servo, an `[arm]` table for the model).

B, C and g come from hil.models.rigid_body (pinocchio's CRBA and RNEA); the motors' reflected rotor
inertias, which no URDF holds, are pinocchio's armature (added to B's diagonal). Joint angles are servo
angles minus `[arm] mount` (the servo angle at q = 0) minus a whole turn chosen at activation, as in
hil.controllers.pendulum. The feasibility check before arming pushes every joint's planned reference
(Lemma 3.1, (8)-(9): q_ref = q_d + H(t) e_i, v_ref = K_t(t) e_i) through the COUPLED demand
B(q_ref) v_ref + C(q_ref, q_ref') q_ref' + g(q_ref) and each joint's motor model at its measured voltage:
the peak duty of each joint must stay within the feasibility margin.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from drivers.state import JointStates
from hil.config.schema import from_mapping, rng
from hil.controllers.base import Command, Plan
from hil.controllers.feasibility import (
    Feasibility,
    TorqueModel,
    infeasible_text,
    smallest_feasible_tau_s,
    stall_torque,
)
from hil.controllers.pendulum import LawChoice
from hil.controllers.schedule import Schedule, Segment, joint_targets, segment_entry, turn_offsets
from hil.errors import ConfigError
from hil.laws.registry import Law, LawContext
from hil.laws.tbg import TBG
from hil.models.pendulum import FrictionCompensation
from hil.models.rigid_body import RigidBodyModel
from hil.models.robots import urdf_path


@dataclass(frozen=True, slots=True)
class ArmModelConfig:
    """`[arm]` of a `tbg-hil run` config: the controller's model of the arm. urdf: "arm2" (the packaged
    hil/data/arm2.urdf) or a path relative to the config; gravity [m/s^2]; armature [kg m^2] per joint:
    the reflected rotor inertia (MX-28: 8.7e-8 * 193^2 = 3.24e-3); mount [rad] per joint: the servo angle
    at which the joint is at q = 0 (the arm hanging straight down)."""

    urdf: str = "arm2"
    gravity: float = field(default=9.80665, metadata=rng(lo=0.0, unit="m/s^2"))
    armature: tuple[float, ...] = ()
    mount: tuple[float, ...] = ()


def coupled_demand(
    model: RigidBodyModel, tbg: TBG, e_i: np.ndarray, q_d: np.ndarray, samples: int = 301
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Along the planned references of every joint: (tau (T, m), dq_ref (T, m)) of computed torque (27)
    with v = v_ref, and the time grid (T,)."""
    t = np.linspace(tbg.t_i, tbg.t_f, samples)
    e_ref, v_ref = tbg.reference(t, e_i)  # (T, m, 2), (T, m)
    q, dq = q_d[None, :] + e_ref[..., 0], e_ref[..., 1]
    tau = np.array([model.computed_torque(q[k], dq[k], v_ref[k]) for k in range(samples)])
    return tau, dq, t


def check_coupled(
    model: RigidBodyModel,
    make_tbg: Callable[[float], TBG],
    tau_s: float,
    e_i: np.ndarray,
    q_d: np.ndarray,
    motors: Sequence[TorqueModel],
    voltage: np.ndarray,
    margin: float,
    friction: Sequence[FrictionCompensation | None] | None = None,
) -> list[Feasibility]:
    """Per joint: the coupled demand's peak torque and duty (through joint j's own torque model
    `motors[j]`: a bus may mix servo models) against the margin, and the smallest tau_s (shared by the
    joints: one TBG per segment) at which every joint is feasible. `friction`: per joint, the controller's
    feed-forward along the reference (mode "reference"), part of the demand."""
    m = len(q_d)
    if len(motors) != m:
        raise ValueError(f"{m} joints but {len(motors)} torque models")
    frs = tuple(friction) if friction is not None else (None,) * m

    def peaks(ts: float) -> tuple[np.ndarray, np.ndarray]:
        tau, dq, _ = coupled_demand(model, make_tbg(ts), e_i, q_d)
        for j, fr in enumerate(frs):
            if fr is not None:
                tau[:, j] = tau[:, j] + fr.coulomb * np.sign(dq[:, j]) + fr.viscous * dq[:, j]
        duty = np.array(
            [[motors[j].duty_for_torque(tau[k, j], dq[k, j], voltage[j]) for j in range(m)]
             for k in range(tau.shape[0])]
        )  # fmt: skip
        return np.abs(tau).max(axis=0), np.abs(duty).max(axis=0)

    peak_tau, peak_duty = peaks(tau_s)
    ok = bool(np.all(peak_duty <= margin))
    min_tau = smallest_feasible_tau_s(lambda ts: bool(np.all(peaks(ts)[1] <= margin)), tau_s, ok)
    return [
        Feasibility(
            tau_s,
            float(peak_tau[j]),
            float(peak_duty[j]),
            stall_torque(motors[j], float(voltage[j])),
            float(voltage[j]),
            margin,
            bool(peak_duty[j] <= margin),
            min_tau,
        )
        for j in range(len(q_d))
    ]


class ArmController:
    """See the module docstring. `model` must be the controller's own RigidBodyModel (not thread-safe)."""

    def __init__(
        self,
        joint_names: Sequence[str],
        model: RigidBodyModel,
        segments: tuple[Segment, ...],
        law: LawChoice,
        tbg_for: Callable[[float], TBG],
        mount: np.ndarray,
        sampling: Any = None,
        friction: Sequence[FrictionCompensation | None] | None = None,
        feasibility: Callable[[Segment, np.ndarray, np.ndarray, np.ndarray], list[Feasibility]] | None = None,
    ) -> None:
        self.joint_names = tuple(joint_names)
        self.m = len(self.joint_names)
        self.model, self.segments, self.law = model, segments, law
        self.tbg_for, self.sampling = tbg_for, sampling
        self.friction = tuple(friction) if friction is not None else (None,) * self.m  # per joint
        self.feasibility = feasibility
        self.mount = np.asarray(mount, dtype=float)
        self.schedule = Schedule(segments)
        self.turn = np.zeros(self.m)
        self.segment_log: list[dict[str, Any]] = []
        self._laws: list[Law] = []
        self._uses_ref = False
        self._target = np.zeros(self.m)

    def targets(self, seg: Segment) -> np.ndarray:
        return joint_targets(seg, self.m)

    def joint_coordinates(self, states: JointStates) -> tuple[np.ndarray, np.ndarray]:
        return states.theta - self.mount - self.turn, states.dtheta

    def on_activate(self, states: JointStates) -> Plan:
        """Each joint's turn, then every segment's coupled demand (the first from the measured state)."""
        q_raw = states.theta - self.mount
        first = self.targets(self.segments[0])
        self.turn = turn_offsets(q_raw, first)
        if self.feasibility is None:
            return Plan()
        q, dq = self.joint_coordinates(states)
        problems: list[str] = []
        checks: list[dict[str, Any]] = []
        for seg in self.segments:
            target = self.targets(seg)
            e_i = np.stack([q - target, dq], axis=1)
            for j, feas in enumerate(self.feasibility(seg, e_i, target, states.voltage)):
                checks.append({"joint": self.joint_names[j], **feas.as_dict()})
                if not feas.feasible:
                    problems.append(self._infeasible_text(j, float(q[j]), float(target[j]), seg, feas))
            q, dq = target, np.zeros(self.m)
        return Plan(tuple(problems), tuple(checks))

    def _infeasible_text(self, j: int, q0: float, target: float, seg: Segment, feas: Feasibility) -> str:
        what = f"joint {self.joint_names[j]}: the coupled move to {target:.3f} rad (from {q0:.3f} rad)"
        return infeasible_text(feas, what, seg.tau_s, "none (check [arm] and the start)")

    def _start_segment(self, idx: int, t: float, q: np.ndarray, dq: np.ndarray) -> None:
        seg = self.segments[idx]
        self._target = self.targets(seg)
        tbg = self.tbg_for(seg.tau_s).shifted(t)
        e_all = np.stack([q - self._target, dq], axis=1)
        self._laws = [
            self.law.entry.build(
                self.law.params, LawContext(2, tbg, e_all[j], self.sampling, self.law.prepared)
            )
            for j in range(self.m)
        ]
        # declared by the registry entry that built every joint's law
        self._uses_ref = self.law.entry.reference
        self.segment_log.append(segment_entry(idx, t, seg, self._target, e_all, self.law.entry.name))

    def update(self, t: float, states: JointStates) -> Command:
        q, dq = self.joint_coordinates(states)
        idx = self.schedule.advance(t)
        if self.schedule.finished:
            return Command(np.zeros(self.m), q, dq, self.schedule.current.hold_phase, done=True)
        if idx is not None:
            self._start_segment(idx, t, q, dq)
        e1 = q - self._target
        v = np.empty(self.m)
        ref_q, ref_dq = np.empty(self.m), np.empty(self.m)
        for j, law in enumerate(self._laws):
            v[j] = float(law.step(t, np.array([e1[j], dq[j]])))
            e_ref = law.reference(t)[0] if self._uses_ref else (0.0, 0.0)
            ref_q[j], ref_dq[j] = self._target[j] + float(e_ref[0]), float(e_ref[1])
        tau = self.model.computed_torque(q, dq, v)
        for j, fr in enumerate(self.friction):
            if fr is not None:
                tau[j] += fr.torque(float(ref_dq[j]), float(e1[j]), float(dq[j]), float(v[j]))
        telemetry = {"theta_ref": ref_q, "dtheta_ref": ref_dq, "e1": e1, "e2": dq, "v": v}
        tracking = q - ref_q if self.law.entry.uses_tbg else None
        return Command(tau, q, dq, self.schedule.phase(t), telemetry=telemetry, tracking=tracking)

    def written(self, saturated: np.ndarray, tau: np.ndarray) -> None:
        """Anti-windup, as the pendulum controller: a saturated joint's law stops integrating outward."""
        if not self.law.entry.anti_windup:  # declared by the registry entry
            return
        for j, law in enumerate(self._laws):
            law.windup = float(np.sign(tau[j])) if saturated[j] else 0.0


def arm_model(cfg: Any) -> tuple[RigidBodyModel, ArmModelConfig, np.ndarray]:
    """The controller's RigidBodyModel of `[arm]` (armature set), its table and the mounts, checked against
    the [[joint]] tables: one joint per servo, in the URDF's joint order."""
    where = cfg.source
    for key in ("q_i", "q_d"):
        if key in cfg.arm:
            raise ConfigError(
                where, f"arm.{key}", cfg.arm[key], "an [arm] with q_i and q_d is a `tbg-hil simulate` config "
                "(Fig. 2): simulate it, or give `tbg-hil run` [[joint]] tables with theta_d",
            )  # fmt: skip
    spec = from_mapping(ArmModelConfig, cfg.arm, where, prefix="arm.")
    path = urdf_path(spec.urdf, Path(where.split(" (with overrides")[0]).resolve().parent)
    if not path.is_file():
        raise ConfigError(where, "arm.urdf", spec.urdf, f'no such file {path}; use "arm2" or a URDF path')
    model = RigidBodyModel(path, gravity=spec.gravity)
    m = len(cfg.joint_list())
    if model.n != m:
        raise ConfigError(
            where,
            "joint",
            m,
            f"{path.name} has {model.n} joints {list(model.joints.names)}: give one [[joint]] each",
        )
    for key in ("armature", "mount"):
        value = getattr(spec, key)
        if value and len(value) != m:
            raise ConfigError(where, f"arm.{key}", list(value), f"give {m} values, one per [[joint]]")
    theta_d = cfg.experiment.theta_d
    for i, (j, lo, hi) in enumerate(
        zip(cfg.joint_list(), model.joints.lower, model.joints.upper, strict=True)
    ):
        target = j.theta_d if j.theta_d is not None else theta_d
        if not lo <= target <= hi:
            raise ConfigError(
                where, f"joint[{i}].theta_d", target, f"{path.name} joint {model.joints.names[i]} allows "
                f"[{lo:.3f}, {hi:.3f}] rad",
            )  # fmt: skip
    armature = np.array(spec.armature if spec.armature else [3.24e-3] * m, dtype=float)
    if np.any(armature < 0):
        raise ConfigError(where, "arm.armature", list(spec.armature), "rotor inertias are >= 0 [kg m^2]")
    model.model.armature = armature
    return model, spec, np.array(spec.mount if spec.mount else [0.0] * m, dtype=float)


def build_arm_controller(
    cfg: Any,
    motors: Sequence[TorqueModel],
    tbgs: Callable[[float], TBG],
    segments: tuple[Segment, ...],
    fr: Sequence[FrictionCompensation | None] | None,
) -> ArmController:
    """The arm controller of an `[arm]` config, from hil.wiring.experiment.build_controller's dispatch (which
    gives the TBG cache, the segments and the friction feed-forward: the wiring is that layer's job)."""
    from hil import laws
    from hil.laws.control import Sampling

    model, _spec, mount = arm_model(cfg)
    entry = laws.get(cfg.controller.law, cfg.source, use="run")
    if not entry.fits("arm"):
        raise ConfigError(
            cfg.source, "controller.law", entry.name, "the arm needs a TBG law: 'linear' or 'super_twisting'"
        )
    if cfg.sequence is not None and cfg.sequence.starts:
        raise ConfigError(cfg.source, "sequence", "...", "the arm runs one move and hold: drop [sequence]")
    for seg in segments:
        tbgs(seg.tau_s)  # build before the loop
    dt = 1.0 / cfg.experiment.rate_hz
    sampling = Sampling(dt, "zoh") if cfg.controller.sampling == "zoh" else None
    margin = cfg.limits.feasibility_margin

    def feasibility(seg: Segment, e_i: np.ndarray, q_d: np.ndarray, voltage: np.ndarray) -> list[Feasibility]:
        return check_coupled(model, tbgs, seg.tau_s, e_i, q_d, motors, voltage, margin, fr)

    controller = ArmController(
        [j.name for j in cfg.joint_list()], model, segments, LawChoice(entry, cfg.law_params[entry.name]),
        tbgs, mount, sampling, fr, feasibility,
    )  # fmt: skip
    return controller
