"""What the loop reports to the supervisor is what was written (hil.runtime.loop, issue 28).

A virtual-time run of the shipped pendulum on the in-process emulator (real driver, real supervisor,
real controller) with a move too fast for the servo (tau_s = 0.6 s, --force), so that the driver's PWM
limit clips part of the move while the supervisor's torque clamp mostly does not. Pass-through recorders
around the real group's `write`, the supervisor's `check` and `written` and the controller's `written`
log each cycle; the test then checks, cycle by cycle:

- the supervisor is told exactly the saturation of the JointCommand the driver returned for that cycle's
  write (which feeds its next cycle's clamp trip);
- the controller's anti-windup is told that saturation OR the supervisor's clamp of the same cycle, with
  the torque the supervisor passed on (its verdict, not the controller's raw demand);
- what was written is the verdict's torque, and the recorded row of that cycle holds it, with the
  saturation the controller was told and the cycle's own phase costs.

Bites (checked by hand, issue 28): with `supervisor.written(verdict.clamped)` in run_loop, both
cases fail (the supervisor told the clamp, not the driver's saturation); with the controller told
`sent.saturated` only (its anti-windup blind to the clamp), the torque_max = 0.25 case fails; reverted.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hil.clock import VirtualClock
from hil.config.app import load_config, with_overrides
from hil.telemetry.schema import Phase
from hil.wiring.experiment import RunOptions, build_experiment

ROOT = Path(__file__).resolve().parents[2]


class _Recorded:
    """The real joint group, its write's result kept (every other attribute passes through)."""

    def __init__(self, group: Any, log: list[tuple[str, Any]]) -> None:
        self._group, self._log = group, log

    def write(self, tau: np.ndarray) -> Any:
        sent = self._group.write(tau)
        self._log.append(("write", (np.array(tau, dtype=float), sent)))
        return sent

    def __getattr__(self, name: str) -> Any:
        return getattr(self._group, name)


def _recording(obj: Any, name: str, tag: str, log: list[tuple[str, Any]]) -> None:
    real = getattr(obj, name)

    def wrapper(*args: Any) -> Any:
        out = real(*args)
        log.append((tag, (tuple(np.array(a, copy=True) for a in args), out)))
        return out

    setattr(obj, name, wrapper)


def _phase_costs_are_this_cycles(stats: Any, cycles: int) -> None:
    """The timing log's per-phase p99 costs are perf_counter differences of one cycle: finite, >= 0 and
    far below a second (a sum of two perf_counter readings would be the machine's uptime)."""
    assert stats.cycles == cycles
    for name in ("read_p99_us", "compute_p99_us", "write_p99_us"):
        assert 0.0 <= getattr(stats, name) < 5e5, (name, getattr(stats, name))


# torque_max 0 (the servo's capability at rest): the PWM limit clips part of the move below the clamp;
# 0.25 N m: the clamp clips part of it and the PWM never saturates
def on_cycle(exp: Any, n: int, act: Any) -> list[float]:
    """`act()` runs at the controller's n-th update, before it (a fault injected mid-run); the times of
    its updates, as they come."""
    real, calls = exp.run.controller.update, []

    def update(t: float, states: Any) -> Any:
        calls.append(t)
        if len(calls) == n:
            act()
        return real(t, states)

    exp.run.controller.update = update  # type: ignore[method-assign]
    return calls


def raise_at_cycle(exp: Any, n: int) -> list[float]:
    """The experiment's controller raises ZeroDivisionError at its n-th update (a controller fault)."""

    def boom() -> None:
        raise ZeroDivisionError(f"boom at cycle {n}")

    return on_cycle(exp, n, boom)


