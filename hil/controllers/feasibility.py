"""Safety limits checked every cycle, the torque clamp, and the feasibility check before arming.

Limits (from `[limits]`): an angle window and a speed limit on the pendulum, a torque clamp at the
servo's capability, a bound on how long the clamp may stay active, and a maximum run time. The
per-cycle checks are scalar and allocation-free (they run at 1 kHz).

Feasibility: before torque goes on, the planned TBG reference e(t) = H(t) e_i with feed-forward
v(t) = K_t(t) e_i (Lemma 3.1, eq. (8)-(9)) is pushed through the computed torque (paper (27)) and the
joint's own torque model (hil.wiring.servo_models: in PWM mode the motor model's duty, in current mode
Current Limit and the supply bound); the peak normalized command must stay within `feasibility_margin`
at the joint's measured supply voltage. Otherwise the smallest feasible tau_s is found by bisection.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from hil.config.app import LimitsConfig
from hil.models.pendulum import PendulumParams, computed_torque


class TorqueModel(Protocol):
    """What the feasibility check needs from a joint's torque path: drivers.motor_model.MotorModel (PWM) or
    drivers.actuation.CurrentCapability (current mode); |duty| <= 1 is within the servo's limits."""

    def duty_for_torque(self, tau: float, omega: float, voltage: float) -> float: ...

    def torque_for_duty(self, duty: float, omega: float, voltage: float) -> float: ...


@dataclass(frozen=True, slots=True)
class LimitViolation:
    """Which limit was crossed, by what value, against which bound (units in `unit`)."""

    limit: str
    value: float
    bound: float
    unit: str

    def describe(self) -> str:
        return f"{self.limit} limit: {self.value:.4g} {self.unit} beyond {self.bound:.4g} {self.unit}"


def stall_torque(motor: TorqueModel, voltage: float, duty_limit: float = 1.0) -> float:
    """The servo's torque capability at rest [N m] at `voltage` and the PWM limit (as a duty)."""
    return abs(motor.torque_for_duty(duty_limit, 0.0, voltage))


def clamp_torque(tau: float, tau_max: float) -> tuple[float, bool]:
    """Clamp the demand to +-tau_max; returns (torque, clamped)."""
    if tau > tau_max:
        return tau_max, True
    if tau < -tau_max:
        return -tau_max, True
    return tau, False


class LimitMonitor:
    """Per-cycle limit checks. `check` returns None, or the first violated limit."""

    def __init__(self, limits: LimitsConfig, period: float) -> None:
        self.q_lo, self.q_hi = limits.angle_window
        self.speed_max = limits.speed_max
        self.max_run_s = limits.max_run_s
        self.clamp_trip_s = limits.torque_clamp_trip_s
        self.period = period
        self._clamped_s = 0.0

    def check(self, q: float, dq: float, run_time: float, clamped: bool) -> LimitViolation | None:
        if not self.q_lo <= q <= self.q_hi:
            bound = self.q_lo if q < self.q_lo else self.q_hi
            return LimitViolation("angle", q, bound, "rad")
        if abs(dq) > self.speed_max:
            return LimitViolation("speed", abs(dq), self.speed_max, "rad/s")
        if run_time > self.max_run_s:
            return LimitViolation("max run time", run_time, self.max_run_s, "s")
        self._clamped_s = self._clamped_s + self.period if clamped else 0.0
        if self._clamped_s > self.clamp_trip_s:
            return LimitViolation("torque clamp duration", self._clamped_s, self.clamp_trip_s, "s")
        return None


@dataclass(frozen=True, slots=True)
class Feasibility:
    """The planned reference's demand against the servo's capability.

    peak_torque [N m] and peak_duty [1] along the reference; capability [N m] at rest at `voltage`;
    feasible: peak_duty <= margin; min_tau_s: the smallest feasible tau_s (None if even a very slow
    move is infeasible, e.g. the model's gravity torque alone exceeds the servo's capability).
    """

    tau_s: float
    peak_torque: float
    peak_duty: float
    capability: float
    voltage: float
    margin: float
    feasible: bool
    min_tau_s: float | None

    def as_dict(self) -> dict[str, Any]:
        return {name: getattr(self, name) for name in self.__slots__}


