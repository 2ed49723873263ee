"""The real-time hardening's one-time costs come before torque goes on (hil.runtime.run).

`realtime_hardening` runs a full garbage collection, freezes the heap and moves the process to one CPU:
25-65 ms on this machine's loaded host, more beside a pip install. Done after arming, that is silence on
the bus while the servo is armed, and CI's real-time `tbg-hil run` once stopped on its 300 ms Bus
Watchdog ("host silent for 449 ms" at the first cycle). So the hardening must already be in force when
the Torque Enable write goes out, and still be when the loop's first cycle runs.

The run is virtual time (the hardening is off there by default); the spec is switched to real-time
hardening, which on a host without CAP_SYS_NICE applies the collector's freeze and the affinity and
notes that SCHED_FIFO was not granted. Bites: with the hardening entered after `supervisor.enable`, as it
was, the first assertion fails.
"""

from __future__ import annotations

import dataclasses
import gc
from pathlib import Path
from typing import Any

from hil.clock import VirtualClock
from hil.config.app import load_config, with_overrides
from hil.wiring.experiment import RunOptions, build_experiment

ROOT = Path(__file__).resolve().parents[2]


def test_the_collector_is_frozen_and_off_when_torque_goes_on_and_at_the_first_cycle() -> None:
    cfg = load_config(ROOT / "configs" / "pendulum.toml")
    cfg = with_overrides(cfg, experiment={"hold_s": 0.1, "realtime": False})
    exp = build_experiment(cfg, RunOptions(virtual_time=True, duration=0.2), clock=VirtualClock())
    run = exp.run
    run.spec = dataclasses.replace(run.spec, realtime=True)
    seen: dict[str, tuple[bool, int]] = {}
    enable, update = run.supervisor.enable, run.controller.update

    def enable_seen(group: Any) -> None:
        seen["enable"] = (gc.isenabled(), gc.get_freeze_count())
        enable(group)

    def update_seen(t: float, states: Any) -> Any:
        seen.setdefault("first cycle", (gc.isenabled(), gc.get_freeze_count()))
        return update(t, states)

    run.supervisor.enable = enable_seen  # type: ignore[method-assign]
    run.controller.update = update_seen  # type: ignore[method-assign]
    assert gc.isenabled()
    result = exp.execute()
    assert result.reason.name in ("DURATION", "COMPLETED"), result.detail
    for when in ("enable", "first cycle"):
        enabled, frozen = seen[when]
        assert not enabled and frozen > 0, (when, seen)
    assert gc.isenabled() and gc.get_freeze_count() == 0  # restored after the run
