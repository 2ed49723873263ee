"""drivers.dynamixel.Bus: what it accepts as a servo's answer, through the real SDK against the emulator.

Facts from the ROBOTIS e-manual: Protocol 2.0 Status Packet FF FF FD 00 ID LEN_L LEN_H 55 ERR PARAMS CRC,
ERR bit 7 = Alert (a hardware error is latched: Hardware Error Status, address 70, says which), low 7 bits
the instruction error (1 result fail, 2 instruction, 3 CRC, 4 data range, 5 data length, 6 data limit,
7 access); Protocol 1.0 FF FF ID LEN ERR PARAMS CHECKSUM, one ERR bit each: 0 input voltage, 1 angle limit,
2 overheating, 3 range, 4 checksum, 5 overload, 6 instruction. MX-28(2.0) control table: Model Number 0
(2 B, 30), Firmware Version 6, ID 7, Homing Offset 20 (4 B, signed), LED 65; MX-28 1.0: Model Number 0
(29), ID 3, LED 25."""

from __future__ import annotations

import pytest

from drivers.dynamixel import Bus
from drivers.errors import CommTimeout, CorruptReply, PacketError
from hil.clock import VirtualClock
from tests.drivers.wire import TapPort, tapped

ID_ADDR = {2: 7, 1: 3}
LED_ADDR = {2: 65, 1: 25}
MODEL = {2: 30, 1: 29}


def _bus(protocol: int = 2, ids: tuple[int, ...] = (1,)) -> tuple[TapPort, Bus]:
    port = tapped(VirtualClock(), ids=ids, protocol=protocol)
    return port, Bus.open(port, 1_000_000, protocol)


# ---------------------------------------------------------------- the data of a good reply


@pytest.mark.parametrize("protocol", [2, 1])
def test_a_read_returns_the_registers_bytes_and_a_clear_error_byte(protocol: int) -> None:
    _port, bus = _bus(protocol, ids=(3,))
    reply = bus.read(3, ID_ADDR[protocol], 1)
    assert reply.data == bytes([3]) and reply.error == 0
    reply = bus.read(3, 0, 2)  # Model Number, little-endian
    assert reply.data == MODEL[protocol].to_bytes(2, "little")
    assert bus.read_register(3, "model_number") == MODEL[protocol]


def test_bytes_that_look_like_a_header_come_back_unstuffed() -> None:
    """Homing Offset -131073 is FF FF FD FF on the wire: the servo stuffs it to FF FF FD FD FF (e-manual
    Protocol 2.0 "Byte Stuffing"); the host must remove the stuffing, not return the stuffed bytes."""
    port, bus = _bus()
    bus.write_register(1, "homing_offset", -131073)
    assert port.bus.servo(1).register("Homing Offset") == -131073
    assert bus.read(1, 20, 4).data == bytes.fromhex("FF FF FD FF")
    assert bus.read_register(1, "homing_offset") == -131073


# ---------------------------------------------------------------- replies that are not this read's


@pytest.mark.parametrize("protocol", [2, 1])
def test_a_late_write_acknowledgement_inside_a_read_is_corrupt_not_data(protocol: int) -> None:
    """The acknowledgement of an unacknowledged-by-intent WRITE (Status Return Level 2 answers it anyway)
    arrives late, inside the next READ, ahead of the READ's reply: same ID, no parameters. Taking it as
    the reply would return garbage with success; it must be rejected."""
    port, bus = _bus(protocol)
    port.bus.faults.delay_next(1, 0.05, late="next_request")
    bus.write(1, LED_ADDR[protocol], [1], ack=False)
    port.bus.clock.advance(0.05)
    what = rf"READ {ID_ADDR[protocol]}\+1"
    with pytest.raises(
        CorruptReply, match=rf"^corrupt reply from servo ID 1 to {what} \(0 parameter bytes, expected 1\)"
    ):
        bus.read(1, ID_ADDR[protocol], 1)
    assert bus.port.is_using is False


@pytest.mark.parametrize("protocol", [2, 1])
def test_read_register_retries_a_corrupt_reply_and_the_retry_reads_the_value(protocol: int) -> None:
    port, bus = _bus(protocol)
    port.bus.faults.delay_next(1, 0.05, late="next_request")
    bus.write(1, LED_ADDR[protocol], [1], ack=False)
    port.bus.clock.advance(0.05)
    port.bus.counters.reset()
    assert bus.read_register(1, "id") == 1
    assert port.bus.counters.received["READ"] == 2  # the first READ got the stale ack, the retry its reply


def test_a_reply_with_a_bad_crc_is_corrupt() -> None:
    port, bus = _bus()
    port.bus.faults.corrupt_next(1)
    with pytest.raises(CorruptReply, match="corrupt reply from servo ID 1 to READ 7\\+1"):
        bus.read(1, 7, 1)
    assert bus.port.is_using is False
    assert bus.read(1, 7, 1).data == b"\x01"  # the port is usable again


