"""Tuning as the paper did it (Sec. IV.A.1): each law's gains scaled so that it settles in 6 s from
(x1, x2) = (1, 0.5); then the same gains for every initial condition.

Homogeneity makes this a one-parameter problem: u_w(x) = w^2 u(x1, x2 / w) moves along the same path
w times faster (x_w(t) = (x1(w t), w x2(w t))), so each law is its base gains plus one time scale w,
and `time_scaled(w)` gives the scaled gains in closed form (/work/shared/facts/baselines.md). The
settling time from the tuning point decreases with w; a 1-D search finds where it equals the target.
Every pass simulates all candidate w of all laws as ONE batch (gains are arrays over the batch), so a
pass costs about one simulation, whatever the number of candidates.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hil.laws.baselines import Baseline
from hil.laws.baselines.stack import Monitored, Stacked
from hil.offline.chains import simulate_chain

# Each tuning run lasts HORIZON * target seconds: a candidate slower than that is simply too slow.
HORIZON = 1.15


@dataclass(frozen=True)
class Tuned:
    """A tuned law: its time scale w, the scaled law and gains, and its settling time from the tuning
    point as interpolated by the search (the comparison sweep re-measures it at x1(0) = 1)."""

    name: str
    label: str
    w: float
    settling_time: float
    law: Baseline
    gains: dict[str, Any]
    passes: int


def _bracket(w: np.ndarray, T: np.ndarray, target: float) -> tuple[int, str]:
    """Index i with T[i] > target >= T[i+1] at the first (smallest-w) crossing; T falls as w grows and
    nan counts as too slow. Too large a w makes a discontinuous law chatter beyond eps (or explicit
    Euler diverge) at the fixed step, so the largest candidates may be nan again: only the first
    fast-enough candidate matters. If none is fast enough the grid must move up, which only makes sense
    while the largest w still settles; 'down' if even the smallest w is fast enough."""
    fast = np.less_equal(T, target)
    if fast[0]:
        return -1, "down"
    if not fast.any():
        return -1, "up" if np.isfinite(T[-1]) else "fail"
    return int(np.argmax(fast)) - 1, ""


def tune(
    laws: Sequence[Baseline],
    target: float = 6.0,
    x0: tuple[float, float] = (1.0, 0.5),
    *,
    dt: float = 5e-4,
    eps: float = 1e-2,
    w_range: tuple[float, float] = (0.1, 10.0),
    candidates: int = 64,
    refinements: int = 0,
    horizon: float = HORIZON,
    max_widen: int = 4,
    callback: Callable[[float], None] | None = None,
) -> list[Tuned]:
    """Find, for each law, w with settling time `target` [s] from `x0` (Euler at `dt`, ||e|| < `eps`).

    Pass 1 simulates `candidates` log-spaced w in `w_range` for every law in one batch, for
    `horizon * target` seconds (a slower candidate only needs to be seen as too slow); the grid widens
    (at most `max_widen` times) if the crossing lies outside. Each of the `refinements` passes puts
    `candidates` new w inside the bracket found. The result interpolates ln w linearly between the last
    bracket's ends. `callback(t)` is called every simulation step (progress)."""
    if not target > 0:
        raise ValueError(f"target = {target!r} must be > 0 [s]")
    if not 0 < w_range[0] < w_range[1]:
        raise ValueError(f"w_range = {w_range!r} must satisfy 0 < w_min < w_max")
    if candidates < 2:
        raise ValueError(f"candidates = {candidates!r} must be >= 2")
    n = len(laws)
    lo = np.full(n, float(w_range[0]))
    hi = np.full(n, float(w_range[1]))
    done = np.zeros(n, dtype=bool)  # bracket found on the current pass
    brackets: list[tuple[float, float, float, float]] = [(0.0, 0.0, 0.0, 0.0)] * n
    refined = np.zeros(n, dtype=int)
    widened = np.zeros(n, dtype=int)
    passes = 0
    while not np.all(refined > refinements):
        passes += 1
        grids = []
        for j in range(n):
            if refined[j] == 0:
                grids.append(np.geomspace(lo[j], hi[j], candidates))
            else:  # interior points of the bracket; its ends are already measured
                grids.append(np.geomspace(lo[j], hi[j], candidates + 2)[1:-1])
        scaled = [law.time_scaled(g) for law, g in zip(laws, grids, strict=True)]
        stack = Stacked(scaled, [g.size for g in grids])
        runner = stack if callback is None else Monitored(stack, callback)
        e0 = np.tile(np.asarray(x0, dtype=float), (stack.size, 1))
        with np.errstate(all="ignore"):  # candidates that diverge are expected; they read as nan
            res = simulate_chain(runner, e0, horizon * target, dt=dt, eps=eps)
        for j, T in enumerate(stack.split(res.settling_time)):
            if refined[j] > refinements:
                continue
            w = grids[j]
            if refined[j] > 0:  # include the bracket ends measured before
                wl, wh, tl, th = brackets[j]
                w = np.concatenate([[wl], w, [wh]])
                T = np.concatenate([[tl], T, [th]])
            i, widen = _bracket(w, T, target)
            if widen:
                widened[j] += 1
                if widen == "fail" or widened[j] > max_widen:
                    raise ValueError(
                        f"{laws[j].name}: no time scale in [{lo[j]:g}, {hi[j]:g}] settles in {target} s "
                        f"from {x0}; change its base gains or w_range"
                    )
                span = hi[j] / lo[j]
                lo[j], hi[j] = (lo[j] / span, lo[j]) if widen == "down" else (hi[j], hi[j] * span)
                continue
            lo[j], hi[j] = w[i], w[i + 1]
            brackets[j] = (w[i], w[i + 1], float(T[i]), float(T[i + 1]))
            refined[j] += 1
        done[:] = refined > refinements
    return [_interpolated(law, brackets[j], target, passes) for j, law in enumerate(laws)]


def _interpolated(
    law: Baseline, bracket: tuple[float, float, float, float], target: float, passes: int
) -> Tuned:
    """The time scale interpolated in ln w between the bracket's ends (w_lo, w_hi, T_lo, T_hi)."""
    wl, wh, tl, th = bracket
    # tl may be nan (too slow to see within the horizon): then take the fast end.
    if np.isfinite(tl) and tl > th:
        frac = (tl - target) / (tl - th)
        w = float(np.exp(np.log(wl) + frac * (np.log(wh) - np.log(wl))))
        t_est = target
    else:
        w, t_est = float(wh), float(th)
    tuned = law.time_scaled(w)
    return Tuned(law.name, law.label, w, t_est, tuned, tuned.gains(), passes)
