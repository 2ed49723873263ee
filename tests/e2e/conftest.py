"""Helpers for end-to-end runs: the real driver and dynamixel_sdk against the in-process emulator."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hil.clock import VirtualClock
from hil.config import AppConfig, load_config
from hil.experiment import Experiment, RunOptions, build_experiment, with_overrides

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


@pytest.fixture
def base_cfg() -> AppConfig:
    """The shipped pendulum.toml, shortened hold, no real-time hardening (tests share the machine)."""
    cfg = load_config(ROOT / "configs" / "pendulum.toml")
    return with_overrides(cfg, experiment={"hold_s": 1.0, "realtime": False})
