"""Typed configuration of an offline simulation (`tbg-hil simulate`): TOML -> validated dataclasses.

Sections: [system] order; [tbg] the time base generator (Prop. 3.4 or 3.5: the shared vocabulary of
hil.config.vocabulary, plus tau_s, t_i and e_i); [controller] the registered law (Lemma 3.1, Theorem 3.2 or
3.3,
or any law of hil.laws.registry) and its gains; [simulation] initial state, horizon, step, integrator,
settling
threshold and the matched disturbance rho(t).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from hil import laws
from hil.config import vocabulary
from hil.config.overrides import apply_overrides
from hil.config.schema import from_mapping, read_toml, rng
from hil.config.vocabulary import TBGConfig
from hil.errors import ConfigError
from hil.laws.control import Law, Sampling
from hil.laws.tbg import TBG
from hil.models import disturbances as dist


@dataclass(frozen=True)
class SystemSpec:
    order: int = field(default=2, metadata=rng(1, 12))


@dataclass(frozen=True, slots=True)
class TBGSpec(TBGConfig):
    """The shared [tbg] table (hil.config.vocabulary.TBGConfig: kind, degree, Q, R; here kind defaults to
    "poly",
    Prop. 3.4) plus what an offline run needs: tau_s and t_i [s], and e_i, the initial condition the TBG is
    built for (default: the true initial state)."""

    kind: str = field(default="poly", metadata=rng(choices=("poly", "optimal")))
    tau_s: float = field(default=6.0, metadata=rng(lo=0, lo_open=True, unit="s"))
    t_i: float = field(default=0.0, metadata=rng(unit="s"))
    e_i: tuple[float, ...] | None = None


@dataclass(frozen=True, slots=True)
class ControllerSpec:
    """[controller] of simulate: `law` (any registered law, hil.laws.registry: "linear" Theorem 3.2,
    "super_twisting"
    Theorem 3.3, "lemma" Lemma 3.1, ...) with its gains as keys of the same table, and `sampling`: "none"
    (the continuous law sampled naively, as the paper did), "auto" (sampled for the integrator: euler ->
    "euler", rk4 -> "zoh") or one named (hil.laws.control.Sampling). Omitted gains default to closed-loop
    poles
    -1..-n for K_f and -2..-n for K_fr (the paper's [2, 3] and (6, 5))."""

    law: str = "linear"
    sampling: str = field(default="none", metadata=rng(choices=("none", "auto", "zoh", "euler")))


@dataclass(frozen=True)
class SimulationSpec:
    x0: tuple[float, ...] = (1.0, 0.0)
    t_end: float = field(default=10.0, metadata=rng(lo=0, lo_open=True, unit="s"))
    dt: float = field(default=5e-4, metadata=rng(lo=0, lo_open=True, hi=1.0, unit="s"))
    method: str = field(default="euler", metadata=rng(choices=("euler", "rk4")))
    eps: float = field(default=1e-2, metadata=rng(lo=0, lo_open=True))
    disturbance: Any = None


@dataclass(frozen=True)
class SimulationConfig:
    system: SystemSpec = field(default_factory=SystemSpec)
    tbg: TBGSpec = field(default_factory=TBGSpec)
    controller: ControllerSpec = field(default_factory=ControllerSpec)
    simulation: SimulationSpec = field(default_factory=SimulationSpec)
    law_params: Mapping[str, Any] = field(default_factory=dict)


def load_simulation(path: Path | None, overrides: Sequence[str] = ()) -> SimulationConfig:
    """Read, apply overrides, validate. Every error is a ConfigError naming file, key, value and fix."""
    where = str(path) if path else "<defaults>"
    data: dict[str, Any] = {}
    if path is not None:
        data = read_toml(path, "configs/third_order.toml")
    if overrides:
        data = apply_overrides(data, overrides)
        where = f"{where} (with overrides {' '.join(overrides)})"
    return simulation_from_mapping(data, where)


def simulation_from_mapping(data: Mapping[str, Any], where: str) -> SimulationConfig:
    """Validate a parsed document (one vocabulary with run and compare: hil.config.vocabulary)."""
    law_tables = sorted(set(laws.law_sections()) - {"controller"})
    unknown = sorted(set(data) - {"system", "tbg", "controller", "simulation", *law_tables})
    if unknown:
        known = ", ".join(f"[{s}]" for s in ("system", "tbg", "controller", "simulation", *law_tables))
        raise ConfigError(where, unknown[0], data[unknown[0]], f"unknown section; known sections: {known}")
    system = from_mapping(SystemSpec, data.get("system", {}), where, prefix="system.")
    simulation = from_mapping(SimulationSpec, data.get("simulation", {}), where, prefix="simulation.")
    tbg = vocabulary.tbg_section(data, where, TBGSpec)
    controller, law_params = vocabulary.controller_section(data, where, ControllerSpec, use="simulate")
    return _check(SimulationConfig(system, tbg, controller, simulation, law_params), where)


def _check(cfg: SimulationConfig, where: str) -> SimulationConfig:
    n = cfg.system.order
    sim = cfg.simulation
    if len(sim.x0) != n:
        raise ConfigError(
            where, "simulation.x0", list(sim.x0), f"give {n} values, one per state of the order-{n} chain"
        )
    if cfg.tbg.e_i is not None and len(cfg.tbg.e_i) != n:
        raise ConfigError(where, "tbg.e_i", list(cfg.tbg.e_i), f"give {n} values")
    if cfg.tbg.kind == "optimal" and cfg.tbg.degree is None:
        raise ConfigError(where, "tbg.degree", None, f"Prop. 3.5 needs a degree S >= 2n+1 = {2 * n + 1}")
    cfg.tbg.build(n, cfg.tbg.tau_s, cfg.tbg.t_i, where)  # degree and Q checked against n
    try:
        dist.from_spec(sim.disturbance)
    except ValueError as exc:
        raise ConfigError(where, "simulation.disturbance", sim.disturbance, str(exc)) from None
    vocabulary.check_law(cfg.controller.law, cfg.law_params[cfg.controller.law], n, where)
    if cfg.tbg.t_i >= sim.t_end:
        raise ConfigError(where, "tbg.t_i", cfg.tbg.t_i, "start the TBG before simulation.t_end")
    return cfg


def build_tbg(cfg: SimulationConfig) -> TBG:
    return cfg.tbg.build(cfg.system.order, cfg.tbg.tau_s, cfg.tbg.t_i)


def initial_error(cfg: SimulationConfig) -> np.ndarray:
    """The e_i the law starts from: tbg.e_i, default the true initial state."""
    return np.asarray(cfg.tbg.e_i if cfg.tbg.e_i is not None else cfg.simulation.x0, dtype=float)


def build_law(cfg: SimulationConfig) -> Law:
    """The configured registered law, started from tbg.e_i (default: the true initial state)."""
    n, c = cfg.system.order, cfg.controller
    e_i = initial_error(cfg)
    entry = laws.get(c.law, use="simulate")
    plant = c.sampling
    if plant == "auto":
        plant = "euler" if cfg.simulation.method == "euler" else "zoh"
    sampling = None if plant == "none" else Sampling(cfg.simulation.dt, plant)
    tbg = build_tbg(cfg) if entry.uses_tbg else None
    return entry.build(cfg.law_params[entry.name], laws.LawContext(n, tbg, e_i, sampling))


def with_defaults(cfg: SimulationConfig, **simulation: Any) -> SimulationConfig:
    return replace(cfg, simulation=replace(cfg.simulation, **simulation))
