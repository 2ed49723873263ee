"""Typed configuration of an offline simulation (`tbg-hil simulate`): TOML -> validated dataclasses.

Sections: [system] order; [tbg] the time base generator (Prop. 3.4 or 3.5); [controller] the law
(Lemma 3.1, Theorem 3.2 or 3.3) and its gains; [simulation] initial state, horizon, step, integrator,
settling threshold and the matched disturbance rho(t).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from hil import disturbance as dist
from hil.control import Controller, Sampling, TBGLemma, TBGLinear, TBGSuperTwisting, gains_from_poles
from hil.errors import ConfigError, UserError
from hil.schema import from_mapping, read_toml, rng
from hil.tbg import TBG, tbg_optimal, tbg_poly


@dataclass(frozen=True)
class SystemSpec:
    order: int = field(default=2, metadata=rng(1, 12))


@dataclass(frozen=True)
class TBGSpec:
    """kind = "poly" (Prop. 3.4, degree 2n+1) or "optimal" (Prop. 3.5, degree S, weights q (diagonal of Q)
    and r). e_i: the initial condition the TBG is built for (default: the true initial state)."""

    tau_s: float = field(default=6.0, metadata=rng(lo=0, lo_open=True, unit="s"))
    t_i: float = field(default=0.0, metadata=rng(unit="s"))
    kind: str = field(default="poly", metadata=rng(choices=("poly", "optimal")))
    degree: int | None = None
    q: tuple[float, ...] | None = None
    r: float = field(default=1.0, metadata=rng(lo=0, lo_open=True))
    e_i: tuple[float, ...] | None = None


@dataclass(frozen=True)
class ControllerSpec:
    """law = "linear" (Theorem 3.2: K_f), "super_twisting" (Theorem 3.3: k1, k2, K_fr),
    "lemma" (Lemma 3.1: K_f for the regulation it switches to near t_f). Omitted gains default to
    closed-loop poles -1..-n for K_f and -2..-n for K_fr (the paper's [2, 3] and (6, 5))."""

    law: str = field(default="linear", metadata=rng(choices=("linear", "super_twisting", "lemma")))
    K_f: tuple[float, ...] | None = None
    k1: float = field(default=5.0, metadata=rng(lo=0, lo_open=True))
    k2: float = field(default=3.0, metadata=rng(lo=0, lo_open=True))
    K_fr: tuple[float, ...] | None = None
    # "none": the continuous law sampled naively (as the paper did); "auto": sampled for the simulation's
    # integrator (euler -> "euler", rk4 -> "zoh"); or name one (hil.control.Sampling)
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


def parse_override(text: str) -> tuple[list[str], Any]:
    """`section.key=value` with a TOML value, e.g. `tbg.tau_s=4` or `simulation.x0=[1, 0]`."""
    if "=" not in text:
        raise UserError(f"override {text!r}: write it as section.key=value, e.g. tbg.tau_s=4")
    key, value = text.split("=", 1)
    try:
        parsed = tomllib.loads(f"v = {value.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value.strip()  # a bare word: take it as a string (e.g. controller.law=linear)
    return key.strip().split("."), parsed


def load_simulation(path: Path | None, overrides: list[str] = ()) -> SimulationConfig:  # type: ignore[assignment]
    """Read, apply overrides, validate. Every error is a ConfigError naming file, key, value and fix."""
    where = str(path) if path else "<defaults>"
    data: dict[str, Any] = {}
    if path is not None:
        data = read_toml(path, "configs/third_order.toml")
    for ov in overrides:
        keys, value = parse_override(ov)
        node = data
        for k in keys[:-1]:
            node = node.setdefault(k, {})
            if not isinstance(node, dict):
                raise UserError(f"override {ov!r}: {k} is not a table")
        node[keys[-1]] = value
    if overrides:
        where = f"{where} (with overrides {' '.join(overrides)})"
    cfg = from_mapping(SimulationConfig, data, where)
    return _check(cfg, where)


def _check(cfg: SimulationConfig, where: str) -> SimulationConfig:
    n = cfg.system.order
    sim = cfg.simulation
    if len(sim.x0) != n:
        raise ConfigError(
            where, "simulation.x0", list(sim.x0), f"give {n} values, one per state of the order-{n} chain"
        )
    if cfg.tbg.e_i is not None and len(cfg.tbg.e_i) != n:
        raise ConfigError(where, "tbg.e_i", list(cfg.tbg.e_i), f"give {n} values")
    if cfg.tbg.kind == "optimal":
        if cfg.tbg.degree is None or cfg.tbg.degree < 2 * n + 1:
            raise ConfigError(
                where, "tbg.degree", cfg.tbg.degree, f"Prop. 3.5 needs a degree S >= 2n+1 = {2 * n + 1}"
            )
        if cfg.tbg.q is not None and (len(cfg.tbg.q) != n or min(cfg.tbg.q) < 0):
            raise ConfigError(
                where, "tbg.q", list(cfg.tbg.q), f"give the {n} diagonal entries of Q, all >= 0"
            )
    try:
        dist.from_spec(sim.disturbance)
    except ValueError as exc:
        raise ConfigError(where, "simulation.disturbance", sim.disturbance, str(exc)) from None
    try:
        build_law(cfg)
    except ValueError as exc:
        msg = str(exc)
        key = next(
            (k for k in ("K_fr", "K_f", "k1", "e_i") if msg.startswith(k) or f"controller.{k}" in msg), "law"
        )
        value = getattr(cfg.controller, key, None) if key != "e_i" else cfg.tbg.e_i
        raise ConfigError(
            where, f"controller.{key}", list(value) if isinstance(value, tuple) else value, msg
        ) from None
    if cfg.tbg.t_i >= sim.t_end:
        raise ConfigError(where, "tbg.t_i", cfg.tbg.t_i, "start the TBG before simulation.t_end")
    return cfg


def build_tbg(cfg: SimulationConfig) -> TBG:
    n, t = cfg.system.order, cfg.tbg
    if t.kind == "poly":
        return tbg_poly(n, t.tau_s, t.t_i)
    Q = None if t.q is None else np.diag(t.q)
    return tbg_optimal(n, t.tau_s, t.degree or 2 * n + 1, Q=Q, R=t.r, t_i=t.t_i)


def build_law(cfg: SimulationConfig) -> Controller:
    """The configured law; raises ValueError (e.g. non-Hurwitz gains) with the fix."""
    n, c = cfg.system.order, cfg.controller
    e_i = np.asarray(cfg.tbg.e_i if cfg.tbg.e_i is not None else cfg.simulation.x0, dtype=float)
    tbg = build_tbg(cfg)
    plant = c.sampling
    if plant == "auto":
        plant = "euler" if cfg.simulation.method == "euler" else "zoh"
    sampling = None if plant == "none" else Sampling(cfg.simulation.dt, plant)
    if c.law == "super_twisting":
        # default surface: reduced-chain poles -2, -3, ..., -n (the paper's K_fr = (6, 5) for n = 3)
        K_fr = c.K_fr if c.K_fr is not None else gains_from_poles(-np.arange(2.0, n + 1))
        return TBGSuperTwisting(tbg, c.k1, c.k2, K_fr, e_i, sampling)
    # default: poles -1, ..., -n (the paper's K_f = [2, 3] for n = 2)
    K_f = c.K_f if c.K_f is not None else gains_from_poles(-np.arange(1.0, n + 1))
    if c.law == "lemma":
        return TBGLemma(tbg, K_f)
    return TBGLinear(tbg, K_f, e_i, sampling)


def with_defaults(cfg: SimulationConfig, **simulation: Any) -> SimulationConfig:
    return replace(cfg, simulation=replace(cfg.simulation, **simulation))
