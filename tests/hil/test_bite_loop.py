"""hil.runtime.loop's two remaining ends of a run (issue 28, round 5): a write the driver refuses, and a
recording that fills. Virtual-time runs of the shipped pendulum on the in-process emulator (real driver,
supervisor, controller), as tests/hil/test_loop_feedback.py does.

- A write that raises a driver fault while torque is on ends the run with that fault's armed reason
  (hil.runtime.outcome's table: a port error is COMM_LOST, exit 3), its message as the detail, after the
  cycles before it were recorded; the failing cycle is timed (read and compute costs, its write's).
- A recording sized for fewer cycles than the run ends it as LIMIT "recording full (max run time
  exceeded)" with every row it could hold, instead of dropping rows silently."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from drivers.errors import PortError
from hil.clock import VirtualClock
from hil.config.app import load_config, with_overrides
from hil.runtime.record import CycleLog
from hil.wiring.experiment import RunOptions, build_experiment
from tests.hil.test_loop_feedback import on_cycle, raise_at_cycle

ROOT = Path(__file__).resolve().parents[2]


def _experiment() -> Any:
    cfg = load_config(ROOT / "configs" / "pendulum.toml")
    cfg = with_overrides(cfg, experiment={"hold_s": 0.2, "realtime": False})
    return build_experiment(cfg, RunOptions(virtual_time=True, duration=0.5), clock=VirtualClock())


class _FailingWrite:
    """The real joint group; its 100th write raises the port error an unplugged adapter gives."""

    def __init__(self, group: Any) -> None:
        self._group, self.writes = group, 0

    def write(self, tau: np.ndarray) -> Any:
        self.writes += 1
        if self.writes == 100:
            raise PortError("/dev/ttyUSB0", "the adapter went away during a write", "plug it back in")
        return self._group.write(tau)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._group, name)


def test_a_write_that_fails_ends_the_run_with_the_faults_armed_reason() -> None:
    exp = _experiment()
    connect, groups = exp.run.connect, []

    def failing() -> Any:
        groups.append(_FailingWrite(connect()))
        return groups[-1]

    exp.run.connect = failing  # type: ignore[method-assign]
    result = exp.execute()
    assert result.reason.name == "COMM_LOST"
    assert "the adapter went away during a write" in result.detail
    assert result.rows.shape[0] == 1 + 99  # the first read, then the 99 cycles written before it
    assert result.stats.cycles == 100  # the cycle whose write failed is timed too
    phases = exp.run.timing.phases
    assert phases.shape[0] == 100 and np.all(np.isfinite(phases)) and np.all((phases >= 0.0) & (phases < 0.5))
    read, compute, write, log = phases[-1]  # its own read, compute and failed write; nothing logged
    assert read > 0.0 and compute >= 0.0 and write >= 0.0 and log == 0.0


def test_a_full_recording_ends_the_run_as_a_limit_keeping_every_row() -> None:
    exp = _experiment()
    run = exp.run
    run.cycles = CycleLog(run.layout, run.sink, 60)
    result = exp.execute()
    assert result.reason.name == "LIMIT"
    assert result.detail.startswith("recording full (max run time exceeded)")
    assert result.rows.shape[0] == 60


def _last_cycles_costs(exp: Any) -> np.ndarray:
    """The timing log's per-cycle phase costs (read, compute, write, log) [s]."""
    return exp.run.timing.phases


def test_the_cycle_a_controller_fault_ends_is_timed_with_its_own_read_and_compute() -> None:
    """The cycle whose controller raised: its read and its compute are perf_counter differences of that
    cycle (finite, >= 0, far below a second: a sum of two readings would be the machine's uptime), and it
    wrote and logged nothing (0, not NaN)."""
    exp = _experiment()
    raise_at_cycle(exp, 100)
    assert exp.execute().reason.name == "CONTROL_ERROR"
    phases = _last_cycles_costs(exp)
    assert phases.shape[0] == 100
    read, compute, write, log = phases[-1]
    assert 0.0 < read < 0.5 and 0.0 <= compute < 0.5 and (write, log) == (0.0, 0.0)


def test_the_read_that_ends_the_run_and_each_missed_read_are_timed() -> None:
    """The servo muted after cycle 100: each missed read's row has its read cost and a finite log cost;
    the read that raised COMM_LOST (no row) is timed with its read only."""
    exp = _experiment()
    on_cycle(exp, 100, lambda: exp.emulator.faults.mute(1))
    assert exp.execute().reason.name == "COMM_LOST"
    phases = _last_cycles_costs(exp)
    assert np.all(np.isfinite(phases)) and np.all((phases >= 0.0) & (phases < 0.5))
    read, compute, write, log = phases[-1]
    assert read > 0.0 and (compute, write, log) == (0.0, 0.0, 0.0)


def test_every_cycle_of_a_run_to_its_end_is_timed_and_the_last_wrote_nothing() -> None:
    """A run to its duration: every cycle's four costs are perf_counter differences of that cycle (finite,
    >= 0, far below a second), and the cycle the supervisor ended (DURATION) read and computed but neither
    wrote nor logged."""
    exp = _experiment()
    assert exp.execute().reason.name == "DURATION"
    phases = exp.run.timing.phases
    assert phases.shape[0] > 400 and np.all(np.isfinite(phases)) and np.all((phases >= 0.0) & (phases < 0.5))
    read, compute, write, log = phases[-1]
    assert read > 0.0 and compute >= 0.0 and (write, log) == (0.0, 0.0)
