"""drivers.dynamixel.Bus: the instruction packets on the wire are the e-manual's, and each reply timeout
covers the bytes of its transaction. The expected packets come from tests/sim_backend/emanual_client.py,
an encoder written from the e-manual alone (Protocol 2.0 "Instruction Packet", CRC-16; Protocol 1.0
checksum). Instructions: PING 0x01, READ 0x02, WRITE 0x03, SYNC READ 0x82, SYNC WRITE 0x83."""

from __future__ import annotations

import pytest

from drivers.dynamixel import Bus
from drivers.errors import CommError, CorruptReply
from hil.clock import VirtualClock
from tests.drivers.wire import TapPort, tapped
from tests.sim_backend.emanual_client import instruction_packet, instruction_packet1

BAUD = 1_000_000


def _bus(protocol: int = 2, ids: tuple[int, ...] = (1,), baud: int = BAUD) -> tuple[TapPort, Bus]:
    port = tapped(VirtualClock(), ids=ids, protocol=protocol, baud=baud)
    return port, Bus.open(port, baud, protocol, latency_ms=2.0, margin_ms=1.5)


def _timeout_ms(n_bytes: int, baud: int = BAUD, latency_ms: float = 2.0, margin_ms: float = 1.5) -> float:
    """The documented timeout: n bytes at 10 bits each, the adapter latency both ways, the margin."""
    return n_bytes * 10 / baud * 1e3 + 2 * latency_ms + margin_ms


def test_the_reply_timeout_formula() -> None:
    _port, bus = _bus(baud=57600)
    assert bus.reply_timeout_ms(37) == pytest.approx(37 * 10 / 57600 * 1e3 + 4.0 + 1.5)


# ---------------------------------------------------------------- Protocol 2.0


def test_a_read_is_the_emanual_read_packet_and_waits_for_its_status() -> None:
    port, bus = _bus()
    bus.read(1, 132, 4)  # Present Position
    assert port.written == [instruction_packet(1, 0x02, bytes([132, 0, 4, 0]))]
    # 14 B instruction + status of 11 B + 4 data bytes
    assert port.packet_timeout == pytest.approx(_timeout_ms(14 + 11 + 4))


def test_a_read_packet_carries_16_bit_address_and_length() -> None:
    port, bus = _bus()
    assert bus.read_packet(1, 0x0123, 0x0201)[4:12] == [1, 7, 0, 0x02, 0x23, 0x01, 0x01, 0x02]
    with pytest.raises(CorruptReply):  # undefined there: refused (access error) without data
        bus.transact_read(bus.read_packet(1, 0x0123, 0x0201), 1, 0x0201)
    assert port.written == [instruction_packet(1, 0x02, bytes([0x23, 0x01, 0x01, 0x02]))]


def test_an_unacknowledged_write_is_one_write_packet_and_no_wait() -> None:
    port, bus = _bus()
    port.bus.counters.reset()
    bus.write(1, 0x0164, [0x10, 0x20, 0x30], ack=False)  # address 356: above one byte
    assert port.written == [instruction_packet(1, 0x03, bytes([0x64, 0x01, 0x10, 0x20, 0x30]))]
    assert bus.port.is_using is False
    bus.write_register(1, "goal_pwm", -300, ack=False)
    assert port.written[-1] == instruction_packet(
        1, 0x03, bytes([100, 0]) + (-300).to_bytes(2, "little", signed=True)
    )
    assert port.bus.servo(1).register("Goal PWM") == -300


def test_an_acknowledged_write_waits_for_its_status_and_a_broadcast_does_not() -> None:
    port, bus = _bus()
    bus.write(1, 65, [1])  # LED; Status Return Level 2 (factory) answers
    assert port.written == [instruction_packet(1, 0x03, bytes([65, 0, 1]))]
    assert port.packet_timeout == pytest.approx(_timeout_ms(13 + 11))
    bus.write(0xFE, 65, [0])  # broadcast: no servo answers, and none is waited for
    assert port.written[-1] == instruction_packet(0xFE, 0x03, bytes([65, 0, 0]))
    assert port.bus.servo(1).register("LED") == 0 and bus.port.is_using is False


def test_a_write_register_out_of_range_is_refused_before_the_wire() -> None:
    port, bus = _bus()
    with pytest.raises(CommError, match="servo ID 1: "):
        bus.write_register(1, "goal_pwm", 40000)
    assert port.written == []


def test_a_sync_write_is_one_packet_for_all_servos() -> None:
    port, bus = _bus(ids=(1, 2))
    bus.sync_write(100, 2, [(1, [0x2C, 0x01]), (2, [0xD4, 0xFE])])  # Goal PWM 300 and -300
    params = bytes([100, 0, 2, 0, 1, 0x2C, 0x01, 2, 0xD4, 0xFE])
    assert port.written == [instruction_packet(0xFE, 0x83, params)]
    assert [port.bus.servo(i).register("Goal PWM") for i in (1, 2)] == [300, -300]
    assert bus.port.is_using is False


