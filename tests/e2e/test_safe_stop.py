"""The safe stop under signals and lost packets (issue 11, Deliver 1-3), in process and in virtual time.

Signals and faults are injected at a packet of the stop, not by timing: `StopTap` wraps the emulated
bus's `receive` (the seam through which every instruction packet the SDK writes reaches the servos) and
acts when the k-th packet written after the safe stop began has been delivered (or just before it is).
What the test asserts is read from the emulator itself (its true state and registers), the recording
from disk, and the stop order from the raw instruction bytes against the MX-28(2.0) control table:
Goal PWM (100), Torque Enable (64), Bus Watchdog (98).
"""

from __future__ import annotations

import json
import signal
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from drivers.servo import DriverSettings
from hil.commands.run import format_summary
from hil.config.app import AppConfig, with_overrides
from hil.runtime.outcome import STOP_UNCONFIRMED_EXIT, ExitReason
from hil.runtime.run import RunResult
from hil.telemetry import COLUMN_INDEX, load_recording
from hil.wiring.experiment import Experiment

from .conftest import CycleHook, virtual_experiment

WRITE, READ = 0x03, 0x02  # Protocol 2.0 instruction codes (e-manual, Protocol 2.0 "Instruction")
GOAL_PWM, TORQUE_ENABLE, BUS_WATCHDOG = 100, 64, 98
# The confirmed stop (drivers/safe_stop.py): Goal PWM 0, Torque Enable 0, read Torque Enable back; then,
# torque off confirmed, Bus Watchdog 0 and Goal PWM read back (a tripped watchdog ignores Goal writes).
STOP_ORDER = [(WRITE, GOAL_PWM), (WRITE, TORQUE_ENABLE), (READ, TORQUE_ENABLE), (WRITE, BUS_WATCHDOG),
              (READ, GOAL_PWM)]  # fmt: skip


def decode(packet: bytes) -> tuple[int, int]:
    """(instruction, address) of one Protocol 2.0 instruction packet: FF FF FD 00 ID LEN_L LEN_H INST
    P1 P2 ..., the address being P1 | P2 << 8 for READ and WRITE."""
    assert packet[:4] == b"\xff\xff\xfd\x00", packet.hex()
    return packet[7], packet[8] | packet[9] << 8


class StopTap:
    """Wraps `experiment.emulator.receive`: records the packets written once the safe stop began, and
    runs `before[k]` / `after[k]` around the k-th of them (1-based)."""

    def __init__(self, exp: Experiment) -> None:
        self.exp = exp
        self.before: dict[int, Callable[[], Any]] = {}
        self.after: dict[int, Callable[[], Any]] = {}
        self.packets: list[tuple[int, int]] = []
        bus = exp.emulator
        self._receive = bus.receive
        bus.receive = self._tap

    def _tap(self, data: bytes, baud: int, t: float | None = None) -> None:
        if not self.exp.run.supervisor.signals.stopping:
            self._receive(data, baud, t)
            return
        self.packets.append(decode(data))
        k = len(self.packets)
        if k in self.before:
            self.before[k]()
        self._receive(data, baud, t)
        if k in self.after:
            self.after[k]()


@pytest.fixture
def short_cfg(base_cfg: AppConfig) -> AppConfig:
    return with_overrides(base_cfg, experiment={"hold_s": 0.2})


def run(
    cfg: AppConfig, tmp_path: Path, setup: Callable[[StopTap], Any], hook: CycleHook | None = None
) -> tuple[Experiment, RunResult, Path, StopTap]:
    record = tmp_path / "run.parquet"
    exp = virtual_experiment(cfg, record=record, hook=hook, duration=0.3 if hook is None else None)
    tap = StopTap(exp)
    setup(tap)
    return exp, exp.execute(), record, tap


