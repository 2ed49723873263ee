"""The identification experiments: short legs of raw PWM duty (or torque off) on one joint, each cycle
through the run's supervisor (signals, missed reads, the fault table, the angle window and speed limit).

Why these legs (the model is drivers/motor_model.py with hil/models/pendulum.py: J ddq + b dq + c sign(dq) +
m g l sin(q - mount) = (k_t/R)(d V - k_e dq) while driven, the same without the right-hand side with the
bridge open):
- breakaway: duty steps from rest, bisected per direction, each step either moves the joint or not; the
  smallest torque that moves it (gravity at the step's start angle subtracted after the fit) is the
  stiction, which the controller's model does not have (reported, not used);
- prbs: a pseudo-random +-duty sequence around hanging: the fast mechanical pole (k_t k_e/R)/J, i.e. J;
- swing (both directions): driven up to the release angle, then torque off (the MX-28's bridge opens:
  no back-EMF braking, unlike Goal PWM 0, which shorts the winding): the free decay gives m g l / J, the
  joint's viscous damping b / J and the Coulomb level;
- ramps: slow triangular duty ramps 0 -> + -> - -> 0 at two slopes, turning where the joint reaches
  ramp_angle * release_angle from hanging (or at duty_max): the joint creeps through zero speed, sticks at
  every reversal and breaks away again, under a load (gravity) and a drive that both change along the
  ramp: the budget at rest and at low speed, and its dependence on the motor's and the load's torque,
  which the richer friction model needs (hil.identify.friction_fit);
- rotation: constant duties over the top in both directions (over the speed range the duty bound
  allows), ending in one more free swing: k_e (the driven damping), Coulomb and viscous friction, and
  gravity over the whole turn; the velocity check uses these long monotonic runs.

Torque is off between legs that ask for it (`TorqueServo.safe_stop`), re-armed by configure + enable.
Any StopRun (a signal, a limit, a fault) propagates to the caller, which runs the supervisor's safe stop.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from drivers.control_table import RAD_PER_TICK, RAD_S_PER_P2_VEL
from drivers.state import JointCommand, JointGroup
from hil.clock import Clock
from hil.config.schema import rng
from hil.runtime.outcome import ExitReason, StopRun
from hil.runtime.pacing import Pacer
from hil.runtime.supervisor import Supervisor

LSB = RAD_S_PER_P2_VEL
DutyPolicy = Callable[[float, float, float], float | None]  # (t since leg start, q, dq) -> duty or off
Until = Callable[[float, float, float], bool]


@dataclass(frozen=True, slots=True)
class SequenceSpec:
    """The experiment sequence's knobs (the CLI's --max-duty sets duty_max).

    duty_max: the largest |duty| any leg writes (also the servo's PWM Limit during identification);
    release_angle [rad]: how far from hanging the swings are released; swing_s [s]: each free decay;
    prbs_s [s], prbs_bit_s [s] and prbs_fraction (of duty_max); breakaway_steps per direction,
    breakaway_step_s [s] each, breakaway_max (duty, the bisection's upper end); leg_timeout_s [s]: a
    driven leg that does not reach its angle ends there."""

    duty_max: float = field(default=0.3, metadata=rng(lo=0.02, hi=1.0, unit="duty"))
    release_angle: float = field(default=1.0, metadata=rng(lo=0.2, hi=1.5, unit="rad"))
    swing_s: float = field(default=3.0, metadata=rng(lo=0.5, hi=20.0, unit="s"))
    prbs_s: float = field(default=2.0, metadata=rng(lo=0.0, hi=20.0, unit="s"))
    prbs_bit_s: float = field(default=0.02, metadata=rng(lo=0.002, hi=1.0, unit="s"))
    prbs_fraction: float = field(default=0.3, metadata=rng(lo=0.05, hi=1.0))
    breakaway_steps: int = field(default=7, metadata=rng(lo=0, hi=20))
    breakaway_step_s: float = field(default=0.4, metadata=rng(lo=0.05, hi=5.0, unit="s"))
    breakaway_max: float = field(default=0.08, metadata=rng(lo=0.005, hi=0.5, unit="duty"))
    leg_timeout_s: float = field(default=12.0, metadata=rng(lo=1.0, hi=60.0, unit="s"))
    ramp_rate: float = field(default=0.08, metadata=rng(lo=0.0, hi=1.0, unit="duty/s"))
    ramp_angle: float = field(default=0.4, metadata=rng(lo=0.1, hi=1.0))
    seed: int = 14


@dataclass(frozen=True, slots=True, eq=False)
class Trace:
    """One leg's record, arrays (n,) at the loop rate: t [s]; duty held over [t_k, t_k+1) (NaN: torque
    off, bridge open); theta [rad] the servo angle (Present Position, multi-turn); dtheta [rad/s]
    (Present Velocity as read); voltage [V]. `kind` names the experiment."""

    name: str
    kind: str
    t: np.ndarray
    duty: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    voltage: np.ndarray


@dataclass(frozen=True, slots=True)
class BreakawayStep:
    """One bisection step: the duty tried (signed), the angle at its start and at its end, the speed at its
    end (position change over its last 0.1 s, toward the duty) [rad/s], the supply, whether it moved."""

    duty: float
    theta0: float
    theta_end: float
    speed_end: float
    voltage: float
    moved: bool


@dataclass(frozen=True, slots=True, eq=False)
class SequenceRecord:
    """Everything the sequence measured: the legs in order, the breakaway steps, the rest angle at the
    start, and the servo (virtual or real) time it took [s]."""

    traces: tuple[Trace, ...]
    breakaway: tuple[BreakawayStep, ...]
    rest_angle: float
    duration: float


class DutyGroup(JointGroup, Protocol):
    """A joint group that also takes raw PWM duties (drivers.servo.TorqueServo.write_duty)."""

    def write_duty(self, duty: Sequence[float]) -> JointCommand: ...


class Rig:
    """One joint under the supervisor: paced cycles, limits per cycle, torque off / re-arm on demand."""

    def __init__(
        self,
        group: DutyGroup,
        sup: Supervisor,
        clock: Clock,
        rate_hz: float,
        mount: float,
        on_cycle: Callable[[int], None] | None = None,
    ) -> None:
        self.group = group
        self.sup = sup
        self.clock = clock
        self.pacer = Pacer(clock, rate_hz)
        self.mount = mount
        self.on_cycle = on_cycle or (lambda _n: None)
        self.cycles = 0
        self.armed = False
        self.t_start = math.nan

    def start(self) -> None:
        self.pacer.start()
        self.t_start = self.clock.now()

    def _arm(self) -> None:
        self.group.configure()  # the watchdog again: safe_stop cleared it
        self.sup.enable(self.group)  # Torque Enable 1 sent: the stop's confirmation matters from here
        self.armed = True

    def torque_off(self) -> None:
        if self.armed:
            report = self.group.safe_stop()
            self.armed = self.sup.armed = False
            if not report.confirmed:
                raise StopRun(
                    ExitReason.HARDWARE_ERROR, "torque off not confirmed: " + "; ".join(report.failures)
                )

    def leg(
        self, name: str, kind: str, duration: float, policy: DutyPolicy, until: Until | None = None
    ) -> Trace:
        """Cycle for `duration` [s] (or until `until` says so): read, check the limits, write the policy's
        duty (None: torque off). Limits are checked on the pendulum angle q = theta - mount."""
        rows: list[tuple[float, float, float, float, float]] = []
        monitor = self.sup.monitors[0]
        t0 = self.clock.now()
        while True:
            self.pacer.wait()
            t = self.clock.now()
            states = self.sup.admit(self.group)
            self.cycles += 1
            if states is None:  # a missed read: the servo holds the last command
                rows.append((t, rows[-1][1] if rows else math.nan, math.nan, math.nan, math.nan))
                continue
            th, dth = float(states.theta[0]), float(states.dtheta[0])
            q = th - self.mount
            violation = monitor.check(q, dth, t - t0, False)
            if violation is not None:
                raise StopRun(ExitReason.LIMIT, f"identify {name}: {violation.describe()}")
            rel = t - t0
            if rel >= duration or (until is not None and until(rel, q, dth)):
                break
            duty = policy(rel, q, dth)
            if duty is None:
                self.torque_off()
                written = math.nan
            else:
                if not self.armed:
                    self._arm()
                written = float(self.group.write_duty([duty]).telemetry["duty"][0])
            rows.append((t, written, th, dth, float(states.voltage[0])))
            self.on_cycle(self.cycles)
        a = np.array(rows, dtype=float).reshape(-1, 5)
        return Trace(name, kind, a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 4])


def _clip(d: float, spec: SequenceSpec) -> float:
    return max(-spec.duty_max, min(spec.duty_max, d))


def breakaway(rig: Rig, spec: SequenceSpec) -> tuple[list[Trace], list[BreakawayStep]]:
    """Per direction, bisect the duty that makes the joint leave rest within one step (moved: more than
    1.5 encoder ticks over the step: with the bridge driven, the back-EMF damping k_t k_e / R keeps the
    speed just past breakaway small, so a coarser threshold would bias the breakaway high); duty 0 (winding
    shorted, braking) between steps so that each starts from rest."""
    traces, steps = [], []
    hi0 = min(spec.breakaway_max, spec.duty_max)
    for sign in (1.0, -1.0):
        lo, hi = 0.0, hi0
        for i in range(spec.breakaway_steps):
            d = hi if i == 0 else 0.5 * (lo + hi)
            tr = rig.leg(f"breakaway {'+' if sign > 0 else '-'}{i}", "breakaway", spec.breakaway_step_s,
                         lambda _t, _q, _dq, d=sign * d: d)  # fmt: skip
            ok = np.isfinite(tr.theta)
            th, v = tr.theta[ok], tr.dtheta[ok]
            if not th.size:
                continue
            tail = max(0, th.size - 1 - round(0.1 / max(float(np.median(np.diff(tr.t))), 1e-6)))
            t_ok = tr.t[ok]
            speed_end = sign * float(th[-1] - th[tail]) / max(float(t_ok[-1] - t_ok[tail]), 1e-9)
            moved = sign * float(th[-1] - th[0]) > 1.5 * RAD_PER_TICK or float(np.max(np.abs(v))) >= 2 * LSB
            steps.append(
                BreakawayStep(sign * d, float(th[0]), float(th[-1]), speed_end, float(tr.voltage[0]), moved)
            )
            traces.append(tr)
            if moved:
                hi = d
            elif i == 0:
                break  # nothing moves it up to breakaway_max: no bracket
            else:
                lo = d
            traces.append(rig.leg("rest", "rest", 0.2, lambda _t, _q, _dq: 0.0))
    return traces, steps


def prbs(rig: Rig, spec: SequenceSpec) -> Trace:
    """+-prbs_fraction * duty_max, switching at random bit boundaries (seeded: reproducible)."""
    bits = max(1, math.ceil(spec.prbs_s / spec.prbs_bit_s))
    signs = np.where(np.random.default_rng(spec.seed).random(bits) < 0.5, -1.0, 1.0)
    amp = spec.prbs_fraction * spec.duty_max

    def policy(t: float, _q: float, _dq: float) -> float:
        return float(amp * signs[min(bits - 1, int(t / spec.prbs_bit_s))])

    return rig.leg("prbs", "prbs", spec.prbs_s, policy)


def swing(rig: Rig, spec: SequenceSpec, rest: float, sign: float) -> list[Trace]:
    """Drive toward rest + sign * release_angle (kept 0.3 rad inside the angle window), then torque off and
    record the free decay."""
    lo_w, hi_w = rig.sup.limits.angle_window
    target = min(hi_w - 0.3, max(lo_w + 0.3, rest + sign * spec.release_angle))
    drive = _clip(sign * 0.6 * spec.duty_max, spec)
    up = rig.leg(f"swing {'+' if sign > 0 else '-'} drive", "swing", spec.leg_timeout_s,
                 lambda _t, _q, _dq: drive, lambda _t, q, _dq: sign * (q - target) >= 0.0)  # fmt: skip
    free = rig.leg(f"swing {'+' if sign > 0 else '-'} free", "swing", spec.swing_s, lambda _t, _q, _dq: None)
    return [up, free]


RAMP_CREEP = 0.6  # [rad/s] a ramp holds its duty above this speed and backs off at three times it


def ramps(rig: Rig, spec: SequenceSpec, rest: float) -> list[Trace]:
    """Two triangular duty ramps (module docstring): a full cycle at ramp_rate and the positive half at
    3 ramp_rate, each turning at
    |q - rest| >= ramp_angle * release_angle (kept 0.3 rad inside the angle window) or at duty_max, and
    ending when the duty is back to 0 after its turns; duty 0 (braking) rest between them.

    Quasi-static by construction, whatever the servo's torque per duty: the duty ramps only while the
    joint creeps (|dq| < RAMP_CREEP), holds above that and backs off at ten times the rate above three times
    it (a breakaway through a Stribeck drop would otherwise fling it); a joint 0.3 rad past a turn ends
    the leg (duty 0 brakes it)."""
    lo_w, hi_w = rig.sup.limits.angle_window
    reach = spec.ramp_angle * spec.release_angle
    turn_hi, turn_lo = min(hi_w - 0.6, rest + reach), max(lo_w + 0.6, rest - reach)
    out = []
    # (rate, first direction, turns): a full 0 -> + -> - -> 0 cycle, then the faster half 0 -> + -> 0 (the
    # first ends with the joint on the negative side)
    for i, (rate, first, need) in enumerate(((spec.ramp_rate, 1.0, 2), (3.0 * spec.ramp_rate, 1.0, 1))):
        state = {"duty": 0.0, "slope": first * rate, "turns": 0, "t": 0.0}

        def policy(t: float, q: float, dq: float, st: dict = state, rate: float = rate) -> float:
            dt, st["t"] = t - st["t"], t
            toward = dq * math.copysign(1.0, st["slope"])
            if toward >= 3.0 * RAMP_CREEP:
                st["duty"] -= math.copysign(10.0 * rate * dt, st["slope"])
            elif abs(dq) < RAMP_CREEP:
                st["duty"] += st["slope"] * dt
            up, d = st["slope"] > 0, st["duty"]
            if (up and (q >= turn_hi or d >= spec.duty_max)) or (
                not up and (q <= turn_lo or d <= -spec.duty_max)
            ):
                st["slope"], st["turns"] = -st["slope"], st["turns"] + 1
            st["duty"] = _clip(st["duty"], spec)
            return st["duty"]

        def done(_t: float, q: float, _dq: float, st: dict = state, need: int = need) -> bool:
            past = q > turn_hi + 0.3 or q < turn_lo - 0.3
            back = st["turns"] == need and st["duty"] * st["slope"] >= 0.0  # back through duty 0
            return past or back

        out.append(rig.leg(f"ramp {i + 1}", "ramp", 2.0 * spec.leg_timeout_s, policy, done))
        out.append(rig.leg("rest", "rest", 0.3, lambda _t, _q, _dq: 0.0))
    return out


def rotations(rig: Rig, spec: SequenceSpec, rest: float) -> list[Trace]:
    """Over the top and back at duty_max, then once more at 0.65 duty_max ending one turn on, released
    about release_angle short of hanging (a last free decay). Turn-around angles keep 0.6 rad inside
    the angle window."""
    lo_w, hi_w = rig.sup.limits.angle_window
    hi = min(hi_w - 0.6, rest + 2.0 * math.pi + 0.8)
    lo = max(lo_w + 0.6, rest - 0.8)
    end = min(hi, rest + 2.0 * math.pi - spec.release_angle)
    legs = [
        ("rotation +", spec.duty_max, hi),
        ("rotation -", -spec.duty_max, lo),
        ("rotation slow", 0.65 * spec.duty_max, end),
    ]
    out = []
    for name, duty, stop_at in legs:
        sign = math.copysign(1.0, duty)
        out.append(rig.leg(name, "rotation", spec.leg_timeout_s, lambda _t, _q, _dq, d=duty: d,
                           lambda _t, q, _dq, a=stop_at, s=sign: s * (q - a) >= 0.0))  # fmt: skip
    out.append(rig.leg("rotation free", "swing", spec.swing_s, lambda _t, _q, _dq: None))
    return out


def run_sequence(rig: Rig, spec: SequenceSpec) -> SequenceRecord:
    """The whole sequence (module docstring), torque off at the end. StopRun propagates."""
    rig.start()
    first = rig.leg("rest", "rest", 0.3, lambda _t, _q, _dq: None)
    ok = np.isfinite(first.theta)
    if not ok.any():
        raise StopRun(ExitReason.COMM_LOST, "no valid state read from the servo")
    rest = float(np.median(first.theta[ok])) - rig.mount
    traces: list[Trace] = [first]
    b_traces, steps = breakaway(rig, spec)
    traces += b_traces
    if spec.prbs_s > 0:
        traces.append(prbs(rig, spec))
        traces.append(rig.leg("rest", "rest", 0.3, lambda _t, _q, _dq: None))
    if spec.ramp_rate > 0:
        traces += ramps(rig, spec, rest)
    for sign in (1.0, -1.0):
        traces += swing(rig, spec, rest, sign)
    traces += rotations(rig, spec, rest)
    rig.torque_off()
    return SequenceRecord(tuple(traces), tuple(steps), rest + rig.mount, rig.clock.now() - rig.t_start)
