"""The built-in laws, registered on import of `hil.laws`: the paper's Theorem 3.2 (10), Theorem 3.3 (12)
and Lemma 3.1 (7), and the finite/fixed-time baselines of Sec. IV.A.1 (Fig. 1) that `compare` tunes by
their time scale. Polyakov's implicit-Lyapunov law, which `run` also drives, is defined in
hil.laws.polyakov_law and registered here, in Fig. 1's order.

The baselines' parameters live in no config table (section ""): compare uses their base gains (the
defaults below, those of the law classes) and scales them to the target settling time.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hil.laws import polyakov_law
from hil.laws.baselines import BhatBernstein, ContinuousTwisting, PolyakovExplicit, Twisting, Zuo
from hil.laws.control import Law, TBGLemma, TBGLinear, TBGSuperTwisting, check_hurwitz, gains_from_poles
from hil.laws.registry import LawContext, LawEntry, register

# -- the paper's laws -------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class LinearParams:
    """Theorem 3.2, (10): tracking gains K_f (A - B K_f Hurwitz); default: poles -1..-n (the paper's
    K_f = [2, 3] for n = 2). k_i > 0 adds the integral z' = k_i eps_1 ([k_i, K_f] Hurwitz), frozen past
    t_f inside hold_band (hil.laws.control.TBGLinear; 0 = off, the paper's (10))."""

    K_f: tuple[float, ...] | None = None
    k_i: float = field(default=0.0, metadata={"lo": 0.0})
    hold_band: float = field(default=0.0, metadata={"lo": 0.0, "unit": "rad"})


@dataclass(frozen=True, slots=True)
class SuperTwistingParams:
    """Theorem 3.3, (12): gains k1, k2 and the sliding surface K_fr (n - 1 entries, the reduced chain (16)
    Hurwitz); default K_fr: poles -2..-n (the paper's (6, 5) for n = 3)."""

    k1: float = field(default=5.0, metadata={"lo": 0.0, "lo_open": True})
    k2: float = field(default=3.0, metadata={"lo": 0.0, "lo_open": True})
    K_fr: tuple[float, ...] | None = None
    hold_band: float = field(default=0.0, metadata={"lo": 0.0, "unit": "rad"})  # 0 = off (the paper's (12))
    K_hold: tuple[float, ...] | None = None  # the hold's Theorem 3.2 regulation (default: poles -1..-n)
    schedule_floor: float = field(default=1.0, metadata={"lo": 0.0, "lo_open": True, "hi": 1.0})  # 1 = off


@dataclass(frozen=True, slots=True)
class LemmaParams:
    """Lemma 3.1, (7): the regulation gains K_f it switches to near t_f (default: poles -1..-n)."""

    K_f: tuple[float, ...] | None = None


def default_K_f(n: int, K_f: tuple[float, ...] | None) -> np.ndarray:
    """K_f as given, or the gains of poles -1..-n."""
    if K_f is None:
        return gains_from_poles(-np.arange(1.0, n + 1))
    return check_hurwitz(K_f, "K_f")


def _build_linear(p: LinearParams, ctx: LawContext) -> Law:
    assert ctx.tbg is not None
    return TBGLinear(ctx.tbg, default_K_f(ctx.n, p.K_f), ctx.e_i, ctx.sampling, p.k_i, p.hold_band)


def _build_super_twisting(p: SuperTwistingParams, ctx: LawContext) -> Law:
    assert ctx.tbg is not None
    n = ctx.n
    K_fr = p.K_fr if p.K_fr is not None else gains_from_poles(-np.arange(2.0, n + 1))
    K_hold = default_K_f(n, p.K_hold) if p.hold_band > 0 else None
    return TBGSuperTwisting(
        ctx.tbg, p.k1, p.k2, K_fr, ctx.e_i, ctx.sampling, p.hold_band, K_hold, p.schedule_floor
    )


def _build_lemma(p: LemmaParams, ctx: LawContext) -> Law:
    assert ctx.tbg is not None
    return TBGLemma(ctx.tbg, default_K_f(ctx.n, p.K_f))


LINEAR = register(
    LawEntry(
        "linear",
        LinearParams,
        _build_linear,
        description="Theorem 3.2, (10)",
        reference=True,
        anti_windup=True,  # the integral k_i (off by default) stops integrating outward when saturated
    )
)
SUPER_TWISTING = register(
    LawEntry(
        "super_twisting",
        SuperTwistingParams,
        _build_super_twisting,
        description="Theorem 3.3, (12)",
        reference=True,
        anti_windup=True,
    )
)
LEMMA = register(
    LawEntry("lemma", LemmaParams, _build_lemma, description="Lemma 3.1, (7), regulation near t_f")
)

# -- the baselines of Fig. 1 (hil.laws.baselines) ----------------------------------------------------


@dataclass(frozen=True, slots=True)
class TwistingParams:
    """Levant's twisting controller: u = -r1 sign(x1) - r2 sign(x2), r1 > r2 > 0."""

    r1: float = 1.0
    r2: float = 0.5


@dataclass(frozen=True, slots=True)
class ContinuousTwistingParams:
    """Torres-Gonzalez et al.'s continuous twisting algorithm: gains k1..k4."""

    k1: float = 7.0
    k2: float = 5.0
    k3: float = 2.3
    k4: float = 1.1


@dataclass(frozen=True, slots=True)
class BhatBernsteinParams:
    """Bhat and Bernstein's bounded finite-time law: exponent a in (0, 1), gain c."""

    a: float = 0.5
    c: float = 1.0


@dataclass(frozen=True, slots=True)
class PolyakovExplicitParams:
    """Polyakov's explicit fixed-time law: gains a1, b1, a2, b2 and the boundary layer delta."""

    a1: float = 1.0
    b1: float = 1.0
    a2: float = 1.0
    b2: float = 1.0
    delta: float = 0.1


@dataclass(frozen=True, slots=True)
class ZuoParams:
    """Zuo's fixed-time terminal sliding mode law (hil.laws.baselines.zuo)."""

    alpha1: float = 1.0
    beta1: float = 1.0
    alpha2: float = 1.0
    beta2: float = 1.0
    r1: float = 5.0 / 3.0
    r2: float = 5.0 / 7.0
    rho1: float = 5.0 / 3.0
    rho2: float = 3.0 / 5.0
    b: float = 0.0
    phi: float = 1e-3


def _baseline(name: str, params: type, cls: Callable[..., Any], description: str) -> LawEntry:
    """A baseline's entry: the law at its base gains, on the double integrator's batch (..., 2)."""

    def base(p: Any) -> Any:
        return cls(**{f.name: getattr(p, f.name) for f in dataclasses.fields(p)})

    def build(p: Any, ctx: LawContext) -> Law:
        return base(p)

    return register(
        LawEntry(name, params, build, uses_tbg=False, section="", description=description, time_scaled=base)
    )


# registration order = compare's column order (Fig. 1's legend)
_baseline("twisting", TwistingParams, Twisting, "Levant's twisting controller")
_baseline("continuous_twisting", ContinuousTwistingParams, ContinuousTwisting, "continuous twisting")
_baseline("bhat_bernstein", BhatBernsteinParams, BhatBernstein, "Bhat-Bernstein bounded finite-time law")
POLYAKOV = register(polyakov_law.ENTRY)  # run's comparison law (Fig. 4(c)) and Fig. 1's baseline
_baseline("polyakov_explicit", PolyakovExplicitParams, PolyakovExplicit, "Polyakov's explicit fixed-time law")
_baseline("zuo", ZuoParams, Zuo, "Zuo's fixed-time terminal sliding mode law")
