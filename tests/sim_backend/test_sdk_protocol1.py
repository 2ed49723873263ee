"""Protocol 1.0 firmware (model 29) through dynamixel_sdk's Protocol1PacketHandler, in-process.

dynamixel_sdk 4.1.0's Protocol 1.0 GroupBulkRead.txRxPacket raises TypeError (it passes an extra
argument to bulkReadTx), so BULK READ is exercised at PacketHandler level: bulkReadTx + readRx.
"""

from __future__ import annotations

import pytest
from dynamixel_sdk import COMM_NOT_AVAILABLE, COMM_RX_TIMEOUT, COMM_SUCCESS, GroupBulkRead, GroupSyncWrite

RANGE_BIT, ANGLE_BIT, INSTRUCTION_BIT, OVERLOAD_BIT = 0x08, 0x02, 0x40, 0x20


def test_ping_read_write(make_rig) -> None:
    rig = make_rig(protocol=1, baud=1_000_000)
    ph, port = rig.ph, rig.port
    assert ph.ping(port, 1) == (29, COMM_SUCCESS, 0)
    assert ph.read1ByteTxRx(port, 1, 3) == (1, COMM_SUCCESS, 0)
    assert ph.write2ByteTxRx(port, 1, 32, 200) == (COMM_SUCCESS, 0)
    assert ph.read2ByteTxRx(port, 1, 32) == (200, COMM_SUCCESS, 0)


def test_errors_are_bits(make_rig) -> None:
    rig = make_rig(protocol=1)
    ph, port = rig.ph, rig.port
    assert ph.write1ByteTxRx(port, 1, 16, 5)[1] == RANGE_BIT  # Status Return Level 0..2
    assert ph.write2ByteTxRx(port, 1, 36, 1)[1] == RANGE_BIT  # read-only Present Position
    assert ph.write2ByteTxRx(port, 1, 8, 2000)[1] == 0  # CCW Angle Limit 2000
    assert ph.write2ByteTxRx(port, 1, 30, 3000)[1] == ANGLE_BIT  # Goal Position beyond it
    _, result, error = ph.txRxPacket(port, [0xFF, 0xFF, 1, 2, 0x05, 0])  # ACTION with nothing registered
    assert (result, error) == (COMM_SUCCESS, INSTRUCTION_BIT)


def test_reg_write_action_and_sync_write(make_rig) -> None:
    rig = make_rig(ids=(1, 2), protocol=1)
    ph, port = rig.ph, rig.port
    assert ph.regWriteTxRx(port, 1, 25, 1, [1]) == (COMM_SUCCESS, 0)
    assert ph.read1ByteTxRx(port, 1, 44)[0] == 1  # Registered
    ph.action(port, 0xFE)
    assert rig.bus.servo(1).register("LED") == 1
    sw = GroupSyncWrite(port, ph, 32, 2)
    sw.addParam(1, [100, 0])
    sw.addParam(2, [0, 1])
    assert sw.txPacket() == COMM_SUCCESS
    assert (
        rig.bus.servo(1).register("Moving Speed") == 100 and rig.bus.servo(2).register("Moving Speed") == 256
    )


def test_bulk_read_at_packet_handler_level(make_rig) -> None:
    rig = make_rig(ids=(1, 2), protocol=1)
    ph, port = rig.ph, rig.port
    param = [2, 1, 30, 1, 2, 3]  # [length, id, address] per servo: Goal Position of 1, ID of 2
    assert ph.bulkReadTx(port, param, len(param)) == COMM_SUCCESS
    d1, r1, _ = ph.readRx(port, 1, 2)
    d2, r2, _ = ph.readRx(port, 2, 1)
    assert (r1, r2) == (COMM_SUCCESS, COMM_SUCCESS)
    assert d2 == [2] and len(d1) == 2
    with pytest.raises(TypeError):  # the SDK bug noted above: if this starts passing, use the Group class
        br = GroupBulkRead(port, ph)
        br.addParam(1, 30, 2)
        port.is_using = False
        br.txRxPacket()
    port.is_using = False  # the SDK leaves its busy flag set after the exception


def test_reset_restores_factory_id_and_baud(make_rig) -> None:
    rig = make_rig(ids=(4,), protocol=1, baud=1_000_000)
    ph, port = rig.ph, rig.port
    assert ph.factoryReset(port, 4) == (COMM_SUCCESS, 0)
    assert ph.ping(port, 4)[1] == COMM_RX_TIMEOUT  # now ID 1 at 57600 (Baud Rate 34)
    port.setBaudRate(57600)
    assert ph.ping(port, 1)[1] == COMM_SUCCESS
    assert ph.reboot(port, 1)[0] == COMM_NOT_AVAILABLE  # no REBOOT on 1.0


def test_joint_mode_move_and_moving_flag(make_rig) -> None:
    rig = make_rig(protocol=1)
    ph, port = rig.ph, rig.port
    start = ph.read2ByteTxRx(port, 1, 36)[0]
    goal = (start + 600) % 4096
    ph.write1ByteTxRx(port, 1, 24, 1)
    ph.write2ByteTxRx(port, 1, 30, goal)
    rig.run(0.05)
    assert ph.read1ByteTxRx(port, 1, 46)[0] == 1
    for _ in range(200):
        rig.run(0.01)
        if ph.read1ByteTxRx(port, 1, 46)[0] == 0:
            break
    assert abs(ph.read2ByteTxRx(port, 1, 36)[0] - goal) < 60


def test_overload_bit_and_recovery_by_torque_limit(make_rig) -> None:
    rig = make_rig(protocol=1)
    ph, port = rig.ph, rig.port
    rig.bus.faults.raise_hardware_error(1, 0x20)
    _, _, error = ph.read1ByteTxRx(port, 1, 24)
    assert error & OVERLOAD_BIT
    assert ph.read2ByteTxRx(port, 1, 34)[0] == 0  # Torque Limit dropped to 0
    assert ph.write2ByteTxRx(port, 1, 34, 1023) == (COMM_SUCCESS, 0)  # writing it back recovers
    assert ph.read1ByteTxRx(port, 1, 24)[2] == 0
