"""Torque switched off by another client is named as such (issue 26, item 7): a second program on the bus
writes Torque Enable 0 to a servo the run has armed. The run ends `torque_switched_off` (exit 1, README
exit-code table) with "torque switched off by another client (Torque Enable reads 0 while armed)", within
the widened read's period (100 ms, drivers/servo.py) of the write, not on the tracking-error limit the
falling pendulum trips later (what it did before).

The second client is a real dynamixel_sdk client on the emulated bus (its own port onto the same
EmulatedBus, as a second program opens the same adapter), sending the e-manual's WRITE of Torque Enable
(64) := 0, in virtual time at a chosen cycle. The pty case (two processes, a real second SDK client on the
pty) is tests/e2e/test_torque_taken_pty.py, in the realtime tier.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from dynamixel_sdk import COMM_SUCCESS, PacketHandler

from hil.config.app import AppConfig, load_config, with_overrides
from hil.runtime.outcome import ExitReason
from hil.telemetry import COLUMN_INDEX
from hil.wiring.experiment import Experiment
from sim_backend.transport import EmulatedPortHandler

from .conftest import ROOT, CycleHook, virtual_experiment

MESSAGE = "torque switched off by another client (Torque Enable reads 0 while armed)"
AT = 1500  # the cycle after which the other client writes: 1.5 s into the 3 s move
WIDE_PERIOD_S = 0.1  # DriverSettings.slow_period_s: Torque Enable is in the widened read


class OtherClient:
    """A second SDK client on the run's emulated bus: WRITE Torque Enable (64) := 0 to `servo_id`."""

    def __init__(self, servo_id: int) -> None:
        self.servo_id = servo_id
        self.t: float | None = None

    def __call__(self, exp: Experiment) -> None:
        port = EmulatedPortHandler(exp.emulator, "emu://other-client")
        assert port.openPort() and port.setBaudRate(exp.cfg.experiment.baudrate)
        # Status Return Level 1 (the run's setting): a WRITE is not answered, TxOnly is what the SDK sends
        assert PacketHandler(2.0).write1ByteTxOnly(port, self.servo_id, 64, 0) == COMM_SUCCESS
        self.t = exp.clock.now()
        assert exp.emulator.servo(self.servo_id).register("Torque Enable") == 0  # it did switch it off


def run_taken(cfg: AppConfig, tmp_path: Path, servo_id: int = 1) -> tuple[Experiment, OtherClient, dict]:
    other = OtherClient(servo_id)
    record = tmp_path / "taken.parquet"
    exp = virtual_experiment(cfg, record=record, hook=CycleHook(AT, other))
    res = exp.execute()
    assert res.reason is ExitReason.TORQUE_SWITCHED_OFF, res.detail
    assert res.exit_code == 1 and res.stop_confirmed
    assert MESSAGE in res.detail and f"servo ID {servo_id}" in res.detail
    # found within one widened-read period of the write (virtual time: exact up to a cycle)
    assert other.t is not None
    t_last = float(res.rows[-1, COLUMN_INDEX["t"]])
    assert other.t < t_last <= other.t + WIDE_PERIOD_S + 2 * exp.run.period
    summary = json.loads(record.with_suffix(".json").read_text())
    assert summary["exit_reason"] == "torque_switched_off" and summary["exit_code"] == 1
    for sv in exp.emulator.servos:  # the safe stop still ran: every servo torque off, goal 0
        assert sv.register("Torque Enable") == 0
    return exp, other, summary


def test_mx28_torque_switched_off_by_another_client_is_named(base_cfg: AppConfig, tmp_path: Path) -> None:
    exp, _other, summary = run_taken(base_cfg, tmp_path)
    assert exp.emulator.servo(1).register("Goal PWM") == 0
    assert "tracking" not in summary["detail"]


@pytest.mark.parametrize("name", ["xm430.toml", "mx64.toml", "xl330.toml"])
def test_current_mode_models(name: str, tmp_path: Path) -> None:
    cfg = load_config(ROOT / "configs" / name)
    exp, _other, _summary = run_taken(with_overrides(cfg, experiment={"realtime": False}), tmp_path)
    assert exp.emulator.servo(1).register("Goal Current") == 0


@pytest.mark.parametrize("servo_id", [1, 2])
def test_two_joints_names_the_servo_switched_off(base_cfg: AppConfig, tmp_path: Path, servo_id: int) -> None:
    cfg = with_overrides(
        base_cfg, joint=[{"name": "left", "id": 1}, {"name": "right", "id": 2, "theta_d": 2.0}]
    )
    _exp, _other, summary = run_taken(cfg, tmp_path, servo_id)
    other = 3 - servo_id
    assert f"servo ID {other}" not in summary["detail"]


def test_a_limit_that_trips_first_is_named_by_its_cause(base_cfg: AppConfig, tmp_path: Path) -> None:
    """A tracking limit so tight that the falling pendulum trips it before the next widened read (the
    write lands 2 ms after one: they fall every 100 ms, at 1.507 s, 1.607 s, ... in this run): the read
    of Torque Enable at the trip names the cause instead of the limit."""
    cfg = with_overrides(base_cfg, limits={"tracking_error_max": 0.008})
    clean = virtual_experiment(cfg).execute()  # the tight limit alone does not trip on this plant
    assert clean.reason is ExitReason.COMPLETED, clean.detail
    other = OtherClient(1)
    exp = virtual_experiment(cfg, hook=CycleHook(AT + 9, other))
    res = exp.execute()
    assert res.reason is ExitReason.TORQUE_SWITCHED_OFF, res.detail
    assert other.t is not None
    t_last = float(res.rows[-1, COLUMN_INDEX["t"]])
    # the limit tripped first, and the read of Torque Enable at the trip named the cause
    assert "found when a limit tripped: tracking error" in res.detail
    assert t_last - other.t < WIDE_PERIOD_S
    np.testing.assert_equal(exp.emulator.servo(1).register("Torque Enable"), 0)
