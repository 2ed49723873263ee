"""Control-core figures: one 1 kHz control step (TBG evaluation included) of Theorems 3.2 and 3.3 for
n = 2, and the TBG part of the Fig. 1 sweep (101 initial conditions, 20 s at 0.5 ms, Euler).
Targets (issue 2): <= 20 us median per step; <= 2 s wall for the sweep."""

from __future__ import annotations

import statistics
import time

import numpy as np

from hil.laws.control import TBGLinear, TBGSuperTwisting
from hil.laws.tbg import tbg_optimal, tbg_poly
from hil.offline.chains import simulate_chain


def _per_step_us(law, steps: int = 20000, repeats: int = 5) -> float:
    e = np.array([0.3, -0.1])
    medians = []
    for _ in range(repeats):
        samples = []
        for k in range(steps):
            t0 = time.perf_counter_ns()
            law.step(k * 1e-3 % 4.0, e)
            samples.append(time.perf_counter_ns() - t0)
        medians.append(statistics.median(samples) / 1e3)
    return min(medians)


def main() -> None:
    tbg = tbg_optimal(2, 3.0, 8)
    e_i = np.array([np.pi, 0.0])
    lin = _per_step_us(TBGLinear(tbg, [11.0, 1.1], e_i))
    st = _per_step_us(TBGSuperTwisting(tbg, 5.0, 3.0, [2.0], e_i))
    print(f"Theorem 3.2 step, n = 2, optimal TBG s = 8: {lin:6.2f} us median (target <= 20)")
    print(f"Theorem 3.3 step, n = 2, optimal TBG s = 8: {st:6.2f} us median (target <= 20)")
    x1 = np.linspace(0.0, 100.0, 101)
    e0 = np.stack([x1, np.full_like(x1, 0.5)], axis=1)
    walls = []
    for _ in range(3):
        t0 = time.perf_counter()
        res = simulate_chain(TBGLinear(tbg_poly(2, 6.0), [2.0, 3.0], e0), e0, 20.0, dt=5e-4)
        walls.append(time.perf_counter() - t0)
    print(
        f"Fig. 1 TBG sweep, 101 ICs x 40000 Euler steps: {min(walls):.2f} s wall (best of 3; target <= 2); "
        f"settling {res.settling_time.min():.3f}..{res.settling_time.max():.3f} s"
    )


if __name__ == "__main__":
    main()
