"""The shipped pendulum run against a true motor off the controller's model, at every sign corner.

    python tools/motor_grid.py                      # the gains of configs/pendulum.toml
    python tools/motor_grid.py controller.k1=5 controller.k2=10

For each of the 16 corners k_t, k_e, R at +-12 % and friction (Coulomb, viscous) at +-15 % of [motor],
three virtual-time runs through the real driver and emulator: the default start, a moving start
(theta0 0.6 rad released 0.15 s before the first read) and a true bob mass and damping +20 %. Prints
each run's exit reason and settling time, then the count that did not complete. About 3 minutes.
The shipped gains now come from `tbg-hil gains` (docs/gains.md); this grid checks them (docs/testing.md).
The emulated MX-28's datasheet backlash (0.00576 rad) is on by default; rigid: add
emulator.plant.friction.backlash=0.
"""

from __future__ import annotations

import itertools
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hil.clock import VirtualClock  # noqa: E402
from hil.config.app import AppConfig, load_config, with_overrides  # noqa: E402
from hil.wiring import RunOptions, build_experiment  # noqa: E402


def run(cfg: AppConfig, swing_s: float = 0.0) -> tuple[str, float | None]:
    clock = VirtualClock()
    exp = build_experiment(cfg, RunOptions(virtual_time=True), clock=clock)
    clock.advance(swing_s)  # the pendulum swings freely meanwhile
    summary = exp.execute().summary
    return summary["exit_reason"], summary.get("settling_time")


def corner_plant(motor: dict[str, Any], signs: tuple[int, ...]) -> dict[str, Any]:
    sk, se, sr, sf = signs
    return {
        "motor": {
            "k_t": motor["k_t"] * (1 + 0.12 * sk),
            "k_e": motor["k_e"] * (1 + 0.12 * se),
            "resistance": motor["R"] * (1 + 0.12 * sr),
        },
        "friction": {
            "coulomb": motor["friction_coulomb"] * (1 + 0.15 * sf),
            "viscous": motor["friction_viscous"] * (1 + 0.15 * sf),
        },
    }


def main(overrides: list[str]) -> int:
    cfg = load_config(ROOT / "configs" / "pendulum.toml", overrides)
    cfg = with_overrides(cfg, experiment={"hold_s": 1.0, "realtime": False})
    m, pend = cfg.motor, cfg.raw["emulator"]["plant"]["pendulum"]
    heavy = {"mass": pend["mass"] * 1.2, "damping": pend["damping"] * 1.2}
    st = cfg.law_params["super_twisting"]
    print(f"law {cfg.controller.law}; super-twisting k1 = {st.k1}, k2 = {st.k2}")
    missed = {"default": 0, "moving": 0, "mass +20 %": 0}
    for signs in itertools.product([1, -1], repeat=4):
        base = with_overrides(cfg, emulator={"plant": corner_plant(m, signs)})
        runs = {
            "default": run(base),
            "moving": run(with_overrides(base, emulator={"theta0": 0.6}), 0.15),
            "mass +20 %": run(with_overrides(base, emulator={"plant": {"pendulum": heavy}})),
        }
        cells = []
        for name, (reason, settling) in runs.items():
            missed[name] += reason != "completed"
            cells.append(f"{name} {reason} {settling if settling is None else round(settling, 3)}")
        print(f"k_t/k_e/R/friction signs {signs}: " + "; ".join(cells), flush=True)
    print("not completed, of 16 each:", missed)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
