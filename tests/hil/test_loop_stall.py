"""A stall the process did not see is in the loop figures (issue 26, item 7): the process stopped for
500 ms (SIGSTOP, a VM pause) runs no cycle boundary, but the clock moves on. Deterministic: the injected
VirtualClock jumps 0.5 s between two cycles (the emulator shares it, so the servo's 300 ms Bus Watchdog
(pendulum.toml) sees 0.5 s of silence and trips, as a real one does).

Before: the cycle that found the trip ended the run unrecorded, so the figures showed a 1 ms max period
for a run that had stopped for half a second, and the stop's detail did not say the process had stalled.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hil.clock import VirtualClock
from hil.config.app import AppConfig, load_config, with_overrides
from hil.runtime.outcome import ExitReason
from hil.telemetry import COLUMN_INDEX
from hil.wiring.experiment import RunOptions, build_experiment

ROOT = Path(__file__).resolve().parents[2]
AT = 1500  # the jump comes after this cycle: 1.5 s into the 3 s move
JUMP_S = 0.5


class Jump:
    """A sink that jumps the clock `dt` once, after cycle `at` has been recorded: between two cycles."""

    def __init__(self, clock: VirtualClock, at: int, dt: float) -> None:
        self.clock, self.at, self.dt = clock, at, dt
        self.n = 0
        self.t_jump = math.nan

    def append(self, row: np.ndarray) -> None:
        self.n += 1
        if self.n == self.at:
            self.t_jump = self.clock.now()
            self.clock.advance(self.dt)

    def event(self, t: float, text: str, level: str = "info") -> None:
        pass

    def close(self) -> None:
        pass


def run_jumping(cfg: AppConfig, at: int = AT) -> tuple[Any, Jump]:
    clock = VirtualClock()
    jump = Jump(clock, at, JUMP_S)
    exp = build_experiment(cfg, RunOptions(virtual_time=True), clock=clock, extra_sinks=[jump])
    return exp.execute(), jump


@pytest.fixture
def cfg() -> AppConfig:
    cfg = load_config(ROOT / "configs" / "pendulum.toml")
    return with_overrides(cfg, experiment={"hold_s": 1.0, "realtime": False})


def test_a_half_second_stall_is_in_the_loop_figures_and_named(cfg: AppConfig) -> None:
    res, jump = run_jumping(cfg)
    period = 1.0 / cfg.experiment.rate_hz
    # the servo's Bus Watchdog (300 ms) saw the silence: the run ends on it, at the first cycle after
    assert res.reason is ExitReason.WATCHDOG, res.detail
    loop = res.summary["loop"]
    # the next cycle starts on the first deadline after the jump: JUMP_S after cycle AT, or one period
    # more when the jump's end rounds to just past that deadline
    assert JUMP_S * 1e6 - 1.0 <= loop["period_max_us"] <= (JUMP_S + period) * 1e6 + 1.0
    assert loop["stall_max_ms"] == pytest.approx(loop["period_max_us"] / 1e3, abs=1e-6)
    assert loop["stall_at_s"] == pytest.approx(jump.t_jump, abs=1e-9)
    # the deadlines inside the jump were skipped and counted, not caught up
    assert loop["overruns"] >= round(JUMP_S / period) - 1
    # the cycle that found the trip is counted: AT rows were recorded before the jump, the first read
    # (before the loop) and AT - 1 loop cycles, so AT loop cycles in all
    assert loop["cycles"] == AT
    # named as a stall of the process, not the bus
    assert "the process was stalled" in res.detail and "held up on the way" not in res.detail
    assert f"did not run for {loop['stall_max_ms']:.0f} ms from t = {jump.t_jump:.3f} s" in res.detail
    assert any("the process was stalled" in n for n in res.summary["notes"])
    assert res.stop_confirmed


def test_a_stall_the_run_survives_is_noted_not_blamed(cfg: AppConfig) -> None:
    """No Bus Watchdog (watchdog_s 0) and the jump during the hold: the run completes; the figures and a
    note still show the stall; the outcome and its detail are the plan's."""
    cfg = with_overrides(cfg, experiment={"watchdog_s": 0.0})
    res, jump = run_jumping(cfg, at=3200)  # 0.2 s into the 1 s hold: 0.3 s of it left after the jump
    assert res.reason is ExitReason.COMPLETED, res.detail
    assert "stalled" not in res.detail
    loop = res.summary["loop"]
    assert loop["stall_max_ms"] >= JUMP_S * 1e3 and loop["period_max_us"] >= JUMP_S * 1e6
    assert loop["stall_at_s"] == pytest.approx(jump.t_jump, abs=1e-9)
    assert any(f"did not run for {loop['stall_max_ms']:.0f} ms" in n for n in res.summary["notes"])
    t = res.rows[:, COLUMN_INDEX["t"]]
    assert np.max(np.diff(t)) * 1e6 == pytest.approx(loop["period_max_us"], abs=1e-3)  # the rows agree


def test_a_loop_without_stalls_reports_none(cfg: AppConfig) -> None:
    clock = VirtualClock()
    res = build_experiment(cfg, RunOptions(virtual_time=True), clock=clock).execute()
    assert res.reason is ExitReason.COMPLETED, res.detail
    loop = res.summary["loop"]
    assert loop["stall_max_ms"] == pytest.approx(1.0, abs=1e-6)  # one period: no cycle was late
    assert not any("stalled" in n for n in res.summary["notes"])


def test_a_stall_between_the_read_and_the_write_is_not_blamed_on_the_bus(cfg: AppConfig) -> None:
    """The process stops after a cycle's read, before its write: the driver's next packets go out 1 ms
    apart, so by its own gaps the trip looks like "packets held up on the way"; the clock saw the loop
    stop for 0.5 s, and that is what the detail says."""
    clock = VirtualClock()
    exp = build_experiment(cfg, RunOptions(virtual_time=True), clock=clock)
    real, calls = exp.run.controller.update, []

    def update(t: float, states: Any) -> Any:
        calls.append(t)
        if len(calls) == AT:
            clock.advance(JUMP_S)  # between this cycle's read and its write
        return real(t, states)

    exp.run.controller.update = update  # type: ignore[method-assign]
    res = exp.execute()
    assert res.reason is ExitReason.WATCHDOG, res.detail
    assert "held up on the way" not in res.detail
    assert "the process was stalled" in res.detail and "bus watchdog tripped" in res.detail
    assert res.summary["loop"]["stall_max_ms"] >= JUMP_S * 1e3


def test_a_stall_inside_a_bus_read_is_said_to_be_either(
    cfg: AppConfig, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The loop stuck 400 ms inside one read (measured by perf_counter: a real 400 ms sleep, with the
    clock moved on as much): a blocked USB adapter and a stopped process look alike there, so the detail
    says both, and not "not the bus"."""
    from drivers.servo import TorqueServo

    clock = VirtualClock()
    block_s = 0.4
    state = {"n": 0}
    real_read = TorqueServo.read

    def read(self: TorqueServo) -> Any:
        state["n"] += 1
        if state["n"] == AT:
            time.sleep(block_s)
            clock.advance(block_s)
        return real_read(self)

    monkeypatch.setattr(TorqueServo, "read", read)
    res = build_experiment(cfg, RunOptions(virtual_time=True), clock=clock).execute()
    assert res.reason is ExitReason.WATCHDOG, res.detail
    assert (
        "inside one bus read or write: a stalled USB adapter (or the in-process emulator's catch-up), or "
        "the process was stalled" in res.detail
    )
    assert "not the bus" not in res.detail
    assert res.summary["loop"]["stall_max_ms"] >= block_s * 1e3 - 1e-6
