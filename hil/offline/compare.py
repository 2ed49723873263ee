"""The Fig. 1 comparison (paper Sec. IV.A.1): every law tuned to settle in 6 s from (1, 0.5), then the
sweep x1(0) in [0, 100] with x2(0) = 0.5, Euler at 0.5 ms, settling at ||e|| < 1e-2.

Every law comes from the registry (hil.laws): the "tbg" row is the registered law of [controller] (any
that follows a TBG; the paper's is Theorem 3.2, (10), K_f = [2, 3]) on the Prop. 3.4 TBG (tau_s = 6),
its e_i each run's own initial state; the other rows are the registered time-scalable laws (the
baselines), tuned by their time scale. All controllers and all initial conditions run as one batch
(see stack.py).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hil import laws
from hil.config.schema import rng
from hil.laws.baselines.stack import Monitored, Stacked
from hil.laws.control import Law
from hil.laws.tbg import tbg_poly
from hil.offline.chains import simulate_chain
from hil.offline.tuning import HORIZON, tune

Array = np.ndarray


def controller_names() -> tuple[str, ...]:
    """The rows compare can run: "tbg" (the [controller] law) and every registered baseline."""
    return ("tbg", *laws.names("baseline"))


@dataclass(frozen=True)
class SweepConfig:
    """[sweep]: the initial conditions and the simulation."""

    x1_min: float = field(default=0.0, metadata=rng(lo=0.0, unit="state units"))
    x1_max: float = field(default=100.0, metadata=rng(lo=0.0, lo_open=True, unit="state units"))
    points: int = field(default=101, metadata=rng(lo=2, hi=100_000))
    x2: float = field(default=0.5, metadata=rng(unit="state units / s"))
    dt: float = field(default=5e-4, metadata=rng(lo=0.0, hi=0.1, lo_open=True, unit="s"))
    t_end: float = field(default=40.0, metadata=rng(lo=0.0, hi=3600.0, lo_open=True, unit="s"))
    eps: float = field(default=1e-2, metadata=rng(lo=0.0, lo_open=True))

    def __post_init__(self) -> None:
        if self.x1_max <= self.x1_min:
            raise ValueError(f"x1_max = {self.x1_max} must be above x1_min = {self.x1_min}")

    @property
    def x1(self) -> Array:
        return np.linspace(self.x1_min, self.x1_max, self.points)


@dataclass(frozen=True)
class TuningConfig:
    """[tuning]: the settling time every baseline is scaled to, from (x1, x2)."""

    target: float = field(default=6.0, metadata=rng(lo=0.0, lo_open=True, unit="s"))
    x1: float = field(default=1.0, metadata=rng(unit="state units"))
    x2: float = field(default=0.5, metadata=rng(unit="state units / s"))
    w_min: float = field(default=0.1, metadata=rng(lo=0.0, lo_open=True))
    w_max: float = field(default=10.0, metadata=rng(lo=0.0, lo_open=True))
    candidates: int = field(default=64, metadata=rng(lo=2, hi=10_000))
    refinements: int = field(default=0, metadata=rng(lo=0, hi=10))

    def __post_init__(self) -> None:
        if self.w_max <= self.w_min:
            raise ValueError(f"w_max = {self.w_max} must be above w_min = {self.w_min}")
        if self.x1 == 0.0 and self.x2 == 0.0:
            raise ValueError("the tuning point (x1, x2) = (0, 0) is already settled; use e.g. (1, 0.5)")


@dataclass(frozen=True)
class TBGRow:
    """The "tbg" row: [tbg] tau_s (Prop. 3.4) and the registered law of [controller] with its validated
    parameters (None: the defaults; Theorem 3.2's K_f = [2, 3] for "linear")."""

    tau_s: float = field(default=6.0, metadata=rng(lo=0.0, lo_open=True, unit="s"))
    law: str = "linear"
    params: Any = None

    @property
    def K_f(self) -> tuple[float, ...] | None:
        """The law's K_f, if it has one (Theorem 3.2's tracking gains)."""
        return getattr(self.resolved_params(), "K_f", None)

    def resolved_params(self) -> Any:
        if self.params is not None:
            return self.params
        entry = laws.get(self.law, use="compare")
        p = laws.default_params(entry)
        if "K_f" in {f.name for f in dataclasses.fields(p)} and p.K_f is None:
            p = dataclasses.replace(p, K_f=(2.0, 3.0))  # the paper's gains for the double integrator
        return p


@dataclass(frozen=True)
class CompareConfig:
    """configs/paper_fig1.toml."""

    controllers: tuple[str, ...] = field(default_factory=controller_names)
    sweep: SweepConfig = field(default_factory=SweepConfig)
    tuning: TuningConfig = field(default_factory=TuningConfig)
    tbg: TBGRow = field(default_factory=TBGRow)

    def __post_init__(self) -> None:
        known = controller_names()
        unknown = [c for c in self.controllers if c not in known]
        if unknown or not self.controllers:
            raise ValueError(f"controllers: unknown {unknown}; choose from {', '.join(known)}")
        if len(set(self.controllers)) != len(self.controllers):
            raise ValueError(f"controllers {list(self.controllers)}: each may appear once")


@dataclass(frozen=True)
class ControllerResult:
    """One law across the sweep: settling time [s] (nan: not settled by t_end) and max |u| per x1(0)."""

    name: str
    label: str
    gains: dict[str, Any]
    time_scale: float | None
    settling_time: Array
    max_abs_u: Array


@dataclass(frozen=True)
class Comparison:
    config: CompareConfig
    x1: Array
    results: list[ControllerResult]
    tuning_seconds: float
    sweep_seconds: float

    def result(self, name: str) -> ControllerResult:
        for r in self.results:
            if r.name == name:
                return r
        raise KeyError(name)

    def summary(self) -> dict[str, Any]:
        """JSON-ready: per controller the tuned gains, x1 values, settling times (null: never settled
        within t_end) and max |u|."""

        def clean(v: Array) -> list[float | None]:
            return [float(x) if math.isfinite(x) else None for x in v]

        sw = self.config.sweep
        return {
            "figure": "Fig. 1 (paper Sec. IV.A.1)",
            "x2_0": sw.x2,
            "dt_s": sw.dt,
            "t_end_s": sw.t_end,
            "eps": sw.eps,
            "tuning_target_s": self.config.tuning.target,
            "tuning_point": [self.config.tuning.x1, self.config.tuning.x2],
            "wall_seconds": {"tuning": self.tuning_seconds, "sweep": self.sweep_seconds},
            "controllers": {
                r.name: {
                    "label": r.label,
                    "gains": r.gains,
                    "time_scale": r.time_scale,
                    "x1_0": self.x1.tolist(),
                    "settling_time_s": clean(r.settling_time),
                    "max_abs_u": clean(r.max_abs_u),
                }
                for r in self.results
            },
        }


Progress = Callable[[str, float], None]


def tbg_gains(row: TBGRow) -> dict[str, Any]:
    """The "tbg" row's gains for the summary: tau_s, the law's parameters, the TBG (Prop. 3.4)."""
    p = row.resolved_params()
    values = {f.name: getattr(p, f.name) for f in dataclasses.fields(p)}
    plain = {k: list(v) if isinstance(v, tuple) else v for k, v in values.items()}
    law = {} if row.law == "linear" else {"law": row.law}
    return {"tau_s": row.tau_s, **law, **plain, "tbg": "Prop. 3.4"}


def sim_seconds(cfg: CompareConfig) -> tuple[float, float]:
    """Simulated seconds of the tuning (one pass, before any widening) and of the sweep: for progress."""
    baselines = [c for c in cfg.controllers if c != "tbg"]
    tuning = HORIZON * cfg.tuning.target * (1 + cfg.tuning.refinements) if baselines else 0.0
    return tuning, cfg.sweep.t_end


def run_comparison(cfg: CompareConfig, progress: Progress | None = None) -> Comparison:
    """Tune the baselines, then run every controller over the sweep. `progress(phase, t)` is called on
    every simulation step with the phase ("tuning" or "sweep") and the simulated time."""
    names = list(cfg.controllers)
    base = []
    for n in names:
        if n != "tbg":
            entry = laws.get(n, key="controllers", use="baseline")
            assert entry.time_scaled is not None
            base.append(entry.time_scaled(laws.default_params(entry)))
    t0 = time.perf_counter()
    tuned = {}
    if base:
        tc = cfg.tuning
        cb = None if progress is None else (lambda t: progress("tuning", t))
        for tr in tune(
            base,
            tc.target,
            (tc.x1, tc.x2),
            dt=cfg.sweep.dt,
            eps=cfg.sweep.eps,
            w_range=(tc.w_min, tc.w_max),
            candidates=tc.candidates,
            refinements=tc.refinements,
            callback=cb,
        ):
            tuned[tr.name] = tr
    t1 = time.perf_counter()
    x1 = cfg.sweep.x1
    e0 = np.stack([x1, np.full_like(x1, cfg.sweep.x2)], axis=-1)
    rows: list[Any] = []
    for n in names:
        if n == "tbg":
            entry = laws.get(cfg.tbg.law, use="compare")
            ctx = laws.LawContext(2, tbg_poly(2, cfg.tbg.tau_s), e0)
            rows.append(entry.build(cfg.tbg.resolved_params(), ctx))
        else:
            rows.append(tuned[n].law)
    stack = Stacked(rows, [len(x1)] * len(rows))
    runner: Law = stack if progress is None else Monitored(stack, lambda t: progress("sweep", t))
    with np.errstate(over="ignore", invalid="ignore"):
        res = simulate_chain(
            runner, np.tile(e0, (len(rows), 1)), cfg.sweep.t_end, dt=cfg.sweep.dt, eps=cfg.sweep.eps
        )
    t2 = time.perf_counter()
    results = []
    for n, T, umax in zip(names, stack.split(res.settling_time), stack.split(res.max_abs_u), strict=True):
        if n == "tbg":
            label = f"TBG ({laws.get(cfg.tbg.law).label})"
            results.append(ControllerResult(n, label, tbg_gains(cfg.tbg), None, T, umax))
        else:
            tr = tuned[n]
            results.append(ControllerResult(n, tr.label, tr.gains, tr.w, T, umax))
    return Comparison(cfg, x1, results, t1 - t0, t2 - t1)