def assert_stopped_and_recorded(exp: Experiment, res: RunResult, record: Path) -> dict[str, Any]:
    """Torque off in the emulator's truth, the Parquet file complete, the JSON summary written."""
    servo = exp.emulator.servo(1)
    exp.clock.advance(0.01)  # type: ignore[attr-defined]  # let the emulated bridge act on it
    true = servo.true_state()
    assert not true.torque_enable and true.bridge_open
    cols = load_recording(record)
    assert not record.with_name(record.name + ".partial.arrows").exists()
    assert cols["t"].size == res.rows.shape[0] == res.summary["cycles"] > 0
    np.testing.assert_array_equal(cols["t"], res.rows[:, COLUMN_INDEX["t"]])
    summary = json.loads(record.with_suffix(".json").read_text())
    assert summary["exit_reason"] == res.reason.value
    return summary


def raise_sigint() -> None:
    signal.raise_signal(signal.SIGINT)


def test_the_stop_writes_in_the_confirmed_order(short_cfg: AppConfig, tmp_path: Path) -> None:
    exp, res, _record, tap = run(short_cfg, tmp_path, lambda tap: None)
    assert res.reason is ExitReason.DURATION and res.exit_code == 0
    assert tap.packets == STOP_ORDER
    assert exp.emulator.servo(1).register("Bus Watchdog") == 0  # cleared only after torque off
    assert format_summary(res.summary).count("safe stop: confirmed") == 1


@pytest.mark.parametrize("step", range(1, len(STOP_ORDER) + 1))
def test_sigint_at_each_step_of_the_stop_cannot_interrupt_it(
    short_cfg: AppConfig, tmp_path: Path, step: int
) -> None:
    exp, res, record, tap = run(short_cfg, tmp_path, lambda tap: tap.after.__setitem__(step, raise_sigint))
    assert tap.packets == STOP_ORDER  # the stop went on to its end
    summary = assert_stopped_and_recorded(exp, res, record)
    assert summary["safe_stop"] == {"confirmed": True, "failures": []}
    assert exp.emulator.servo(1).register("Bus Watchdog") == 0
    assert any("deferred during the safe stop: SIGINT" in e["text"] for e in summary["events"])


@pytest.mark.parametrize("step", range(1, len(STOP_ORDER) + 1))
def test_a_second_ctrl_c_at_each_step_of_the_stop(short_cfg: AppConfig, tmp_path: Path, step: int) -> None:
    """The first Ctrl-C (mid-run) starts the stop, the second lands at `step` of it."""
    hook = CycleHook(200, lambda e: raise_sigint())
    exp, res, record, tap = run(
        short_cfg, tmp_path, lambda tap: tap.after.__setitem__(step, raise_sigint), hook
    )
    assert res.reason is ExitReason.INTERRUPTED and res.exit_code == 130
    assert tap.packets == STOP_ORDER
    summary = assert_stopped_and_recorded(exp, res, record)
    assert summary["safe_stop"]["confirmed"] is True
    assert res.rows.shape[0] in (200, 201)  # the first signal stopped the loop within one cycle


def test_a_lost_torque_off_write_is_retried(short_cfg: AppConfig, tmp_path: Path) -> None:
    def arm(tap: StopTap) -> None:
        faults = exp_faults(tap)
        tap.before[1] = lambda: faults.drop_instructions(1, instruction="WRITE", address=TORQUE_ENABLE)

    exp, res, record, tap = run(short_cfg, tmp_path, arm)
    # attempt 1 lost its Torque Enable write (read back 1), attempt 2 went through
    assert tap.packets == STOP_ORDER[:3] + STOP_ORDER
    summary = assert_stopped_and_recorded(exp, res, record)
    assert summary["safe_stop"]["confirmed"] is True
    assert summary["safe_stop"]["failures"] == ["servo ID 1: torque_enable read back 1, not 0"]
    assert res.exit_code == 0
    assert exp.emulator.servo(1).register("Bus Watchdog") == 0
    assert "safe stop: confirmed" in format_summary(summary)


