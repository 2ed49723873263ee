"""drivers/scan.py's status parsers on one stream with every kind of damage, several times over: each damaged
packet is counted once, in every branch (a count that restarted at 1 in any branch shows), and every good
packet after the damage is found. Packets built here from the e-manual's layouts: Protocol 1.0 FF FF ID LEN
ERR PARAM.. CHK with CHK = ~(ID + LEN + ERR + PARAM..) & 0xFF; Protocol 2.0 from test_scan_helpers.p2_status
(the e-manual's CRC-16 of tests/sim_backend/emanual_client). Mutation run of issue 28: the `corrupt = 1`
mutants of each branch, an `and` for the first `or` of the 1.0 header test, and a 1.0 header cut to its
two FF bytes at the very end survived."""

from __future__ import annotations

import dynamixel_sdk as sdk
import pytest

from drivers.scan import Conflict, parse_status1, parse_status2, scan
from tests.drivers.test_scan_helpers import p2_status


def _p1(sid: int, params: bytes = b"", error: int = 0) -> bytes:
    body = bytes([sid, len(params) + 2, error]) + params
    return b"\xff\xff" + body + bytes([~sum(body) & 0xFF])


def test_protocol_1_counts_each_damaged_packet_in_every_branch_and_finds_each_good_one() -> None:
    good_a, good_b = _p1(3, b"\x1d\x00"), _p1(7, b"\x2a")
    bad_sum = bytearray(_p1(5, b"\x01"))
    bad_sum[-1] ^= 0x01  # checksum off by one bit
    bad_len = b"\xff\xff\x06\x01"  # LEN 1 < 2: no room for the error byte
    noise = b"\xff\x00\x17"  # an FF not followed by FF is no header
    stream = noise + bytes(bad_sum) + bad_len + bytes(bad_sum) + good_a + bad_len + good_b + b"\xff\xff"
    frames = parse_status1(stream)
    assert frames.valid == [(3, b"\x1d\x00"), (7, b"\x2a")]
    assert frames.corrupt == 5  # 2 checksums, 2 lengths, the header cut to FF FF at the end
    assert parse_status1(good_a + b"\xff\xff").corrupt == 1  # a bare FF FF at the end is a cut header


def test_protocol_2_counts_each_damaged_packet_in_every_branch_and_finds_each_good_one() -> None:
    p2 = sdk.PacketHandler(2.0)
    good_a, good_b = p2_status(9), p2_status(4, b"\x1e\x00\x26")
    bad_crc = bytearray(p2_status(2, b"\x01"))
    bad_crc[-1] ^= 0x01
    bad_len = b"\xff\xff\xfd\x00\x01\x03\x00\x55\x00\x00"  # LEN 3 < 4
    stream = bytes(bad_crc) + bad_len + bytes(bad_crc) + good_a + bad_len + good_b + good_a[:6]
    frames = parse_status2(stream, p2)
    assert frames.valid == [(9, b""), (4, b"\x1e\x00\x26")]
    assert frames.corrupt == 5  # 2 CRCs, 2 lengths, the header cut short at the end


def test_a_scan_that_stops_at_a_later_rate_still_fills_the_progress_bar() -> None:
    """Found at the second of four 2.0 rates: the scan stops there and counts the two rates it skips as
    done, so the progress units add up to count_steps (one per 2.0 rate): 1 + 1 + 2."""
    from hil.clock import VirtualClock
    from sim_backend import EmulatedPortHandler, EmulatorConfig, build_bus

    emu = build_bus(EmulatorConfig(ids=(4,), baud=1_000_000), VirtualClock(), wire_timing=False)
    steps: list[int] = []
    rates = (57600, 1_000_000, 2_000_000, 3_000_000)
    report = scan(EmulatedPortHandler(emu), baudrates=rates, protocols=[2], progress=steps.append)
    assert [(f.servo_id, f.baudrate) for f in report.found] == [(4, 1_000_000)]
    assert steps == [1, 1, 2] and sum(steps) == len(rates)


def test_an_id_conflict_warning_names_the_id_not_the_broadcast() -> None:
    text = Conflict(3, 57600, 2, "two replies").message()
    assert (
        text.startswith("warning: ID 3 at 57600 bps, protocol 2: two replies: ") and "broadcast" not in text
    )
    assert (
        Conflict(None, 57600, 2, "two replies").message().startswith("warning: the broadcast ping at 57600")
    )


def _short_write_bus():
    """A bus whose adapter accepts no byte of a write (writePort returns 0: a stalled USB adapter), so the
    SDK's txPacket reports COMM_TX_FAIL."""
    from drivers.dynamixel import Bus
    from hil.clock import VirtualClock
    from sim_backend import EmulatedPortHandler, EmulatorConfig, build_bus

    class ShortWrite(EmulatedPortHandler):
        def writePort(self, packet: list[int]) -> int:  # the SDK's name
            return 0

    emu = build_bus(EmulatorConfig(ids=(1,), baud=57600), VirtualClock(), wire_timing=False)
    return Bus.open(ShortWrite(emu), 57600, 2)


def test_a_ping_that_cannot_be_sent_is_a_comm_error_naming_the_ping() -> None:
    from drivers.errors import CommError
    from drivers.scan import ping_one

    bus = _short_write_bus()
    with pytest.raises(CommError, match=r"^PING: .*\(code -1001\)$"):
        ping_one(bus, 1)
    assert bus.port.is_using is False


def test_answers_at_goes_on_past_a_rate_where_the_ping_cannot_be_sent() -> None:
    from drivers.scan import answers_at

    bus = _short_write_bus()
    assert answers_at(bus, 1, (57600, 1_000_000, 3_000_000)) is None  # each failed send: not there
    assert bus.baudrate == 57600  # back at its own rate


def test_a_shared_id_before_another_servo_is_one_conflict_and_both_ids_are_found() -> None:
    """Two servos on ID 1 and one on ID 2 (their replies in that order): the broadcast lists IDs 1 and 2
    (the duplicate does not end the list), and the shared ID is one conflict, not one per way of seeing
    it (the broadcast's two replies, then the PING of ID 1's two)."""
    from sim_backend import EmulatedPortHandler
    from tests.drivers.test_scan_helpers import _bus_of

    emu = _bus_of([(1, 57600), (1, 57600), (2, 57600)], duplicates=True)
    report = scan(EmulatedPortHandler(emu), baudrates=(57600,), protocols=[2])
    assert [f.servo_id for f in report.found] == [1, 2]
    assert [(c.servo_id, c.baudrate, c.two_replies) for c in report.conflicts] == [(1, 57600, True)]


def test_a_corrupt_reply_beside_a_clean_one_is_an_answer_and_a_conflict_of_that_id() -> None:
    """Two servos on ID 1, one reply damaged: the PING was answered (the clean reply) and the collision is
    reported for ID 1 at the bus's rate and protocol."""
    from drivers.dynamixel import Bus
    from drivers.scan import ping_one
    from sim_backend import EmulatedPortHandler
    from tests.drivers.test_scan_helpers import _bus_of

    emu = _bus_of([(1, 57600), (1, 57600)], duplicates=True)
    bus = Bus.open(EmulatedPortHandler(emu), 57600, 2)
    emu.faults.corrupt_next(1)
    assert ping_one(bus, 1) == (True, Conflict(1, 57600, 2, "a corrupt status packet"))