@pytest.mark.parametrize("torque_max", [0.0, 0.25])
def test_the_supervisor_and_the_controller_are_told_what_the_driver_wrote(torque_max: float) -> None:
    cfg = load_config(ROOT / "configs" / "pendulum.toml")
    cfg = with_overrides(cfg, experiment={"tau_s": 0.6, "hold_s": 0.2, "realtime": False})
    cfg = with_overrides(cfg, limits={"torque_max": torque_max})
    exp = build_experiment(cfg, RunOptions(virtual_time=True, force=True, duration=0.9), clock=VirtualClock())
    log: list[tuple[str, Any]] = []
    run = exp.run
    connect = run.connect
    run.connect = lambda: _Recorded(connect(), log)  # type: ignore[method-assign]
    _recording(run.supervisor, "check", "check", log)
    _recording(run.supervisor, "written", "sup", log)
    _recording(run.controller, "written", "ctrl", log)
    result = exp.execute()

    cycles = [k for k, (tag, _) in enumerate(log) if tag == "write"]
    assert len(cycles) > 200, result.detail  # until the tracking limit stops the run
    saturated_below_clamp = clamped_only = 0
    for k in cycles:
        (_, (_args, verdict)), (_, (tau, sent)) = log[k - 1], log[k]
        assert log[k - 1][0] == "check" and log[k + 1][0] == "sup" and log[k + 2][0] == "ctrl", k
        np.testing.assert_array_equal(tau, verdict.tau)  # the verdict's torque is what was written
        (told,), _ = log[k + 1][1]
        np.testing.assert_array_equal(told, sent.saturated)  # the supervisor: the driver's saturation
        (sat, tau_ctrl), _ = log[k + 2][1]
        np.testing.assert_array_equal(sat, sent.saturated | verdict.clamped)
        np.testing.assert_array_equal(tau_ctrl, verdict.tau)
        saturated_below_clamp += int(np.any(sent.saturated & ~verdict.clamped))
        clamped_only += int(np.any(verdict.clamped & ~sent.saturated))
    # the recorded rows: the first read, one per written cycle, then the cycle the supervisor stopped
    rows, col = result.rows, {name: i for i, name in enumerate(result.columns)}
    assert rows.shape[0] == len(cycles) + 2
    for n, k in enumerate(cycles):
        (_, (_args, verdict)), (_, (_tau, sent)) = log[k - 1], log[k]
        row = rows[1 + n]
        assert (
            row[col["tau"]] == verdict.tau[0]
            and row[col["saturated"]] == (verdict.clamped | sent.saturated)[0]
        )
        for cost in ("t_read", "t_compute", "t_write"):  # perf_counter differences of this cycle [s]
            assert 0.0 <= row[col[cost]] < 0.5, (n, cost, row[col[cost]])
    # the stopped cycle is timed too: its start is in the periods (a stall before it shows, issue 26)
    _phase_costs_are_this_cycles(result.stats, len(cycles) + 1)
    last = rows[-1]
    assert (
        last[col["t_write"]] == 0.0
        and 0.0 <= last[col["t_read"]] < 0.5
        and 0.0 <= last[col["t_compute"]] < 0.5
    )
    if torque_max == 0.0:
        assert saturated_below_clamp > 10  # the PWM limit, not the clamp, clipped part of the move
    else:
        assert clamped_only > 10  # the clamp, not the PWM limit, clipped part of the move


def test_a_controller_that_raises_stops_the_run_as_a_control_error_naming_it() -> None:
    """The loop turns a controller's exception into CONTROL_ERROR with its type and message, after
    recording the cycles before it (the safe stop follows through hil.runtime.run)."""
    cfg = load_config(ROOT / "configs" / "pendulum.toml")
    cfg = with_overrides(cfg, experiment={"hold_s": 0.2, "realtime": False})
    exp = build_experiment(cfg, RunOptions(virtual_time=True, duration=0.5), clock=VirtualClock())
    calls = raise_at_cycle(exp, 100)
    result = exp.execute()
    assert result.reason.name == "CONTROL_ERROR"
    assert result.detail == "ZeroDivisionError in the controller: boom at cycle 100"
    assert len(calls) == 100 and result.rows.shape[0] == 1 + 99  # the first read, then 99 written cycles


def test_a_missed_read_is_a_row_without_a_command_in_the_current_phase() -> None:
    """The servo muted after cycle 100: each failed read is one row (NaN state, no torque, its own read
    cost, no compute or write cost, the MOVE phase the schedule is in) until the supervisor's
    max_missed_reads-th consecutive failure ends the run as COMM_LOST (that one read raises: no row, but
    it is timed)."""
    cfg = load_config(ROOT / "configs" / "pendulum.toml")
    cfg = with_overrides(cfg, experiment={"hold_s": 0.2, "realtime": False})
    exp = build_experiment(cfg, RunOptions(virtual_time=True, duration=0.5), clock=VirtualClock())
    on_cycle(exp, 100, lambda: exp.emulator.faults.mute(1))
    result = exp.execute()
    assert result.reason.name == "COMM_LOST"
    rows, col = result.rows, {name: i for i, name in enumerate(result.columns)}
    missed = rows[np.isnan(rows[:, col["theta"]])]
    assert missed.shape[0] == cfg.limits.max_missed_reads - 1
    assert np.all(np.isnan(missed[:, col["tau"]]))
    assert np.all(missed[:, col["t_compute"]] == 0.0) and np.all(missed[:, col["t_write"]] == 0.0)
    assert np.all((missed[:, col["t_read"]] > 0.0) & (missed[:, col["t_read"]] < 0.5))
    assert np.all(missed[:, col["state"]] == int(Phase.MOVE))
    np.testing.assert_allclose(np.diff(missed[:, col["t"]]), 1e-3, atol=1e-9)  # one row per cycle
    assert rows[-1, col["t"]] == missed[-1, col["t"]]  # they are the last rows: the run ended there
    # 4 of ~105 cycles: a missed read's compute or write cost of 1 s would be the p99
    # ... and the read that raised (the run's last cycle, timed though it has no row)
    _phase_costs_are_this_cycles(result.stats, rows.shape[0])
