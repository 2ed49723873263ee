"""One config vocabulary for run, simulate and compare: the `[tbg]` table and the `[controller]` table's
law keys, read by one validator (hil.config.schema.from_mapping against the registered laws of
hil.laws.registry).

`[tbg]`: kind = "poly" (Prop. 3.4, degree 2n+1) or "optimal" (Prop. 3.5 with degree S >= 2n+1 and the
weights Q (the diagonal of Q) and R of its cost (21)). `[controller]`: `law`, the keys of the command
(e.g. run's friction_compensation), and the parameters of every law whose parameters live in
[controller] (K_f, k1, k2, K_fr, ...); a law with a table of its own (polyakov) reads that table.
Keys of v1 that moved get a message naming their new place.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hil import laws
from hil.config.schema import from_mapping, rng
from hil.errors import ConfigError
from hil.laws.tbg import TBG, tbg_optimal, tbg_poly

# v1 spellings -> where they are now
MOVED: dict[str, str] = {
    "controller.tbg": "[tbg] kind",
    "controller.degree": "[tbg] degree",
    "controller.Q": "[tbg] Q",
    "controller.R": "[tbg] R",
    "tbg.q": "[tbg] Q",
    "tbg.r": "[tbg] R",
    "tbg.K_f": "[controller] K_f",
}


@dataclass(frozen=True, slots=True)
class TBGConfig:
    """The `[tbg]` table shared by run, simulate and compare (module docstring). degree None: 2n+1 for
    "poly", 8 (the paper's s) for "optimal"."""

    kind: str = field(default="optimal", metadata=rng(choices=("poly", "optimal")))
    degree: int | None = field(default=None, metadata=rng(lo=1, hi=40))
    Q: tuple[float, ...] | None = None
    R: float = field(default=1.0, metadata=rng(lo=0.0, lo_open=True))

    def build(self, n: int, tau_s: float, t_i: float = 0.0, where: str = "<config>") -> TBG:
        """The TBG of order n for tau_s [s] from t_i [s] (Prop. 3.4 or 3.5)."""
        try:
            return self._build(n, tau_s, t_i, where)
        except ValueError as exc:  # e.g. a tau_s whose powers leave float range
            raise ConfigError(where, "tbg", {"kind": self.kind, "tau_s": tau_s}, str(exc)) from None

    def _build(self, n: int, tau_s: float, t_i: float, where: str) -> TBG:
        if self.kind == "poly":
            return tbg_poly(n, tau_s, t_i)
        degree = self.degree if self.degree is not None else max(8, 2 * n + 1)
        if degree < 2 * n + 1:
            raise ConfigError(
                where, "tbg.degree", degree, f"Prop. 3.5 needs a degree S >= 2n+1 = {2 * n + 1}"
            )
        if self.Q is not None and (len(self.Q) != n or min(self.Q) < 0):
            raise ConfigError(where, "tbg.Q", list(self.Q), f"give the {n} diagonal entries of Q, all >= 0")
        Q = None if self.Q is None else np.diag(self.Q)
        return tbg_optimal(n, tau_s, degree, Q=Q, R=self.R, t_i=t_i)


def _moved(data: Mapping[str, Any], where: str) -> None:
    for dotted, now in MOVED.items():
        section, key = dotted.split(".")
        table = data.get(section)
        if isinstance(table, Mapping) and key in table:
            raise ConfigError(where, dotted, table[key], f"this key moved: write it as {now}")


def tbg_section(
    data: Mapping[str, Any], where: str, cls: type = TBGConfig, extra: Mapping[str, Any] = ()
) -> Any:
    """The [tbg] table as `cls` (TBGConfig, or a command's extension of it)."""
    _moved(data, where)
    table = data.get("tbg", {})
    out = from_mapping(cls, table, where, prefix="tbg.")
    if out.kind not in ("poly", "optimal"):
        raise ConfigError(where, "tbg.kind", out.kind, "use 'poly' (Prop. 3.4) or 'optimal' (Prop. 3.5)")
    return out


def controller_section(
    data: Mapping[str, Any], where: str, cls: type, use: str | None = None
) -> tuple[Any, dict[str, Any]]:
    """[controller] -> (cls of the command's own keys, {law name: its validated parameters}). Every key
    must belong to the command or to a registered law; `law` must be registered and fit `use` (a key of
    hil.laws.USES: "run", "simulate", "compare", ...). A law with no config table (section "") gets its
    defaults."""
    _moved(data, where)
    table = data.get("controller", {})
    if not isinstance(table, Mapping):
        raise ConfigError(where, "controller", table, "expected a table [controller]")
    own = {f.name for f in dataclasses.fields(cls)}
    sections = laws.law_sections()
    law_keys = {f.name for e in sections.get("controller", []) for f in dataclasses.fields(e.params)}
    unknown = sorted(set(table) - own - law_keys)
    if unknown:
        known = ", ".join(sorted(own | law_keys))
        raise ConfigError(
            where, f"controller.{unknown[0]}", table[unknown[0]], f"unknown key; known keys: {known}"
        )
    common = from_mapping(cls, {k: v for k, v in table.items() if k in own}, where, prefix="controller.")
    for f in dataclasses.fields(common):
        choices = f.metadata.get("choices") if f.metadata else None
        value = getattr(common, f.name)
        if choices is not None and isinstance(value, str) and value not in choices:
            raise ConfigError(
                where, f"controller.{f.name}", value, "use one of " + ", ".join(map(repr, choices))
            )
    laws.get(common.law, where, use=use)
    params: dict[str, Any] = {}
    for entry in laws.LAWS.values():
        if not entry.section:
            params[entry.name] = laws.default_params(entry)
        elif entry.section == "controller":
            names = {f.name for f in dataclasses.fields(entry.params)}
            sub = {k: v for k, v in table.items() if k in names}
            params[entry.name] = from_mapping(entry.params, sub, where, prefix="controller.")
        else:
            params[entry.name] = from_mapping(
                entry.params, data.get(entry.section, {}), where, prefix=f"{entry.section}."
            )
    return common, params


def check_law(name: str, params: Any, n: int, where: str) -> None:
    """Build the law once on a unit TBG to surface bad gains (non-Hurwitz, wrong length) as a ConfigError."""
    entry = laws.get(name, where)
    if not entry.uses_tbg:
        return
    ctx = laws.LawContext(n, tbg_poly(n, 1.0), np.ones(n))
    try:
        entry.build(params, ctx)
    except ValueError as exc:
        msg = str(exc)
        key = next((k for k in ("K_fr", "K_f", "k_i", "hold_band", "k1", "k2") if msg.startswith(k)), "law")
        value = getattr(params, key, None)
        raise ConfigError(
            where, f"controller.{key}", list(value) if isinstance(value, tuple) else value, msg
        ) from None
