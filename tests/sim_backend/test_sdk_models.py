"""The dynamixel_sdk example flows (read_write, sync_read_write, bulk_read_write, reboot, factory_reset)
against every served model, in-process, and the read_write flow over `tbg-hil emulate --model` on a pty.

Addresses are the Protocol 2.0 X/MX(2.0) ones every shipped model shares (each model's e-manual "Control
Table of RAM Area": Torque Enable 64, LED 65, Goal Position 116, Present Position 132); Model Numbers from
each page's EEPROM table."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import pytest
from dynamixel_sdk import (
    COMM_SUCCESS,
    GroupBulkRead,
    GroupBulkWrite,
    GroupSyncRead,
    GroupSyncWrite,
    PacketHandler,
)

from sim_backend.firmware_models import firmware_model
from sim_backend.physics import InertiaLoad, PhysicsParams

NUMBERS = {
    "MX-28(2.0)": 30,
    "MX-64(2.0)": 311,
    "MX-106(2.0)": 321,
    "XM430-W350": 1020,
    "XL430-W250": 1060,
    "XL330-M288": 1200,
    "XC330-M288": 1240,
}
TORQUE_ENABLE, LED, GOAL_POSITION, PRESENT_POSITION, OPERATING_MODE = 64, 65, 116, 132, 11


def _rig(make_rig, name: str, ids=(1, 2)):
    plant = PhysicsParams(motor=firmware_model(name).motor, load=InertiaLoad(0.002))
    return make_rig(ids=ids, model=name, plant=plant, baud=1_000_000)


@pytest.mark.parametrize("name", sorted(NUMBERS))
def test_read_write_example(make_rig, name: str) -> None:
    r = _rig(make_rig, name)
    assert r.ph.ping(r.port, 1) == (NUMBERS[name], COMM_SUCCESS, 0)
    assert r.ph.write4ByteTxRx(r.port, 1, GOAL_POSITION, 1000) == (COMM_SUCCESS, 0)
    assert r.ph.read4ByteTxRx(r.port, 1, GOAL_POSITION) == (1000, COMM_SUCCESS, 0)
    assert r.ph.write1ByteTxRx(r.port, 1, TORQUE_ENABLE, 1) == (COMM_SUCCESS, 0)
    # EEPROM locked while torque is on (e-manual: EEPROM written only with Torque Enable 0): Access Error
    assert r.ph.write1ByteTxRx(r.port, 1, OPERATING_MODE, 16) == (COMM_SUCCESS, 7)
    assert r.ph.write1ByteTxRx(r.port, 1, TORQUE_ENABLE, 0) == (COMM_SUCCESS, 0)


@pytest.mark.parametrize("name", sorted(NUMBERS))
def test_sync_and_bulk_examples(make_rig, name: str) -> None:
    r = _rig(make_rig, name)
    sw = GroupSyncWrite(r.port, r.ph, GOAL_POSITION, 4)
    sw.addParam(1, [0x10, 0x02, 0, 0])
    sw.addParam(2, [0x20, 0x03, 0, 0])
    assert sw.txPacket() == COMM_SUCCESS
    sr = GroupSyncRead(r.port, r.ph, GOAL_POSITION, 4)
    sr.addParam(1)
    sr.addParam(2)
    assert sr.txRxPacket() == COMM_SUCCESS
    assert (sr.getData(1, GOAL_POSITION, 4), sr.getData(2, GOAL_POSITION, 4)) == (0x210, 0x320)
    bw = GroupBulkWrite(r.port, r.ph)
    bw.addParam(1, LED, 1, [1])
    bw.addParam(2, GOAL_POSITION, 4, [5, 0, 0, 0])
    assert bw.txPacket() == COMM_SUCCESS
    br = GroupBulkRead(r.port, r.ph)
    br.addParam(1, LED, 1)
    br.addParam(2, GOAL_POSITION, 4)
    assert br.txRxPacket() == COMM_SUCCESS
    assert (br.getData(1, LED, 1), br.getData(2, GOAL_POSITION, 4)) == (1, 5)


@pytest.mark.parametrize("name", sorted(NUMBERS))
def test_reboot_and_factory_reset_examples(make_rig, name: str) -> None:
    r = _rig(make_rig, name, ids=(1,))
    assert r.ph.write1ByteTxRx(r.port, 1, 9, 0) == (COMM_SUCCESS, 0)  # Return Delay Time 0 (EEPROM)
    assert r.ph.write1ByteTxRx(r.port, 1, LED, 1) == (COMM_SUCCESS, 0)
    r.clock.advance(1.0)
    assert r.ph.reboot(r.port, 1) == (COMM_SUCCESS, 0)
    assert r.ph.read1ByteTxRx(r.port, 1, LED) == (0, COMM_SUCCESS, 0)  # RAM back to its default
    assert r.ph.write1ByteTxOnly(r.port, 1, 7, 9) == COMM_SUCCESS  # ID 9 (EEPROM): the reply comes from 9
    r.clock.advance(0.01)
    r.port.clearPort()
    assert r.ph.factoryReset(r.port, 9, 0x02) == (COMM_SUCCESS, 0)  # all but ID and baud
    assert r.ph.ping(r.port, 9)[0] == NUMBERS[name]


@pytest.mark.skipif(not hasattr(os, "openpty"), reason="the pty server needs POSIX")
def test_read_write_example_over_emulate_model_pty() -> None:
    from dynamixel_sdk import PortHandler

    cmd = [
        sys.executable,
        "-m",
        "hil",
        "emulate",
        "--model",
        "XM430-W350",
        "--ids",
        "1,2",
        "--baud",
        "1000000",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        assert proc.stdout is not None
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/")
        port = PortHandler(path)
        assert port.openPort() and port.setBaudRate(1_000_000)
        port.setPacketTimeoutMillis(500)
        ph = PacketHandler(2.0)
        for _ in range(20):  # the server may still be starting
            if ph.ping(port, 1)[1] == COMM_SUCCESS:
                break

        def tx(fn, *a):  # the SDK waits ~34 ms; on a loaded 2-core host the emulator may answer later
            for _ in range(5):
                out = fn(port, *a)
                if (out[-2] if len(out) == 3 else out[0]) == COMM_SUCCESS:
                    return out
                port.clearPort()
            return out

        assert tx(ph.ping, 2) == (1020, COMM_SUCCESS, 0)
        assert tx(ph.write4ByteTxRx, 1, GOAL_POSITION, 2048) == (COMM_SUCCESS, 0)
        assert tx(ph.read4ByteTxRx, 1, GOAL_POSITION) == (2048, COMM_SUCCESS, 0)
        assert tx(ph.read2ByteTxRx, 1, 38) == (1193, COMM_SUCCESS, 0)  # Current Limit(38) initial value
        port.closePort()
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
