"""Cost of the emulated plant per emulated millisecond, advanced in 1 ms calls as the emulator does at 1 kHz.

Cases: a held duty (PWM mode: Goal PWM is constant between packets), a duty callback asked at every 0.1 ms
step (a servo-side controller such as position mode's PID), the bridge open, the stiction friction variant
and the two-inertia backlash model; then the richest friction, BAM's M6 fit of the MX-64 (Stribeck,
directional load-dependent and quadratic terms, `sim_backend.presets`), rigid and with backlash. Prints the
median over repeats of one emulated second each, with the min and max. The pendulum under a held duty
swings and sticks (exact sticking: steps at rest are cheap), so the M6 cases start it moving.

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
from sim_backend.presets import preset_params

EMULATED_S = 1.0
REPEATS = 5


def _pd(s: PhysicsState) -> float:
    return -1.5 * (s.theta - 1.0) - 0.05 * s.omega


def _cost_us_per_ms(params: PhysicsParams, duty: DutySource) -> tuple[list[float], list[float]]:
    """(wall, CPU) microseconds per emulated ms, one entry per repeat. The CPU time (process_time) is the
    figure to compare on a shared machine: it does not count the time the process waited for a core."""
    wall, cpu = [], []
    n = round(EMULATED_S * 1000)
    for _ in range(REPEATS):
        plant = ServoPhysics(params, theta0=0.5)
        advance = plant.advance_to
        t0, c0 = time.perf_counter(), time.process_time()
        for k in range(1, n + 1):
            advance(k * 1e-3, duty)
        wall.append((time.perf_counter() - t0) / n * 1e6)
        cpu.append((time.process_time() - c0) / n * 1e6)
    return wall, cpu


def main() -> None:
    pendulum = PhysicsParams(load=PendulumLoad())
    stiction = PhysicsParams(load=PendulumLoad(), friction=FrictionParams(coulomb=0.03, stiction=0.06))
    bare = PhysicsParams(load=InertiaLoad(inertia=1e-3))
    backlash = PhysicsParams(load=PendulumLoad(), friction=FrictionParams(backlash=math.radians(0.33)))
    m6 = preset_params("bam-mx64-m6", load=PendulumLoad(mass=0.3, length=0.2))
    m6_backlash = preset_params(
        "bam-mx64-m6", load=PendulumLoad(mass=0.3, length=0.2), backlash=math.radians(0.33)
    )
    cases: list[tuple[str, PhysicsParams, DutySource | Callable[[PhysicsState], float]]] = [
        ("pendulum, held duty 0.2", pendulum, 0.2),
        ("pendulum, torque off", pendulum, None),
        ("pendulum, duty callback per step", pendulum, _pd),
        ("pendulum + stiction, held duty", stiction, 0.2),
        ("bare inertia, held duty 1.0", bare, 1.0),
        ("pendulum + 0.33 deg backlash, held duty", backlash, 0.2),
        ("MX-64 M6 (richest friction), held duty", m6, 0.2),
        ("MX-64 M6, duty callback per step", m6, _pd),
        ("MX-64 M6 + 0.33 deg backlash, held duty", m6_backlash, 0.2),
    ]
    print(f"physics cost per emulated ms (step 0.1 ms, 1 ms calls, median of {REPEATS} x {EMULATED_S} s)")
    for name, params, duty in cases:
        wall, cpu = _cost_us_per_ms(params, duty)
        print(
            f"  {name:44s} median {statistics.median(wall):6.1f} us/ms"
            f"  (min {min(wall):5.1f}, max {max(wall):5.1f})  cpu median {statistics.median(cpu):6.1f} us/ms"
        )


if __name__ == "__main__":
    main()
