"""Theorem 3.3's gain condition for a simulated chain (Fig. 3): the disturbance's slope bound M, Levant's
condition for the configured k1, k2 (hil.laws.gains), and the residuals after t_f of the configured run
beside a corrected one (k2 raised above M), so a run whose gains miss the condition says so."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from hil.config.simulate import SimulationConfig, build_law
from hil.laws.gains import covered_bound, levant_condition
from hil.models import disturbances as dist
from hil.offline.chains import simulate_chain

CORRECTED_K2 = 1.1
"""The corrected run's k2, as a multiple of M: the necessary part of the condition, k2 > M."""


def disturbance_slope(cfg: SimulationConfig, samples: int = 200001) -> float:
    """M = max |rho'| over the simulated horizon, by central differences of the configured rho(t)."""
    rho = dist.from_spec(cfg.simulation.disturbance)
    if rho is None:
        return 0.0
    t = np.linspace(cfg.tbg.t_i, cfg.simulation.t_end, samples)
    return float(np.max(np.abs(np.gradient(np.asarray(rho(t), dtype=float), t))))


def residuals(cfg: SimulationConfig) -> dict[str, float | None]:
    """max |s| over t >= t_f (None if the run ends before t_f) and the final ||e|| of one run."""
    law = build_law(cfg)
    sim = cfg.simulation
    res = simulate_chain(
        law,
        np.array(sim.x0),
        sim.t_end,
        dt=sim.dt,
        method=sim.method,
        disturbance=dist.from_spec(sim.disturbance),
        t0=cfg.tbg.t_i,
        eps=sim.eps,
        store_every=1,
    )
    assert res.t is not None and res.e is not None
    e = res.e[:, 0, :]
    S = np.append(np.asarray(law.K_fr, dtype=float), 1.0)  # type: ignore[attr-defined]
    after = res.t >= cfg.tbg.t_i + cfg.tbg.tau_s
    return {
        "max_abs_s_after_tf": float(np.max(np.abs(e[after] @ S))) if after.any() else None,
        "final_error": float(np.linalg.norm(e[-1])),
    }


def gain_condition(cfg: SimulationConfig) -> dict[str, Any] | None:
    """For a super-twisting law with a disturbance: M, the check, and both runs' residuals (else None)."""
    if cfg.controller.law != "super_twisting" or dist.from_spec(cfg.simulation.disturbance) is None:
        return None
    p = cfg.law_params["super_twisting"]
    M = disturbance_slope(cfg)
    out: dict[str, Any] = {
        "M": M,
        "k1": p.k1,
        "k2": p.k2,
        "k2_above_M": p.k2 > M,
        "levant": levant_condition(p.k1, p.k2, M),
        "covers_M_up_to": covered_bound(p.k1, p.k2),
        "run": residuals(cfg),
    }
    if p.k2 <= M:
        k2 = round(CORRECTED_K2 * M, 6)
        params = {**cfg.law_params, "super_twisting": dataclasses.replace(p, k2=k2)}
        fixed = dataclasses.replace(cfg, law_params=params)
        out["corrected"] = {"k2": k2, **residuals(fixed)}
    return out
