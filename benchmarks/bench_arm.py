"""Rigid-body figures for the 7-joint PA-10 (issue 13): one computed-torque evaluation (27),
u = B(q) v + C(q, q') q' + g(q) with B by CRBA and the rest by RNEA at q'' = 0, as the loop thread would
call it; its parts; one whole control step (seven TBG laws (10) + (27)); and the Fig. 2 simulation.
Target: computed torque (B and C) <= 30 us median per call."""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import numpy as np

from hil.config.arm import load_arm
from hil.models.rigid_body import PA10_URDF, RigidBodyModel
from hil.offline.arm import build_law, simulate_arm

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "pa10_fig2.toml"


def _median_us(fn, states: list, repeats: int = 5) -> float:
    """Best of `repeats` medians of one call each over `states` (fresh arguments every call)."""
    medians = []
    for _ in range(repeats):
        samples = []
        for args in states:
            t0 = time.perf_counter_ns()
            fn(*args)
            samples.append(time.perf_counter_ns() - t0)
        medians.append(statistics.median(samples) / 1e3)
    return min(medians)


def main() -> None:
    model = RigidBodyModel(PA10_URDF)
    rng = np.random.default_rng(0)
    states = [(rng.uniform(-1.5, 1.5, 7), rng.uniform(-2, 2, 7), rng.uniform(-3, 3, 7)) for _ in range(20000)]
    ct = _median_us(model.computed_torque, states)
    b = _median_us(lambda q, qd, v: model.B(q), states)
    c = _median_us(lambda q, qd, v: model.nonlinear(q, qd), states)
    fd = _median_us(model.forward_dynamics, states)
    print(f"7-joint computed torque (27), B by CRBA + C q' + g by RNEA: {ct:6.2f} us median (target <= 30)")
    print(f"  of which B(q) (CRBA, symmetrized) {b:5.2f} us, C(q, q') q' + g(q) (RNEA, q'' = 0) {c:5.2f} us")
    print(f"7-joint forward dynamics (ABA), the simulated plant: {fd:6.2f} us median")

    cfg = load_arm(CONFIG)
    q_d = np.array(cfg.spec.q_d)
    law = build_law(cfg, np.array(cfg.spec.q_i), q_d)

    def step(q: np.ndarray, qd: np.ndarray, t: float) -> np.ndarray:
        return model.computed_torque(q, qd, law.step(t, np.stack([q - q_d, qd], axis=1)))

    steps = [(q, qd, (k * 1e-3) % 4.0) for k, (q, qd, _) in enumerate(states)]
    us = _median_us(step, steps)
    print(f"one 1 kHz control step, 7 TBG laws (10) + computed torque (27): {us:6.2f} us median")

    walls = []
    for _ in range(3):
        t0 = time.perf_counter()
        run = simulate_arm(cfg, model)
        walls.append(time.perf_counter() - t0)
    print(
        f"Fig. 2 simulation, RK45 rtol {cfg.spec.rtol:g} over {run.t[-1]:g} s: {min(walls):.2f} s wall "
        f"(best of 3; {run.n_rhs} right-hand sides, {run.t.size} output samples)"
    )


if __name__ == "__main__":
    main()