def reference_demand(
    tbg: Any,
    e_i: np.ndarray,
    theta_d: float,
    model: PendulumParams,
    motor: TorqueModel,
    voltage: float,
    samples: int = 801,
    friction: Any = None,
) -> tuple[float, float]:
    """(peak |tau| [N m], peak |duty|) of the reference H(t) e_i, K_t(t) e_i over [t_i, t_f], through the
    same model the loop uses: computed torque (27), plus the friction feed-forward `friction`
    (hil.models.pendulum.FrictionCompensation, evaluated on the reference: dq = dq_ref, e1 = e1_ref), then the
    motor model's duty with the back-EMF at the reference speed."""
    t = np.linspace(tbg.t_i, tbg.t_f, samples)
    e_ref, u_ff = tbg.reference(
        t, e_i
    )  # float arrays (samples, n) and (samples,): hil.laws.tbg.TBG.reference
    q, dq = theta_d + e_ref[:, 0], e_ref[:, 1]
    tau = computed_torque(model, q, dq, u_ff)
    if friction is not None:
        load = tau - model.inertia * u_ff  # b dq + m g l sin q: the load-dependent budget's tau_e = -load
        tau = tau + np.array(
            [
                friction.torque(float(w), float(e1), float(w), float(v), float(t), -float(ld))
                for w, e1, v, t, ld in zip(dq, e_ref[:, 0], u_ff, tau, load, strict=True)
            ]
        )
    duty = np.array(
        [motor.duty_for_torque(float(a), float(w), voltage) for a, w in zip(tau, dq, strict=True)]
    )
    return float(np.max(np.abs(tau))), float(np.max(np.abs(duty)))


MIN_TAU_S = 0.05  # [s] the smallest tau_s a config accepts (experiment.tau_s)


def grid_minimum(ok: Callable[[float], bool], lo: float, hi: float) -> float:
    """The smallest k / 100 [s] with ok(k / 100), given ok(hi), not ok(lo) and ok monotone (false below
    some tau_s, true above): a bisection over the 0.01 s grid points themselves, so the grid point below
    the answer is infeasible (a bisection in seconds stopped at a tolerance can end one point too high)."""
    # k_lo / 100 <= lo: infeasible; k_hi / 100 > hi, past any float rounding of hi * 100: feasible
    k_lo, k_hi = math.floor(lo * 100.0), math.ceil(hi * 100.0) + 1
    while k_hi - k_lo > 1:
        mid = (k_lo + k_hi) // 2
        if ok(mid / 100.0):
            k_hi = mid
        else:
            k_lo = mid
    return k_hi / 100.0


def smallest_feasible_tau_s(ok: Callable[[float], bool], tau_s: float, feasible: bool) -> float | None:
    """The smallest feasible tau_s on the 0.01 s grid (None: none up to 600 s), given whether tau_s itself
    is: a feasible and an infeasible settling time are bracketed (doubling from tau_s, up to 600 s), then
    `grid_minimum`. `ok` must be monotone in tau_s (the demand falls as tau_s grows)."""
    lo, hi = (MIN_TAU_S, tau_s) if feasible else (tau_s, math.inf)
    if feasible and ok(MIN_TAU_S):
        return MIN_TAU_S
    if not feasible:
        probe = tau_s
        while probe < 600.0:
            probe *= 2.0
            if ok(probe):
                hi = probe
                break
            lo = probe
    return grid_minimum(ok, lo, hi) if math.isfinite(hi) else None


def check_feasibility(
    make_tbg: Callable[[float], Any],
    tau_s: float,
    e_i: np.ndarray,
    theta_d: float,
    model: PendulumParams,
    motor: TorqueModel,
    voltage: float,
    margin: float,
    duty_limit: float = 1.0,
    friction: Any = None,
) -> Feasibility:
    """Feasibility of the move from e_i in tau_s (make_tbg(tau_s) -> a TBG starting at 0), and the smallest
    feasible tau_s on the 0.01 s grid whether or not tau_s itself is (`smallest_feasible_tau_s`: the demand
    falls as tau_s grows, every derivative of the reference scaling with a negative power of tau_s)."""
    allowed = margin * duty_limit

    def ok(ts: float) -> bool:
        return (
            reference_demand(make_tbg(ts), e_i, theta_d, model, motor, voltage, friction=friction)[1]
            <= allowed
        )

    peak_tau, peak_duty = reference_demand(
        make_tbg(tau_s), e_i, theta_d, model, motor, voltage, friction=friction
    )
    feasible = peak_duty <= allowed
    return Feasibility(
        tau_s=tau_s,
        peak_torque=peak_tau,
        peak_duty=peak_duty,
        capability=stall_torque(motor, voltage, duty_limit),
        voltage=voltage,
        margin=margin,
        feasible=feasible,
        min_tau_s=smallest_feasible_tau_s(ok, tau_s, feasible),
    )


def infeasible_text(feas: Feasibility, what: str, seg_tau_s: float, none_hint: str) -> str:
    """One line for a refused plan: `what` (the move, with its joint), its demand against the limit, and
    the smallest feasible tau_s (or `none_hint` when no tau_s up to 600 s is feasible)."""
    need = f"{feas.min_tau_s:.2f} s" if feas.min_tau_s is not None else none_hint
    return (
        f"{what} in tau_s = {seg_tau_s:g} s needs {feas.peak_duty * 100:.1f} % duty (peak "
        f"{feas.peak_torque:.3f} N m of {feas.capability:.2f} N m) but the limit is "
        f"{feas.margin * 100:.0f} % at {feas.voltage:.1f} V; smallest feasible tau_s: {need}"
    )
