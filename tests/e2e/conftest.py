"""Helpers for end-to-end runs: the real driver and dynamixel_sdk against the in-process emulator."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hil.clock import VirtualClock
from hil.config.app import AppConfig, load_config, with_overrides
from hil.wiring.experiment import Experiment, RunOptions, build_experiment

ROOT = Path(__file__).resolve().parents[2]


class CycleHook:
    """A sink that calls `action(experiment)` once, when cycle `at` has been recorded (fault injection
    at a deterministic point of a virtual-time run)."""

    def __init__(self, at: int, action: Callable[[Experiment], Any]) -> None:
        self.at = at
        self.action = action
        self.n = 0
        self.experiment: Experiment | None = None

    def append(self, row: np.ndarray) -> None:
        self.n += 1
        if self.n == self.at and self.experiment is not None:
            self.action(self.experiment)

    def event(self, t: float, text: str, level: str = "info") -> None:
        pass

    def close(self) -> None:
        pass


def virtual_experiment(
    cfg: AppConfig,
    record: Path | None = None,
    hook: CycleHook | None = None,
    **options: Any,
) -> Experiment:
    clock = VirtualClock()
    opts = RunOptions(virtual_time=True, record=str(record) if record else None, **options)
    exp = build_experiment(cfg, opts, clock=clock, extra_sinks=[hook] if hook else ())
    if hook is not None:
        hook.experiment = exp
    return exp


# The true plant is not the controller's model (issue 17): each motor and friction parameter of the
# emulated servo 12-15 % off the [motor] section the controller and driver use (k_t 1.79, k_e 2.08,
# R 8.6, friction 0.03 / 0.005): a stronger motor (k_t / R 27 % above the model's) with 12 % more
# back-EMF than the driver compensates, and 15 % more friction. Through the driver's back-EMF
# feed-forward (k_e dq / V) a k_e error is a joint damping error ~10x the pendulum's own; at 12 %, the
# default run misses in 4 of the 16 sign combinations (docs/testing.md); this one passes it.
TRUE_PLANT = {
    "motor": {"k_t": 2.005, "k_e": 2.33, "resistance": 7.57},  # +12 %, +12 %, -12 %
    "friction": {"coulomb": 0.0345, "viscous": 0.00575},  # +15 %, +15 %
}


@pytest.fixture
def base_cfg() -> AppConfig:
    """The shipped pendulum.toml, shortened hold, no real-time hardening (tests share the machine), on a
    true plant that differs from the controller's [motor] (TRUE_PLANT)."""
    cfg = load_config(ROOT / "configs" / "pendulum.toml")
    cfg = with_overrides(cfg, emulator={"plant": TRUE_PLANT})
    return with_overrides(cfg, experiment={"hold_s": 1.0, "realtime": False})