def test_a_lost_goal_pwm_write_is_written_again(short_cfg: AppConfig, tmp_path: Path) -> None:
    def arm(tap: StopTap) -> None:
        faults = exp_faults(tap)
        tap.before[1] = lambda: faults.drop_instructions(1, instruction="WRITE", address=GOAL_PWM)

    exp, res, record, tap = run(short_cfg, tmp_path, arm)
    assert exp.emulator.faults.injected["drop_instruction"] == 1
    assert tap.packets == [*STOP_ORDER, (WRITE, GOAL_PWM)]  # read back non-zero: written 0 again
    assert_stopped_and_recorded(exp, res, record)
    assert exp.emulator.servo(1).register("Goal PWM") == 0
    assert res.exit_code == 0


def test_every_torque_off_write_lost_is_reported_unconfirmed_and_keeps_the_watchdog(
    short_cfg: AppConfig, tmp_path: Path
) -> None:
    # the stop tries for DriverSettings().stop_confirm_s of the run's clock, one try per 10 ms
    tries = round(DriverSettings().stop_confirm_s / 0.01) + 1

    def arm(tap: StopTap) -> None:
        faults = exp_faults(tap)
        tap.before[1] = lambda: faults.drop_instructions(10**6, instruction="WRITE", address=TORQUE_ENABLE)

    exp, res, record, tap = run(short_cfg, tmp_path, arm)
    assert tap.packets == STOP_ORDER[:3] * tries  # never cleared the watchdog
    servo = exp.emulator.servo(1)
    assert servo.true_state().torque_enable  # the servo really is still on
    assert servo.register("Bus Watchdog") == round(short_cfg.experiment.watchdog_s / 0.02) != 0
    summary = json.loads(record.with_suffix(".json").read_text())
    assert summary["safe_stop"]["confirmed"] is False
    assert "NOT confirmed" in summary["safe_stop"]["failures"][-1]
    assert (
        res.reason is ExitReason.DURATION and res.exit_code == summary["exit_code"] == STOP_UNCONFIRMED_EXIT
    )
    text = format_summary(summary)
    assert "safe stop: NOT CONFIRMED" in text and "safe stop: confirmed" not in text
    assert not any(e["text"].startswith("safe stop:") for e in summary["events"])
    # the watchdog left armed does its job once the host is silent: the bridge stops driving
    exp.clock.advance(2 * short_cfg.experiment.watchdog_s)  # type: ignore[attr-defined]
    assert servo.true_state().duty == 0.0


def exp_faults(tap: StopTap) -> Any:
    return tap.exp.emulator.faults


def test_a_port_that_fails_mid_run_is_comm_lost_within_one_cycle(
    short_cfg: AppConfig, tmp_path: Path
) -> None:
    """The in-process port raising an OSError (serial.SerialException), as an unplugged adapter does."""
    hook = CycleHook(200, lambda e: e.emulator.faults.close_port())
    exp, res, _record, _tap = run(short_cfg, tmp_path, lambda tap: None, hook)
    assert res.reason is ExitReason.COMM_LOST
    assert res.summary["missed_reads"] == 0  # not counted as missed reads until the limit: at once
    assert res.rows.shape[0] in (200, 201)
    # nothing reaches the servo any more, so the stop cannot be confirmed, says so, and exits 4
    assert res.summary["safe_stop"]["confirmed"] is False and res.exit_code == STOP_UNCONFIRMED_EXIT
    assert exp.emulator.servo(1).register("Bus Watchdog") != 0


def test_watchdog_10_ms_is_rounded_up_with_a_note(base_cfg: AppConfig, tmp_path: Path) -> None:
    cfg = with_overrides(base_cfg, experiment={"watchdog_s": 0.01, "hold_s": 0.2})
    exp = virtual_experiment(cfg, duration=0.05)
    res = exp.execute()
    assert exp.emulator.servo(1).register("Goal PWM") == 0
    notes = [n for n in res.summary["notes"] if "watchdog_s = 0.01 s rounded up to 0.02 s" in n]
    assert len(notes) == 1 and f"note: {notes[0]}" in format_summary(res.summary)