@pytest.mark.parametrize("retries", [0, 1, 2])
def test_read_register_makes_exactly_retries_plus_one_attempts(retries: int) -> None:
    port, bus = _bus()
    port.bus.faults.drop_next(retries + 1)  # every attempt's reply is lost
    port.bus.counters.reset()
    with pytest.raises(CommTimeout, match="no reply from servo ID 1 to READ id"):
        bus.read_register(1, "id", retries=retries)
    assert port.bus.counters.received["READ"] == retries + 1
    port.bus.faults.drop_next(retries)  # all but the last attempt lost: the value comes back
    assert bus.read_register(1, "id", retries=retries) == 1


def test_read_register_decodes_signed_registers() -> None:
    port, bus = _bus()
    port.bus.servo(1).poke("Homing Offset", -1000)
    assert bus.read_register(1, "homing_offset") == -1000
    assert bus.read_register(1, bus.table["homing_offset"]) == -1000  # a Register object works as a name


# ---------------------------------------------------------------- the error byte


def test_a_refused_read_is_a_packet_error_naming_the_e_manual_error() -> None:
    """READ of an address the MX-28(2.0) has not defined: Access Error (7), answered without data."""
    _port, bus = _bus()
    with pytest.raises(PacketError, match="servo ID 1 refused READ 1000\\+1: access error") as info:
        bus.read(1, 1000, 1)
    assert info.value.code == 7 and info.value.servo_id == 1
    assert bus.port.is_using is False


def test_a_refused_read_on_protocol_1_is_a_packet_error_with_its_bit() -> None:
    """1.0: READ past the control table: the Range Error bit (3), answered without data."""
    _port, bus = _bus(1)
    with pytest.raises(PacketError) as info:
        bus.read(1, 150, 1)
    assert info.value.code == 0x08


def test_the_state_read_of_the_loop_takes_a_refusal_as_a_reply_not_an_exception() -> None:
    """transact_read (the 1 kHz path) length-checks only: the caller decides about errors."""
    _port, bus = _bus()
    with pytest.raises(CorruptReply, match=r"servo ID 1 to READ \(0 parameter bytes, expected 1\)"):
        bus.transact_read(bus.read_packet(1, 1000, 1), 1, 1)
    bus.sync_read_send(1000, 1, [1])
    with pytest.raises(CorruptReply, match=r"servo ID 1 to SYNC READ \(0 parameter bytes, expected 1\)"):
        bus.sync_read_receive(1, 1)


def test_a_refused_write_is_a_packet_error() -> None:
    """WRITE to Model Number (read-only): Access Error (7)."""
    _port, bus = _bus()
    with pytest.raises(PacketError, match="servo ID 1 refused WRITE 0: access error") as info:
        bus.write(1, 0, [1, 0])
    assert info.value.code == 7


def test_a_refused_write_on_protocol_1_is_a_packet_error() -> None:
    _port, bus = _bus(1)
    with pytest.raises(PacketError) as info:
        bus.write(1, 0, [1, 0])
    assert info.value.code == 0x08  # Range Error: 1.0 has no access-error bit


def test_a_protocol_1_refusal_is_named_from_the_1_0_error_bits() -> None:
    """1.0's error byte is one bit per cause (bit 3 range error), not 2.0's numbered list, where 8 is
    nothing and 2 would read "instruction error"; the advice names the 1.0 control table."""
    _port, bus = _bus(1)
    with pytest.raises(
        PacketError,
        match=r"refused WRITE 0: range error; check the value against the "
        r"MX-28 \(1\.0\) control table",
    ) as info:
        bus.write(1, 0, [1, 0])
    assert "0x08" not in str(info.value) and "2.0" not in str(info.value)


def test_a_protocol_1_angle_limit_error_is_named_so() -> None:
    """e-manual MX-28 (1.0) Status Packet, bit 1 "Angle Limit Error": a Goal Position (30) outside
    CW Angle Limit (6) .. CCW Angle Limit (8)."""
    _port, bus = _bus(1)
    bus.write(1, 6, [0xE8, 0x03])  # CW limit 1000
    bus.write(1, 8, [0xB8, 0x0B])  # CCW limit 3000
    with pytest.raises(PacketError, match=r"refused WRITE 30: angle limit error") as info:
        bus.write(1, 30, [0xAC, 0x0D])  # 3500
    assert info.value.code == 0x02


