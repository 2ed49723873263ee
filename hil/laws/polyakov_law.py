"""Polyakov's fixed-time ILF law (hil.laws.baselines.PolyakovILF) as a registered law for `run`: the paper's
Fig. 4(c) comparison. Its parameters live in `[polyakov]`; its time scale is tuned once, before the loop
(by hil.wiring.experiment), and it has no reference trajectory: the loop's friction compensation sees e_ref
= 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hil.config.schema import rng
from hil.laws.baselines import PolyakovILF
from hil.laws.registry import LawContext, LawEntry, register


@dataclass(frozen=True, slots=True)
class PolyakovConfig:
    """Polyakov's ILF law for law = "polyakov": base gains K, exponents mu0, mu_inf, decay rate alpha, and
    the time scale w that makes it a nominal `nominal_s` [s] law.

    tuning "first_start": w such that, on the double integrator (Euler, 1 ms, ||e|| < 1e-2), it settles
    in nominal_s from the first move's start, e = [q0 - theta_d, 0] with q0 the first [sequence] start
    (or `tune_from` = [e1, e2] if given); "bound": w such that Polyakov's settling-time bound equals
    nominal_s (far faster in practice and, for the pendulum, beyond the MX-28's torque and speed)."""

    K: tuple[float, float] = (2.0, 3.0)
    mu0: float = field(default=0.5, metadata=rng(lo=0.0, lo_open=True, hi=1.0))
    mu_inf: float = field(default=-0.5, metadata=rng(lo=-1.0, lo_open=True, hi=0.0, hi_open=True))
    alpha: float = field(default=1.0, metadata=rng(lo=0.0, lo_open=True))
    tuning: str = field(default="first_start", metadata=rng(choices=("first_start", "bound")))
    nominal_s: float = field(default=3.0, metadata=rng(lo=0.05, hi=600.0, unit="s"))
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


def _build(p: PolyakovConfig, ctx: LawContext) -> RegulationLaw:
    law = ctx.prepared.law if ctx.prepared is not None else PolyakovILF(p.K, p.mu0, p.mu_inf, p.alpha)
    return RegulationLaw(law.time_scaled(1.0))  # a fresh copy: no warm start leaks between segments


POLYAKOV = register(
    LawEntry(
        "polyakov",
        PolyakovConfig,
        _build,
        uses_tbg=False,
        section="polyakov",
        description="Polyakov's fixed-time ILF law (Fig. 4(c))",
    )
)
