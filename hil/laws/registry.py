"""The law registry: name -> parameter dataclass -> builder, shared by `run`, `simulate`, `compare` and the
offline arm (`arm simulate`).

A law is anything with `step(t, e) -> u` on arrays (..., n) (hil.laws.control.Law). A new law is one
module plus one `register(LawEntry(...))`: its parameters are read from the keys of `[controller]`
(section "controller") or from a table of its own, validated by hil.config.schema against its dataclass,
and its builder gets the parameters and a `LawContext`. What else a law can do is declared in its entry,
never looked up on the built object:

- `reference`: the law has `reference(t) -> (e_ref, u_ff)` (Lemma 3.1, (8)-(9): H(t) e_i and
  K_t(t) e_i), which the loop records and its friction feed-forward follows;
- `anti_windup`: the law has a `windup` attribute the loop sets while the actuator saturates;
- `prepare(params, TuningPoint) -> prepared`: tuning before the loop (passed to the builder as
  `LawContext.prepared`; it has `describe() -> str` for the run's notes);
- `check(params, TuningPoint)`: config-time checks beyond the dataclass's ranges (raise ConfigError);
- `time_scaled(params) -> law`: a homogeneous law with `time_scaled(w)`, `gains()`, `name`, `label`:
  compare tunes it to the target settling time by its time scale (hil.offline.tuning).

Which command a law fits follows from these (`LawEntry.fits`). This module registers no law: importing
the package `hil.laws` registers the built-ins (hil.laws.builtins, hil.laws.polyakov_law).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from hil.errors import ConfigError
from hil.laws.control import Law, Sampling
from hil.laws.tbg import TBG

# what each use needs of a law (LawEntry.fits)
USES: dict[str, str] = {
    "run": "follows a TBG, or is tuned before the loop",
    "simulate": "follows a TBG, or has a reference",
    "compare": "follows a TBG",
    "baseline": "is time-scalable",
    "arm": "follows a TBG",
}


@dataclass(frozen=True, slots=True)
class LawContext:
    """What a builder gets besides its parameters: the chain order n, the TBG already placed at t_i
    (None for a law that uses none), the initial error e_i ((n,), or a batch (..., n)) it starts from, the
    sampling of the discrete-time plant (hil.laws.control.Sampling, or None: the continuous law sampled
    naively) and what the entry's `prepare` computed once before the loop (Polyakov's tuned law)."""

    n: int
    tbg: TBG | None
    e_i: np.ndarray
    sampling: Sampling | None = None
    prepared: Any = None


@dataclass(frozen=True, slots=True)
class TuningPoint:
    """What a law's `prepare` and `check` get: the error e = [q0 - theta_d, dq0] at the first move's start
    (None: the config has no [sequence] start), the loop period dt [s], the config's name for messages,
    and the batched time-scale search (hil.offline.tuning.tune; given by the wiring, None at config
    time: the laws sit below the offline simulations)."""

    e0: tuple[float, float] | None
    dt: float
    where: str
    tune: Callable[..., Any] | None = None


@dataclass(frozen=True, slots=True)
class LawEntry:
    """One law: its name, parameter dataclass, builder, whether it follows a TBG reference, where its
    parameters live in a config (`section`: "controller" = keys of [controller], "" = none (defaults),
    else a table of its own), and its optional capabilities (module docstring)."""

    name: str
    params: type
    build: Callable[[Any, LawContext], Law]
    uses_tbg: bool = True
    section: str = "controller"
    description: str = ""
    reference: bool = False
    anti_windup: bool = False
    prepare: Callable[[Any, TuningPoint], Any] | None = None
    check: Callable[[Any, TuningPoint], None] | None = None
    time_scaled: Callable[[Any], Any] | None = None

    def fits(self, use: str) -> bool:
        """Whether the law can serve `use` (a key of USES)."""
        if use == "run":
            return self.uses_tbg or self.prepare is not None
        if use == "simulate":
            return self.uses_tbg or self.reference
        if use in ("compare", "arm"):
            return self.uses_tbg
        if use == "baseline":
            return self.time_scaled is not None
        raise ValueError(f"unknown use {use!r}; one of {', '.join(USES)}")

    @property
    def label(self) -> str:
        """The short name for plots: the description up to its first comma ("Theorem 3.2")."""
        return self.description.split(",", 1)[0] if self.description else self.name


LAWS: dict[str, LawEntry] = {}


def register(entry: LawEntry) -> LawEntry:
    """Add (or replace) a law; returns it, so a module can keep a reference."""
    LAWS[entry.name] = entry
    return entry


def unregister(name: str) -> None:
    LAWS.pop(name, None)


def names(use: str | None = None) -> list[str]:
    """The registered laws (in registration order) that fit `use` (all for None)."""
    return [n for n, e in LAWS.items() if use is None or e.fits(use)]


def get(name: str, where: str = "<config>", key: str = "controller.law", use: str | None = None) -> LawEntry:
    """The registered law `name` (fitting `use`, if given), or a ConfigError listing those that do."""
    entry = LAWS.get(name)
    if entry is not None and (use is None or entry.fits(use)):
        return entry
    listed = "use one of " + ", ".join(map(repr, sorted(names(use))))
    if entry is not None:
        listed = f"law {name!r} does not fit here (this needs a law that {USES[use or '']}); " + listed
    raise ConfigError(where, key, name, listed) from None


def law_sections() -> dict[str, list[LawEntry]]:
    """Registered laws by the section their parameters live in (none for section "")."""
    out: dict[str, list[LawEntry]] = {}
    for entry in LAWS.values():
        if entry.section:
            out.setdefault(entry.section, []).append(entry)
    return out


def default_params(entry: LawEntry) -> Any:
    """The entry's parameters at their defaults (a law whose parameters no config sets)."""
    return entry.params()


__all__ = [
    "LAWS",
    "USES",
    "LawContext",
    "LawEntry",
    "TuningPoint",
    "default_params",
    "get",
    "law_sections",
    "names",
    "register",
    "unregister",
]