def test_a_sync_read_is_one_packet_and_waits_for_every_status() -> None:
    port, bus = _bus(ids=(1, 2, 3))
    bus.sync_read_send(0x0103, 0x0201, [1, 2, 3])
    assert port.written == [instruction_packet(0xFE, 0x82, bytes([0x03, 0x01, 0x01, 0x02, 1, 2, 3]))]
    # 17 B instruction + 3 status packets of 11 B + 513 data bytes
    assert port.packet_timeout == pytest.approx(_timeout_ms(17 + 3 * (11 + 0x0201)))


def test_a_sync_read_collects_each_servos_reply() -> None:
    _port, bus = _bus(ids=(1, 2))
    bus.sync_read_send(7, 1, [1, 2])
    assert [bus.sync_read_receive(i, 1).data for i in (1, 2)] == [b"\x01", b"\x02"]
    assert bus.port.is_using is False


def test_a_ping_is_the_emanual_ping_packet() -> None:
    port, bus = _bus()
    assert bus.ping(1) == 30
    assert port.written == [instruction_packet(1, 0x01)]
    assert port.packet_timeout == pytest.approx(_timeout_ms(10 + 14))  # PING 10 B, its status 14 B


# ---------------------------------------------------------------- Protocol 1.0


def test_protocol_1_read_and_write_are_the_emanual_packets() -> None:
    port, bus = _bus(1)
    assert bus.read(1, 36, 2).data == port.bus.servo(1).register("Present Position").to_bytes(2, "little")
    assert port.written == [instruction_packet1(1, 0x02, bytes([36, 2]))]
    assert port.packet_timeout == pytest.approx(_timeout_ms(8 + 6 + 2))  # 8 B READ, 6 B status + data
    bus.write(1, 25, [1])  # LED, acknowledged (Status Return Level 2)
    assert port.written[-1] == instruction_packet1(1, 0x03, bytes([25, 1]))
    assert port.packet_timeout == pytest.approx(_timeout_ms(8 + 6))
    assert port.bus.servo(1).register("LED") == 1
    bus.write(1, 30, [0x00, 0x02], ack=False)  # Goal Position 512
    assert port.written[-1] == instruction_packet1(1, 0x03, bytes([30, 0x00, 0x02]))
    assert port.bus.servo(1).register("Goal Position") == 512


def test_the_sdk_hook_times_a_protocol_1_ping_from_its_reply_length() -> None:
    """The SDK's Protocol 1.0 ping is PING then READ Model Number; it announces only the READ's status
    (6 + 2 bytes) to setPacketTimeout, and starts the clock with the instruction still on the wire: the Bus
    adds up to 14 B of instruction in flight and the 3 B a 2.0 PING reply has beyond what the SDK counts."""
    port, bus = _bus(1)
    assert bus.ping(1) == 29
    assert port.packet_timeout == pytest.approx(_timeout_ms(6 + 2 + 14 + 3))


def test_packets_longer_than_255_bytes_carry_the_high_byte_of_their_length() -> None:
    """e-manual Protocol 2.0: LEN, addresses and data lengths are 16-bit little-endian fields."""
    port, bus = _bus(ids=(1, 2))
    data = [k % 251 for k in range(300)]  # no FF FF FD inside: no stuffing to account for
    bus.write(1, 0x0123, data, ack=False)
    assert port.written[-1] == instruction_packet(1, 0x03, bytes([0x23, 0x01, *data]))
    per_servo = [k % 7 for k in range(0x0104)]
    bus.sync_write(0x0123, 0x0104, [(1, per_servo), (2, per_servo)])
    params = bytes([0x23, 0x01, 0x04, 0x01, 1, *per_servo, 2, *per_servo])
    assert port.written[-1] == instruction_packet(0xFE, 0x83, params)
    ids = list(range(1, 253))  # a SYNC READ of every ID: 252 IDs, LEN 259
    bus.sync_read_send(7, 1, ids)
    assert port.written[-1] == instruction_packet(0xFE, 0x82, bytes([7, 0, 1, 0, *ids]))


def test_the_firmware_and_hardware_error_reads_are_one_byte_reads_of_their_registers() -> None:
    """Firmware Version (6) and Hardware Error Status (70), 1 byte each (MX-28(2.0) control table)."""
    port, bus = _bus()
    bus.ping_info(1)
    assert port.written == [instruction_packet(1, 0x01), instruction_packet(1, 0x02, bytes([6, 0, 1, 0]))]
    bus.hardware_error_status(1)
    assert port.written[-1] == instruction_packet(1, 0x02, bytes([70, 0, 1, 0]))
    port1, bus1 = _bus(1)
    bus1.ping_info(1)
    assert port1.written[-1] == instruction_packet1(1, 0x02, bytes([2, 1]))  # 1.0: Firmware Version at 2
