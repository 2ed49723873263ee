"""The law registry: name -> parameter dataclass -> builder, shared by `run`, `simulate` and `compare`.

A law is anything with `step(t, e) -> u` on arrays (..., n) (hil.laws.control); a TBG law also has
`reference(t) -> (H(t) e_i, K_t(t) e_i)` (Lemma 3.1, (8)-(9)). A new law is one module plus one
`register(LawEntry(...))`: its parameters are read from the keys of `[controller]` (section
"controller") or from a table of its own, validated by hil.config.schema against its dataclass, and its
builder
gets the parameters and a `LawContext`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from hil.errors import ConfigError
from hil.laws.control import Sampling, TBGLemma, TBGLinear, TBGSuperTwisting, check_hurwitz, gains_from_poles
from hil.laws.tbg import TBG


class Law(Protocol):
    """u = step(t, e) on e of shape (..., n)."""

    def step(self, t: float, e: np.ndarray) -> Any: ...


@dataclass(frozen=True, slots=True)
class LawContext:
    """What a builder gets besides its parameters: the chain order n, the TBG already placed at t_i
    (None for a law that uses none), the initial error e_i (n,) it starts from, the sampling of the
    discrete-time plant (hil.laws.control.Sampling, or None: the continuous law sampled naively) and
    whatever the experiment computed once before the loop (Polyakov's tuned law, hil.wiring.experiment)."""

    n: int
    tbg: TBG | None
    e_i: np.ndarray
    sampling: Sampling | None = None
    prepared: Any = None


@dataclass(frozen=True, slots=True)
class LawEntry:
    """One law: its name, parameter dataclass, builder, whether it follows a TBG reference, and where
    its parameters live in a config (`section`: "controller" = keys of [controller], else a table)."""

    name: str
    params: type
    build: Callable[[Any, LawContext], Law]
    uses_tbg: bool = True
    section: str = "controller"
    description: str = ""


LAWS: dict[str, LawEntry] = {}


def register(entry: LawEntry) -> LawEntry:
    """Add (or replace) a law; returns it, so a module can keep a reference."""
    LAWS[entry.name] = entry
    return entry


def unregister(name: str) -> None:
    LAWS.pop(name, None)


def get(name: str, where: str = "<config>", key: str = "controller.law") -> LawEntry:
    """The registered law `name`, or a ConfigError listing the registered ones."""
    try:
        return LAWS[name]
    except KeyError:
        raise ConfigError(where, key, name, "use one of " + ", ".join(map(repr, sorted(LAWS)))) from None


def law_sections() -> dict[str, list[LawEntry]]:
    """Registered laws by the section their parameters live in."""
    out: dict[str, list[LawEntry]] = {}
    for entry in LAWS.values():
        out.setdefault(entry.section, []).append(entry)
    return out


# -- the paper's laws -------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class LinearParams:
    """Theorem 3.2, (10): tracking gains K_f (A - B K_f Hurwitz); default: poles -1..-n (the paper's
    K_f = [2, 3] for n = 2)."""

    K_f: tuple[float, ...] | None = None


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


def default_K_f(n: int, K_f: tuple[float, ...] | None) -> np.ndarray:
    """K_f as given, or the gains of poles -1..-n."""
    if K_f is None:
        return gains_from_poles(-np.arange(1.0, n + 1))
    return check_hurwitz(K_f, "K_f")


def _build_linear(p: LinearParams, ctx: LawContext) -> Law:
    assert ctx.tbg is not None
    return TBGLinear(ctx.tbg, default_K_f(ctx.n, p.K_f), ctx.e_i, ctx.sampling)


def _build_super_twisting(p: SuperTwistingParams, ctx: LawContext) -> Law:
    assert ctx.tbg is not None
    n = ctx.n
    K_fr = p.K_fr if p.K_fr is not None else gains_from_poles(-np.arange(2.0, n + 1))
    K_hold = default_K_f(n, p.K_hold) if p.hold_band > 0 else None
    return TBGSuperTwisting(
        ctx.tbg, p.k1, p.k2, K_fr, ctx.e_i, ctx.sampling, p.hold_band, K_hold, p.schedule_floor
    )


def _build_lemma(p: LinearParams, ctx: LawContext) -> Law:
    assert ctx.tbg is not None
    return TBGLemma(ctx.tbg, default_K_f(ctx.n, p.K_f))


register(LawEntry("linear", LinearParams, _build_linear, description="Theorem 3.2, (10)"))
register(
    LawEntry("super_twisting", SuperTwistingParams, _build_super_twisting, description="Theorem 3.3, (12)")
)
register(LawEntry("lemma", LinearParams, _build_lemma, description="Lemma 3.1, (7), regulation near t_f"))
