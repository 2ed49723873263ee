"""Wall time of the whole Fig. 1 comparison: tuning of all six baselines plus the sweep of all seven
controllers over 101 initial conditions (40 s at dt = 0.5 ms). Target: <= 20 s on the project machine."""

from __future__ import annotations

import os
import time

from hil.offline.compare import CompareConfig, run_comparison


def main() -> None:
    cfg = CompareConfig()
    t0 = time.perf_counter()
    cpu0 = time.process_time()
    comp = run_comparison(cfg)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - cpu0
    steps = round(cfg.sweep.t_end / cfg.sweep.dt)
    systems = len(comp.results) * cfg.sweep.points
    print(
        f"compare: {len(comp.results)} controllers x {cfg.sweep.points} initial conditions, "
        f"{steps} Euler steps"
    )
    print(f"  tuning  {comp.tuning_seconds:6.2f} s wall")
    print(
        f"  sweep   {comp.sweep_seconds:6.2f} s wall ({comp.sweep_seconds / steps * 1e6:.0f} us per step "
        f"for {systems} systems)"
    )
    print(
        f"  total   {wall:6.2f} s wall, {cpu:6.2f} s CPU (target <= 20 s wall); "
        f"load avg {os.getloadavg()[0]:.2f}"
    )


if __name__ == "__main__":
    main()
