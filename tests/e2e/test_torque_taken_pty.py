"""Torque switched off by another client, the user's case (issue 26, item 7): `tbg-hil run --port PTY`
against `tbg-hil emulate`, and a second program, a plain dynamixel_sdk client on the same pty, that writes
Torque Enable (64) := 0 mid-run. The run names it (`torque_switched_off`, exit 1), stops safely, and the
servo is left torque off, Goal PWM 0. Before, this run ended on the tracking-error limit.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from dynamixel_sdk import COMM_SUCCESS, PacketHandler, PortHandler

from tests.e2e.test_realtime_pty import BAUD, short_config
from tests.e2e.test_stop_pty import servo_registers, start_emulator, start_run, stop_emulator, wait_cycling

pytestmark = [
    pytest.mark.realtime,
    pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs Linux ptys"),
]

MESSAGE = "torque switched off by another client (Torque Enable reads 0 while armed)"


def other_client_switches_torque_off(pty: str, servo_id: int = 1) -> None:
    """What a second program does: open the port with the SDK and send WRITE Torque Enable := 0 (the
    run set Status Return Level 1, so no reply comes)."""
    port = PortHandler(pty)
    assert port.openPort() and port.setBaudRate(BAUD)
    try:
        assert PacketHandler(2.0).write1ByteTxOnly(port, servo_id, 64, 0) == COMM_SUCCESS
    finally:
        port.closePort()


def test_another_client_switching_torque_off_is_named(tmp_path: Path) -> None:
    config = short_config(tmp_path, 3.0, 1.0)
    emu, pty = start_emulator(tmp_path)
    try:
        record = tmp_path / "taken.parquet"
        proc = start_run(pty, config, record)
        wait_cycling(proc, record)
        other_client_switches_torque_off(pty)
        out, err = proc.communicate(timeout=60)
        assert "Traceback" not in err, err
        summary = json.loads(record.with_suffix(".json").read_text())
        assert summary["exit_reason"] == "torque_switched_off", summary["detail"]
        assert proc.returncode == 1 and summary["exit_code"] == 1, (out, err)
        assert MESSAGE in summary["detail"] and MESSAGE in out
        assert summary["safe_stop"]["confirmed"] is True
        regs = servo_registers(pty, "torque_enable", "goal_pwm", "bus_watchdog")
        assert regs == {"torque_enable": 0, "goal_pwm": 0, "bus_watchdog": 0}
    finally:
        stop_emulator(emu)
