"""Offline, vectorized simulation of the integrator chain (1) under a control law.

`simulate_chain` runs a batch of initial conditions at once: e has shape (B, n) and the law is called
once per step on the whole batch. Two integrators:

- "euler": forward Euler of the closed loop, the paper's method (Sec. IV.A.1, dt = 0.5 ms);
- "rk4": the controller is sampled (u held over the step, as a digital controller would hold it) and the
  chain with its disturbance rho(t) is integrated by RK4 over the step.

Metrics per system: the settling time (the time after which ||e|| < eps holds to the end of the run;
NaN if it never does), max |u|, ||e|| at the end and at the law's t_f.

Work is bounded before it starts: a run of more than `MAX_STEPS` steps ((t_end - t0) / dt) is refused
(`check_step_count`; the README's "Limits"). 10^7 steps is 125 times the longest shipped run (the Fig. 1
sweep, 40 s at 0.5 ms) and about 2-5 minutes of one simulated chain on one core.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hil.errors import UserError
from hil.laws.control import Law

FloatArray = NDArray[np.float64]

MAX_STEPS = 10_000_000


def check_step_count(horizon_s: float, dt: float, where: str, dt_key: str, horizon_key: str) -> int:
    """The number of steps of a run over `horizon_s` seconds at step `dt`, or a `UserError` (naming
    `where` and the config keys to change) when it exceeds `MAX_STEPS`; checked before any work."""
    steps = horizon_s / dt if dt > 0 else math.inf
    if not steps <= MAX_STEPS:  # also inf and NaN
        raise UserError(
            f"{where}: {steps:.3g} steps ({horizon_s:g} s at {dt_key} = {dt:g} s), more than the limit of "
            f"{MAX_STEPS:.0e} steps per run; raise {dt_key} to at least {horizon_s / MAX_STEPS:.3g} s "
            f"or shorten {horizon_key}"
        )
    return round(steps)


@dataclass(frozen=True)
class SimResult:
    """Metrics (shape (B,)) and, when stored, trajectories t (N,), e (N, B, n), u (N, B)."""

    settling_time: FloatArray
    max_abs_u: FloatArray
    final_error: FloatArray
    error_at_tf: FloatArray | None
    t: FloatArray | None = None
    e: FloatArray | None = None
    u: FloatArray | None = None


def _chain_rhs(e: FloatArray, u: FloatArray) -> FloatArray:
    de = np.empty_like(e)
    de[..., :-1] = e[..., 1:]
    de[..., -1] = u
    return de


def simulate_chain(
    law: Law,
    e0: ArrayLike,
    t_end: float,
    dt: float = 5e-4,
    method: str = "euler",
    disturbance: Callable[[ArrayLike], FloatArray] | None = None,
    t0: float = 0.0,
    eps: float = 1e-2,
    store_every: int = 0,
) -> SimResult:
    """Simulate e' = A e + B (u + rho(t)) from e0 (shape (B, n) or (n,)) over [t0, t_end].

    Settling times are measured from t0. `store_every` = k > 0 keeps every k-th sample of t, e, u."""
    if method not in ("euler", "rk4"):
        raise ValueError(f"method = {method!r}: use 'euler' or 'rk4'")
    if not dt > 0:
        raise ValueError(f"dt = {dt!r}: the step must be > 0 [s]")
    if not t_end > t0:
        raise ValueError(f"t_end = {t_end!r} must be after t0 = {t0!r}")
    e = np.array(e0, dtype=float, ndmin=2)
    batch = e.shape[0]
    steps = check_step_count(t_end - t0, dt, "simulation", "dt", "t_end - t0")
    reset = getattr(law, "reset", None)
    if reset is not None:  # a registered law need not have state
        reset()
    last_bad = np.full(batch, -1, dtype=np.int64)  # last sample index with ||e|| >= eps
    max_u = np.zeros(batch)
    t_f = getattr(law, "t_f", None)
    k_f = None if t_f is None else round((t_f - t0) / dt)
    err_tf = None
    ts, es, us = [], [], []
    for k in range(steps + 1):
        t = t0 + k * dt
        bad = np.einsum("bi,bi->b", e, e) >= eps * eps
        last_bad[bad] = k
        if k == k_f:
            err_tf = np.linalg.norm(e, axis=1)
        if k == steps:
            break
        u = np.broadcast_to(law.step(t, e), (batch,))
        np.maximum(max_u, np.abs(u), out=max_u)
        if store_every and k % store_every == 0:
            ts.append(t)
            es.append(e.copy())
            us.append(np.array(u))
        w = u if disturbance is None else u + disturbance(t)
        e = e + dt * _chain_rhs(e, w) if method == "euler" else _rk4_step(e, u, disturbance, t, dt)
    times = t0 + np.arange(steps + 1) * dt
    settle = np.where(last_bad + 1 <= steps, times[np.minimum(last_bad + 1, steps)] - t0, np.nan)
    return SimResult(
        settling_time=settle,
        max_abs_u=max_u,
        final_error=np.linalg.norm(e, axis=1),
        error_at_tf=err_tf,
        t=np.array(ts) if store_every else None,
        e=np.array(es) if store_every else None,
        u=np.array(us) if store_every else None,
    )


def _rk4_step(
    e: FloatArray, u: FloatArray, rho: Callable[[ArrayLike], FloatArray] | None, t: float, dt: float
) -> FloatArray:
    def f(tt: float, x: FloatArray) -> FloatArray:
        return _chain_rhs(x, u if rho is None else u + rho(tt))

    k1 = f(t, e)
    k2 = f(t + dt / 2, e + dt / 2 * k1)
    k3 = f(t + dt / 2, e + dt / 2 * k2)
    k4 = f(t + dt, e + dt * k3)
    return e + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
