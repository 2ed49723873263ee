"""A late reply is never taken as fresh (issue 11, Deliver 6), in process, virtual time.

sim_backend's `delay_next(k, 0.1, late="next_request")` holds a status packet 100 ms and delivers it inside
the next transaction after that, ahead of that transaction's own reply: the same ID, length and
instruction, as on a real bus. The test compares every recorded angle with the emulator's true angle at
that cycle (its physics, not the bus): a 100 ms old state during the move is ~0.15 rad off, a fresh one
within the encoder's resolution.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from drivers.servo_slot import WIDE_START
from hil.clock import VirtualClock
from hil.config.app import AppConfig, with_overrides
from hil.runtime.outcome import ExitReason
from hil.telemetry import COLUMN_INDEX
from hil.wiring.experiment import Experiment, RunOptions, build_experiment

from .conftest import virtual_experiment

MID = 1500  # 1.5 s into the 3 s move: the pendulum moves at ~1.5 rad/s
ENCODER = 2 * np.pi / 4096  # MX-28 Present Position resolution [rad]


class TruthSink:
    """Records (recorded theta, true theta) per cycle and runs `action` at cycle `at`."""

    def __init__(self, at: int, action: Any) -> None:
        self.at, self.action = at, action
        self.exp: Experiment | None = None
        self.pairs: list[tuple[float, float]] = []

    def append(self, row: np.ndarray) -> None:
        assert self.exp is not None
        self.pairs.append((row[COLUMN_INDEX["theta"]], self.exp.emulator.servo(1).true_state().theta))
        if len(self.pairs) == self.at:
            self.action(self.exp)

    def event(self, t: float, text: str, level: str = "info") -> None:
        pass

    def close(self) -> None:
        pass


def run_with(cfg: AppConfig, at: int, action: Any) -> tuple[Any, np.ndarray]:
    sink = TruthSink(at, action)
    exp = build_experiment(cfg, RunOptions(virtual_time=True), clock=VirtualClock(), extra_sinks=[sink])
    sink.exp = exp
    res = exp.execute()
    return res, np.array(sink.pairs)


def on_request(exp: Experiment, k: int, action: Any) -> None:
    """Run `action()` just before the emulated bus hears the k-th instruction packet the host writes."""
    bus = exp.emulator
    receive = bus.receive
    seen = [0]

    def tap(data: bytes, baud: int, t: float | None = None) -> None:
        seen[0] += 1
        if seen[0] == k:
            action()
        receive(data, baud, t)

    bus.receive = tap


@pytest.fixture
def cfg(base_cfg: AppConfig) -> AppConfig:
    return with_overrides(base_cfg, experiment={"hold_s": 0.3})


@pytest.mark.parametrize("k", [1, 3])
def test_a_reply_100_ms_late_is_a_missed_read_not_a_fresh_state(cfg: AppConfig, k: int) -> None:
    res, pairs = run_with(cfg, MID, lambda e: e.emulator.faults.delay_next(k, 0.1, late="next_request"))
    assert res.reason is ExitReason.COMPLETED, res.detail
    assert res.summary["missed_reads"] >= k
    measured = np.isfinite(pairs[:, 0])
    assert (~measured).sum() == res.summary["missed_reads"]
    # every state acted on is this cycle's: within the encoder step (+ 1 ms of motion) of the truth
    err = np.abs(pairs[measured, 0] - pairs[measured, 1])
    assert err.max() < 2 * ENCODER + 2e-3 * 2.0, (err.argmax(), err.max())


def test_a_late_widened_reply_saying_reset_is_not_a_hardware_error(cfg: AppConfig) -> None:
    """A widened read (Torque Enable .. Present Temperature) whose reply is late and carries Bus Watchdog
    0 (as after a reset), delivered to the next widened read: v1 said "servo reset itself"."""
    state: dict[str, Any] = {}

    def arm(exp: Experiment) -> None:
        bus = exp.emulator
        receive = bus.receive

        def tap(data: bytes, baud: int, t: float | None = None) -> None:
            wide_read = data[7] == 0x02 and (data[8] | data[9] << 8) == WIDE_START
            if wide_read and "done" not in state:
                state["done"] = True
                servo = bus.servo(1)
                keep = servo.register("Bus Watchdog")
                servo.poke("Bus Watchdog", 0)  # this reply says "reset" ...
                bus.faults.delay_next(1, 0.1, late="next_request")  # ... and comes 100 ms late
                receive(data, baud, t)
                servo.poke("Bus Watchdog", keep)  # the servo itself never reset
                return
            receive(data, baud, t)

        bus.receive = tap

    res, pairs = run_with(cfg, MID, arm)
    assert state.get("done")
    assert res.reason is ExitReason.COMPLETED, res.detail
    assert res.summary["missed_reads"] >= 1
    measured = np.isfinite(pairs[:, 0])
    assert np.abs(pairs[measured, 0] - pairs[measured, 1]).max() < 2 * ENCODER + 4e-3


@pytest.mark.parametrize("k", range(1, 41))
def test_a_late_reply_during_set_up_is_never_a_hardware_or_model_error(base_cfg: AppConfig, k: int) -> None:
    """The reply to the k-th packet of the run (set-up: ping, firmware, the verified writes) 100 ms late."""
    exp = virtual_experiment(with_overrides(base_cfg, experiment={"hold_s": 0.1}), duration=0.05)
    faults = exp.emulator.faults
    on_request(exp, k, lambda: faults.delay_next(1, 0.1, late="next_request"))
    res = exp.execute()
    assert faults.injected["delay"] == 1
    assert res.reason in (ExitReason.DURATION, ExitReason.COMM_LOST, ExitReason.SETUP_ERROR), res.detail
    assert "model number" not in res.detail and "reset itself" not in res.detail
    assert exp.emulator.servo(1).register("Torque Enable") == 0
