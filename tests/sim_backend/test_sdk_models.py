"""The dynamixel_sdk example flows (read_write, sync_read_write, bulk_read_write, reboot, factory_reset, as
the SDK's python/tests/protocol2_0/*.py run them) against every served model: in-process, and over
`tbg-hil emulate --model M` on a pty (the register flows in the default tier; the examples' wait for the
joint to reach Goal Position, which is wall-clock, in the realtime tier).

Addresses are the Protocol 2.0 X/MX(2.0) ones every shipped model shares (each model's e-manual "Control
Table of RAM Area": Torque Enable 64, LED 65, Goal Position 116, Present Position 132); Model Numbers from
each page's EEPROM table."""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import dynamixel_sdk.port_handler as sdk_port
import pytest
from dynamixel_sdk import (
    COMM_SUCCESS,
    GroupBulkRead,
    GroupBulkWrite,
    GroupSyncRead,
    GroupSyncWrite,
    PacketHandler,
    PortHandler,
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
RETURN_DELAY, CURRENT_LIMIT = 9, 38
# Current Limit(38) initial values, each model's e-manual EEPROM table (models with current sensing only)
CURRENT_LIMITS = {"MX-64(2.0)": 1941, "MX-106(2.0)": 2047, "XM430-W350": 1193, "XL330-M288": 1750,
                  "XC330-M288": 2352}  # fmt: skip
POSIX = pytest.mark.skipif(not hasattr(os, "openpty"), reason="the pty server needs POSIX")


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


@contextmanager
def _emulate(name: str, monkeypatch: pytest.MonkeyPatch) -> Iterator[tuple[PortHandler, PacketHandler]]:
    """`tbg-hil emulate --model name --ids 1,2` at 1 Mbps, and the stock SDK's port onto its pty.

    The SDK's reply timeout is 2 x LATENCY_TIMER + 2 ms (16 ms: the FTDI default); its docs tell users to
    set LATENCY_TIMER to their adapter's. An emulator process on a loaded 2-core host is a slow adapter:
    100 ms here, so that a reply is late, not lost."""
    monkeypatch.setattr(sdk_port, "LATENCY_TIMER", 100)
    cmd = [sys.executable, "-m", "hil", "emulate", "--model", name, "--ids", "1,2", "--baud", "1000000"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        assert proc.stdout is not None
        ready, _, _ = select.select([proc.stdout], [], [], 60.0)
        assert ready, "tbg-hil emulate printed no device path"
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/"), path
        port = PortHandler(path)
        assert port.openPort() and port.setBaudRate(1_000_000)
        try:
            yield port, PacketHandler(2.0)
        finally:
            port.closePort()
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _tx(port: PortHandler, fn: Any, *a: Any) -> Any:
    """One SDK call, repeated (up to 5 times) while it fails on the link: what a user does when a reply
    is lost. Every call here is idempotent (reads, writes of the same value, reboot, factory reset)."""
    out = None
    for _ in range(5):
        out = fn(port, *a)
        comm = out if isinstance(out, int) else (out[-2] if len(out) == 3 else out[0])
        if comm == COMM_SUCCESS:
            return out
        port.clearPort()
    return out


@POSIX
@pytest.mark.parametrize("name", sorted(NUMBERS))
def test_example_flows_over_emulate_model_pty(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    with _emulate(name, monkeypatch) as (port, ph):
        for _ in range(20):  # the server may still be starting
            if ph.ping(port, 1)[1] == COMM_SUCCESS:
                break
        # ping.py / read_write.py
        assert _tx(port, ph.ping, 1) == (NUMBERS[name], COMM_SUCCESS, 0)
        assert _tx(port, ph.ping, 2) == (NUMBERS[name], COMM_SUCCESS, 0)
        assert _tx(port, ph.write4ByteTxRx, 1, GOAL_POSITION, 2048) == (COMM_SUCCESS, 0)
        assert _tx(port, ph.read4ByteTxRx, 1, GOAL_POSITION) == (2048, COMM_SUCCESS, 0)
        if name in CURRENT_LIMITS:
            assert _tx(port, ph.read2ByteTxRx, 1, CURRENT_LIMIT) == (CURRENT_LIMITS[name], COMM_SUCCESS, 0)
        assert _tx(port, ph.write1ByteTxRx, 1, TORQUE_ENABLE, 1) == (COMM_SUCCESS, 0)
        assert _tx(port, ph.write1ByteTxRx, 1, OPERATING_MODE, 16) == (COMM_SUCCESS, 7)  # EEPROM locked
        assert _tx(port, ph.write1ByteTxRx, 1, TORQUE_ENABLE, 0) == (COMM_SUCCESS, 0)
        # sync_read_write.py: SYNC WRITE Goal Position to both, SYNC READ it back
        sw = GroupSyncWrite(port, ph, GOAL_POSITION, 4)
        sw.addParam(1, [0x10, 0x02, 0, 0])
        sw.addParam(2, [0x20, 0x03, 0, 0])
        assert sw.txPacket() == COMM_SUCCESS
        sr = GroupSyncRead(port, ph, GOAL_POSITION, 4)
        sr.addParam(1)
        sr.addParam(2)
        assert _tx(port, lambda _p: sr.txRxPacket()) == COMM_SUCCESS
        assert (sr.getData(1, GOAL_POSITION, 4), sr.getData(2, GOAL_POSITION, 4)) == (0x210, 0x320)
        # bulk_read_write.py: BULK WRITE LED of 2 and Goal Position of 1, BULK READ them
        bw = GroupBulkWrite(port, ph)
        bw.addParam(2, LED, 1, [1])
        bw.addParam(1, GOAL_POSITION, 4, [5, 0, 0, 0])
        assert bw.txPacket() == COMM_SUCCESS
        br = GroupBulkRead(port, ph)
        br.addParam(1, GOAL_POSITION, 4)
        br.addParam(2, LED, 1)
        assert _tx(port, lambda _p: br.txRxPacket()) == COMM_SUCCESS
        assert (br.getData(1, GOAL_POSITION, 4), br.getData(2, LED, 1)) == (5, 1)
        # reboot.py: RAM back to its defaults
        assert _tx(port, ph.reboot, 2) == (COMM_SUCCESS, 0)
        assert _tx(port, ph.read1ByteTxRx, 2, LED) == (0, COMM_SUCCESS, 0)
        # factory_reset.py (0x02: all but ID and baud rate): EEPROM back to its defaults, the ID kept
        assert _tx(port, ph.write1ByteTxRx, 1, RETURN_DELAY, 0) == (COMM_SUCCESS, 0)
        assert _tx(port, ph.factoryReset, 1, 0x02) == (COMM_SUCCESS, 0)
        assert _tx(port, ph.read1ByteTxRx, 1, RETURN_DELAY) == (250, COMM_SUCCESS, 0)  # 250 x 2 us
        assert _tx(port, ph.ping, 1) == (NUMBERS[name], COMM_SUCCESS, 0)


@POSIX
@pytest.mark.realtime  # the joint moves in real time in the emulator process: the host's load decides
@pytest.mark.parametrize("name", sorted(NUMBERS))
def test_read_write_example_reaches_goal_position_over_the_pty(
    name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """read_write.py's loop: Torque on in Position Control Mode (3, the default), Goal Position 0 then
    4095, Present Position polled until within DXL_MOVING_STATUS_THRESHOLD (20) of the goal."""
    with _emulate(name, monkeypatch) as (port, ph):
        for _ in range(20):
            if ph.ping(port, 1)[1] == COMM_SUCCESS:
                break
        assert _tx(port, ph.read1ByteTxRx, 1, OPERATING_MODE) == (3, COMM_SUCCESS, 0)
        assert _tx(port, ph.write1ByteTxRx, 1, TORQUE_ENABLE, 1) == (COMM_SUCCESS, 0)
        for goal in (0, 4095):
            assert _tx(port, ph.write4ByteTxRx, 1, GOAL_POSITION, goal) == (COMM_SUCCESS, 0)
            deadline = time.monotonic() + 30.0
            while True:
                pos, comm, err = _tx(port, ph.read4ByteTxRx, 1, PRESENT_POSITION)
                assert (comm, err) == (COMM_SUCCESS, 0)
                if abs(goal - pos) <= 20 or time.monotonic() > deadline:
                    break
            assert abs(goal - pos) <= 20, (goal, pos)
        assert _tx(port, ph.write1ByteTxRx, 1, TORQUE_ENABLE, 0) == (COMM_SUCCESS, 0)
