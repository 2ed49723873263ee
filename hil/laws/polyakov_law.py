"""Polyakov's fixed-time ILF law (hil.laws.baselines.PolyakovILF) as a law for `run` (the paper's
Fig. 4(c) comparison) and a baseline of `compare` (Fig. 1). Its parameters live in `[polyakov]`; for `run`
its time scale is tuned once, before the loop (the entry's `prepare`), and it has no reference trajectory:
the loop's friction compensation sees e_ref = 0. hil.laws.builtins registers `ENTRY`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hil.errors import ConfigError, UserError
from hil.laws.baselines import PolyakovILF
from hil.laws.registry import LawContext, LawEntry, TuningPoint


@dataclass(frozen=True, slots=True)
class PolyakovConfig:
    """Polyakov's ILF law for law = "polyakov": base gains K, exponents mu0, mu_inf, decay rate alpha, and
    the time scale w that makes it a nominal `nominal_s` [s] law.

    tuning "first_start": w such that, on the double integrator (Euler, 1 ms, ||e|| < 1e-2), it settles
    in nominal_s from the first move's start, e = [q0 - theta_d, 0] with q0 the first [sequence] start
    (or `tune_from` = [e1, e2] if given); "bound": w such that Polyakov's settling-time bound equals
    nominal_s (far faster in practice and, for the pendulum, beyond the MX-28's torque and speed)."""

    K: tuple[float, float] = (2.0, 3.0)
    mu0: float = field(default=0.5, metadata={"lo": 0.0, "lo_open": True, "hi": 1.0})
    mu_inf: float = field(default=-0.5, metadata={"lo": -1.0, "lo_open": True, "hi": 0.0, "hi_open": True})
    alpha: float = field(default=1.0, metadata={"lo": 0.0, "lo_open": True})
    tuning: str = field(default="first_start", metadata={"choices": ("first_start", "bound")})
    nominal_s: float = field(default=3.0, metadata={"lo": 0.05, "hi": 600.0, "unit": "s"})
    tune_from: tuple[float, ...] = ()


class RegulationLaw:
    """A law without a reference trajectory behind the TBG laws' interface: its reference is the target
    itself (e_ref = 0, no feed-forward), so the loop's friction compensation regulates."""

    def __init__(self, law: PolyakovILF) -> None:
        self.law = law
        self._zero = np.zeros(2)

    def step(self, t: float, e: np.ndarray) -> float:
        return float(self.law.step(t, e))

    def reference(self, t: float) -> tuple[np.ndarray, float]:
        return self._zero, 0.0


@dataclass(frozen=True, slots=True)
class PolyakovTuning:
    """The Polyakov law used for law = "polyakov": its time scale w, how it was chosen, and what it does on
    the double integrator from the tuning point (settling time, Polyakov's bound)."""

    law: PolyakovILF
    w: float
    method: str
    x0: tuple[float, float] | None
    settling_time: float
    settling_bound: float

    def describe(self) -> str:
        how = (
            f"settles in {self.settling_time:.3f} s from e = [{self.x0[0]:.3f}, {self.x0[1]:.3f}] "
            "on the double integrator"
            if self.x0 is not None
            else "its settling-time bound is the nominal time"
        )
        return f"Polyakov ILF time scale w = {self.w:.4f} ({how}; bound {self.settling_bound:.3f} s)"


def base_law(p: PolyakovConfig) -> PolyakovILF:
    """The law at its base gains (time scale 1)."""
    return PolyakovILF(p.K, p.mu0, p.mu_inf, p.alpha)


def check(p: PolyakovConfig, point: TuningPoint) -> None:
    """The law must be constructible (K Hurwitz, alpha in range) and its tuning point known."""
    where = point.where
    try:
        base_law(p)
    except ValueError as exc:
        raise ConfigError(where, "polyakov", {"K": list(p.K), "alpha": p.alpha}, str(exc)) from None
    if p.tune_from and len(p.tune_from) != 2:
        raise ConfigError(
            where,
            "polyakov.tune_from",
            list(p.tune_from),
            "give [e1, e2] = [q0 - theta_d, dq0], or leave it out",
        )
    if p.tuning == "first_start" and not p.tune_from and point.e0 is None:
        raise ConfigError(
            where,
            "polyakov.tuning",
            p.tuning,
            "'first_start' needs [sequence] starts or polyakov.tune_from = [e1, e2]; or use tuning = 'bound'",
        )


def prepare(p: PolyakovConfig, point: TuningPoint) -> PolyakovTuning:
    """PolyakovILF from [polyakov], time-scaled to a nominal [polyakov] nominal_s (see PolyakovConfig).

    "bound": w = T_bound(1) / nominal_s (the bound scales as 1/w). "first_start": the batched search
    `point.tune` (hil.offline.tuning.tune) on the double integrator at the loop period, from
    `tune_from` or the first start's e."""
    base = base_law(p)
    if p.tuning == "bound":
        w = base.settling_bound / p.nominal_s  # the bound is for time scale 1 and scales as 1 / w
        return PolyakovTuning(base.time_scaled(w), w, "bound", None, math.nan, p.nominal_s)
    if p.tune_from:
        x0 = (float(p.tune_from[0]), float(p.tune_from[1]))
    else:
        assert point.e0 is not None  # checked by the config (`check`)
        x0 = point.e0
    assert point.tune is not None, "the wiring passes hil.offline.tuning.tune"
    try:
        tuned = point.tune([base], target=p.nominal_s, x0=x0, dt=point.dt, refinements=1)[0]
    except ValueError as exc:
        raise UserError(f"{point.where} [polyakov]: {exc}") from None
    law = tuned.law
    assert isinstance(law, PolyakovILF)
    bound = base.settling_bound / tuned.w
    return PolyakovTuning(law, tuned.w, "first_start", x0, tuned.settling_time, bound)


def _build(p: PolyakovConfig, ctx: LawContext) -> RegulationLaw:
    law = ctx.prepared.law if ctx.prepared is not None else base_law(p)
    return RegulationLaw(law.time_scaled(1.0))  # a fresh copy: no warm start leaks between segments


ENTRY = LawEntry(
    "polyakov",
    PolyakovConfig,
    _build,
    uses_tbg=False,
    section="polyakov",
    description="Polyakov's fixed-time ILF law (Fig. 4(c))",
    reference=True,
    prepare=prepare,
    check=check,
    time_scaled=base_law,
)