@pytest.mark.parametrize("protocol", [2, 1])
def test_a_hardware_alarm_alone_does_not_refuse_the_instruction(protocol: int) -> None:
    """Overload latched: 2.0 sets the Alert bit (0x80), 1.0 the overload bit (0x20). The READ's data are
    valid and the reply carries the bit for the caller; a WRITE is executed, not refused."""
    port, bus = _bus(protocol)
    port.bus.faults.raise_hardware_error(1, 0x20)
    reply = bus.read(1, ID_ADDR[protocol], 1)
    assert reply.data == b"\x01" and reply.error == (0x80 if protocol == 2 else 0x20)
    bus.write(1, LED_ADDR[protocol], [1])
    assert port.bus.servo(1).register("LED") == 1
    if protocol == 2:
        assert bus.hardware_error_status(1) == 0x20  # Hardware Error Status (70): overload


def test_an_alarm_and_a_refusal_together_are_a_refusal_on_protocol_1() -> None:
    port, bus = _bus(1)
    port.bus.faults.raise_hardware_error(1, 0x20)
    with pytest.raises(PacketError) as info:
        bus.write(1, 0, [1, 0])
    assert info.value.code == 0x08  # the range bit, without the alarm


def test_a_refused_write_with_the_alert_bit_names_the_instruction_error() -> None:
    port, bus = _bus()
    port.bus.faults.raise_hardware_error(1, 0x20)
    with pytest.raises(PacketError) as info:
        bus.write(1, 0, [1, 0])
    assert info.value.code == 7  # 0x87 on the wire: access error, the Alert bit masked off


# ---------------------------------------------------------------- whose reply


def test_a_ping_skips_a_late_read_reply_of_the_same_servo() -> None:
    """A READ's reply arrives late, inside the next PING: same ID, 1 parameter byte instead of 3. The PING
    must wait for its own reply (model 30, firmware), not fail or read the model from the READ's data."""
    port, bus = _bus()
    port.bus.faults.delay_next(1, 0.05, late="next_request")
    with pytest.raises(CommTimeout):
        bus.read(1, 7, 1)
    port.bus.clock.advance(0.05)
    assert bus.ping(1) == 30
    assert port.getBytesAvailable() == 0


def test_a_ping_of_an_absent_servo_is_none_and_a_corrupt_one_raises() -> None:
    port, bus = _bus()
    assert bus.ping(9) is None
    port.bus.faults.corrupt_next(1)
    with pytest.raises(CorruptReply, match="corrupt reply from servo ID 1 to PING"):
        bus.ping(1)
    assert bus.port.is_using is False


def test_protocol_1_ping_returns_the_model_or_none() -> None:
    _port, bus = _bus(1)
    assert bus.ping(1) == 29
    assert bus.ping(9) is None
    assert bus.port.is_using is False


def test_a_ping_reads_a_model_number_above_255() -> None:
    port, bus = _bus()
    port.bus.servo(1).poke("Model Number", 1020)  # XM430-W350: 0x03FC
    assert bus.ping(1) == 1020


def test_a_reply_longer_than_255_bytes_is_read_whole() -> None:
    """300 bytes from address 0: LEN 304 = 0x0130 needs its high byte (Model Number first, then ID at 7)."""
    _port, bus = _bus(ids=(4,))
    data = bus.read(4, 0, 300).data
    assert len(data) == 300 and data[0:2] == b"\x1e\x00" and data[7] == 4


def test_a_ping_skips_a_late_long_read_reply() -> None:
    """The late reply of a 259-byte READ has LEN 263 = 0x0107: its low byte alone would pass for a
    PING reply's 7 (3 parameters + 4)."""
    port, bus = _bus()
    port.bus.faults.delay_next(1, 0.05, late="next_request")
    with pytest.raises(CommTimeout):
        bus.read(1, 7, 259)
    port.bus.clock.advance(0.05)
    assert bus.ping(1) == 30


def test_a_write_that_gets_no_acknowledgement_names_the_register() -> None:
    port, bus = _bus()
    port.bus.faults.mute(1)
    with pytest.raises(CommTimeout, match=r"^no reply from servo ID 1 to WRITE led = 1 \("):
        bus.write_register(1, "led", 1)  # acknowledged by default (Status Return Level 2)
    with pytest.raises(CommTimeout, match=r"^no reply from servo ID 1 to WRITE 65 \("):
        bus.write(1, 65, [1])
    port.bus.faults.mute(1, on=False)
    bus.write_register(1, bus.table["led"], 0)  # a Register object works as a name
    assert port.bus.servo(1).register("LED") == 0


def test_a_lost_hardware_error_status_reply_names_the_register() -> None:
    port, bus = _bus()
    port.bus.faults.drop_next(1)
    with pytest.raises(CommTimeout, match=r"^no reply from servo ID 1 to READ hardware_error_status \("):
        bus.hardware_error_status(1)


def test_by_default_a_register_read_survives_two_lost_replies_not_three() -> None:
    port, bus = _bus()
    port.bus.faults.drop_next(2)
    assert bus.read_register(1, "id") == 1
    port.bus.faults.drop_next(3)
    port.bus.counters.reset()
    with pytest.raises(CommTimeout):
        bus.read_register(1, "id")
    assert port.bus.counters.received["READ"] == 3
