"""Cost of the emulated plant per emulated millisecond, advanced in 1 ms calls as the emulator does at 1 kHz.

Cases: a held duty (PWM mode: Goal PWM is constant between packets), a duty callback asked at every 0.1 ms
step (a servo-side controller such as position mode's PID), the bridge open, the stiction friction variant
and the two-inertia backlash model. Prints the median over repeats of one emulated second each, with the
min and max.

Run: /work/venv/bin/python benchmarks/bench_physics.py
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable

from sim_backend.physics import (
    DutySource,
    FrictionParams,
    InertiaLoad,
    PendulumLoad,
    PhysicsParams,
    PhysicsState,
    ServoPhysics,
)

EMULATED_S = 1.0
REPEATS = 5


def _pd(s: PhysicsState) -> float:
    return -1.5 * (s.theta - 1.0) - 0.05 * s.omega


def _cost_us_per_ms(params: PhysicsParams, duty: DutySource) -> list[float]:
    costs = []
    n = round(EMULATED_S * 1000)
    for _ in range(REPEATS):
        plant = ServoPhysics(params, theta0=0.5)
        advance = plant.advance_to
        t0 = time.perf_counter()
        for k in range(1, n + 1):
            advance(k * 1e-3, duty)
        costs.append((time.perf_counter() - t0) / n * 1e6)
    return costs


def main() -> None:
    pendulum = PhysicsParams(load=PendulumLoad())
    stiction = PhysicsParams(load=PendulumLoad(), friction=FrictionParams(coulomb=0.03, stiction=0.06))
    bare = PhysicsParams(load=InertiaLoad(inertia=1e-3))
    backlash = PhysicsParams(load=PendulumLoad(), friction=FrictionParams(backlash=math.radians(0.33)))
    cases: list[tuple[str, PhysicsParams, DutySource | Callable[[PhysicsState], float]]] = [
        ("pendulum, held duty 0.2", pendulum, 0.2),
        ("pendulum, torque off", pendulum, None),
        ("pendulum, duty callback per step", pendulum, _pd),
        ("pendulum + stiction, held duty", stiction, 0.2),
        ("bare inertia, held duty 1.0", bare, 1.0),
        ("pendulum + 0.33 deg backlash, held duty", backlash, 0.2),
    ]
    print(f"physics cost per emulated ms (step 0.1 ms, 1 ms calls, median of {REPEATS} x {EMULATED_S} s)")
    for name, params, duty in cases:
        costs = _cost_us_per_ms(params, duty)
        print(
            f"  {name:42s} median {statistics.median(costs):6.1f} us/ms"
            f"  (min {min(costs):5.1f}, max {max(costs):5.1f})"
        )


if __name__ == "__main__":
    main()
