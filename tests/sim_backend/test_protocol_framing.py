"""Framing edge cases of sim_backend.protocol: what the emulator's receiver does with the bytes a real bus
carries (line noise, damaged and cut-off packets, reserved IDs, long packets, stuffed fields).

Every expected packet is built by tests/sim_backend/emanual_client.py (written from the e-manual alone) or
copied from the e-manual; every expected count comes from how the test assembled its stream. Protocol 2.0:
e-manual "Protocol 2.0" (Instruction Packet, Packet ID, Length, Packet Process); 1.0: "Protocol 1.0".
"""

from __future__ import annotations

import random

from dynamixel_sdk import Protocol2PacketHandler

from sim_backend import protocol
from sim_backend.protocol import (
    MAX_LENGTH,
    MAX_LENGTH_1,
    Parser1,
    Parser2,
    crc16,
    encode1,
    encode2,
    split_status2,
    status2,
    stuff,
    unstuff,
)
from tests.sim_backend.emanual_client import crc_16, instruction_packet, instruction_packet1

H = bytes.fromhex
PING1 = H("FF FF FD 00 01 03 00 01 19 4E")  # e-manual Ping example 1
READ1 = H("FF FF FD 00 01 07 00 02 84 00 04 00 1D 15")  # e-manual Read example
P1_PING = H("FF FF 01 02 01 FB")  # e-manual 1.0 Ping example


def _frames(parser: Parser1 | Parser2, *chunks: bytes) -> list[tuple[int, int, int, bytes]]:
    return [(f.protocol, f.id, f.instruction, f.params) for c in chunks for f in parser.feed(c)]


def _with_crc(head: bytes) -> bytes:
    """`head` followed by its CRC (e-manual "CRC Calculation"), without any check of what `head` is."""
    crc = crc_16(head)
    return head + bytes((crc & 0xFF, crc >> 8))


def _checksummed1(body: bytes) -> bytes:
    """FF FF, `body` (ID..last parameter) and the e-manual 1.0 checksum ~sum, whatever `body` says."""
    return b"\xff\xff" + body + bytes((~sum(body) & 0xFF,))


# ---- CRC and stuffing ------------------------------------------------------------------------------------
def test_the_crc_table_is_the_one_in_the_emanual_and_the_sdk() -> None:
    # The table is built once at import; build it again here so that its construction is what is checked.
    table = protocol._make_crc_table()
    sdk = Protocol2PacketHandler()
    assert table == tuple(sdk.updateCRC(0, [b], 1) for b in range(256))  # the SDK's literal table
    assert table[:8] == (0x0000, 0x8005, 0x800F, 0x000A, 0x801B, 0x001E, 0x0014, 0x8011)  # e-manual
    # CRC-16 poly 0x8005, init 0, no reflection is the catalogued CRC-16/UMTS: check value 0xFEE8
    assert crc16(b"123456789") == 0xFEE8


def test_stuffing_marks_every_ff_ff_fd_wherever_it_stands() -> None:
    # worked by hand from the e-manual rule "when FF FF FD appears, add FD", scanning left to right
    cases = [
        (H("FF FF FD"), H("FF FF FD FD")),  # at the very start of the field
        (H("55 FF FF FD 00 FF FF FD"), H("55 FF FF FD FD 00 FF FF FD FD")),  # twice
        (H("FF FF FF FD"), H("FF FF FF FD FD")),  # a third FF before it
        (H("FF FF FD FF FF FD FF FF FD"), H("FF FF FD FD FF FF FD FD FF FF FD FD")),  # back to back
        (H("FF FD FF FF 00 FD"), H("FF FD FF FF 00 FD")),  # nothing to stuff
    ]
    for plain, stuffed in cases:
        assert stuff(plain) == stuffed
        assert unstuff(stuffed) == plain


def test_a_field_with_two_stuffed_patterns_goes_out_and_comes_back_intact() -> None:
    # a SYNC WRITE whose data holds FF FF FD twice (two Goal Positions of 0xFDFFFF..)
    params = H("74 00 04 00 01 FF FF FD 00 02 FF FF FD 00")
    raw = instruction_packet(0xFE, 0x83, params)
    assert raw.count(H("FF FF FD FD")) == 2
    assert encode2(0xFE, 0x83, params) == raw
    assert _frames(Parser2(), raw) == [(2, 0xFE, 0x83, params)]


# ---- encoding --------------------------------------------------------------------------------------------
def test_a_packet_without_parameters_is_header_id_length_instruction_crc() -> None:
    assert encode2(1, 0x01) == PING1  # params default to none
    assert encode1(1, 0x01) == P1_PING


def test_packets_longer_than_255_bytes_and_length_bytes_ff_fd_encode_and_parse() -> None:
    # LEN = params + 3: 253 (LEN_L FD), 255 (LEN_L FF), 303 and 1020 (LEN_H 1 and 3)
    for n in (250, 252, 300, 1017):
        params = bytes(i % 251 for i in range(n))
        raw = instruction_packet(0xFE, 0x83, params)
        assert encode2(0xFE, 0x83, params) == raw
        assert _frames(Parser2(), raw) == [(2, 0xFE, 0x83, params)]


def test_the_largest_length_parses_and_one_more_is_a_false_header() -> None:
    big = instruction_packet(1, 0x03, bytes(MAX_LENGTH - 3))  # LEN = MAX_LENGTH, a valid CRC
    assert _frames(Parser2(), big) == [(2, 1, 0x03, bytes(MAX_LENGTH - 3))]
    p = Parser2()
    too_big = instruction_packet(1, 0x03, bytes(MAX_LENGTH - 2))  # LEN = MAX_LENGTH + 1, a valid CRC
    assert _frames(p, too_big, PING1) == [(2, 1, 0x01, b"")]
    assert (p.bad_frames, p.skipped_bytes + p.pending) == (0, len(too_big))
    # Protocol 1.0: LEN is one byte; up to MAX_LENGTH_1 is a packet
    body = bytes((1, MAX_LENGTH_1, 0x03)) + bytes(MAX_LENGTH_1 - 2)
    assert _frames(Parser1(), _checksummed1(body)) == [(1, 1, 0x03, bytes(MAX_LENGTH_1 - 2))]
    p1 = Parser1()
    body = bytes((1, MAX_LENGTH_1 + 1, 0x03)) + bytes(MAX_LENGTH_1 - 1)
    assert _frames(p1, _checksummed1(body), P1_PING) == [(1, 1, 0x01, b"")]
    assert p1.bad_frames == 0


def test_a_status_packet_is_the_instruction_0x55_with_the_error_first() -> None:
    data = bytes(range(256)) + bytes(44)  # a 300-byte read: LEN 305, two length bytes
    assert status2(3, 0x80, data) == instruction_packet(3, 0x55, b"\x80" + data)


# ---- what is not a packet --------------------------------------------------------------------------------
def test_reserved_ids_fd_and_ff_are_not_packets_even_with_a_valid_crc() -> None:
    # e-manual "Packet ID": 253 (0xFD) and 255 (0xFF) are not used, to avoid a duplicate of the header
    for reserved in (0xFD, 0xFF):
        p = Parser2()
        fake = instruction_packet(reserved, 0x01)
        assert _frames(p, fake, READ1) == [(2, 1, 0x02, H("84 00 04 00"))]
        assert (p.bad_frames, p.skipped_bytes, p.pending) == (0, len(fake), 0)
    p1 = Parser1()
    fake1 = instruction_packet1(0xFF, 0x01)  # FF FF FF 02 01 FD: the third FF is the header's
    assert _frames(p1, fake1, P1_PING) == [(1, 1, 0x01, b"")]
    assert (p1.bad_frames, p1.skipped_bytes, p1.pending) == (0, len(fake1), 0)


def test_a_length_below_the_minimum_is_a_false_header_even_with_a_matching_crc() -> None:
    # 2.0: LEN counts INST + CRC at least (3); 1.0: INST + CHECKSUM at least (2)
    for length in (0, 1, 2):
        p = Parser2()
        fake = _with_crc(bytes((0xFF, 0xFF, 0xFD, 0x00, 1, length, 0)))
        assert _frames(p, fake, PING1) == [(2, 1, 0x01, b"")]
        assert p.bad_frames == 0
    for length in (0, 1):
        p1 = Parser1()
        fake1 = _checksummed1(bytes((5, length)))  # FF FF 05 01 F9: ID 5, LEN 1, a matching checksum
        assert _frames(p1, fake1, P1_PING) == [(1, 1, 0x01, b"")]
        assert p1.bad_frames == 0


def test_a_stray_ff_before_a_protocol_1_packet_is_line_noise() -> None:
    p = Parser1()
    assert _frames(p, b"\xff" + P1_PING) == [(1, 1, 0x01, b"")]
    assert (p.bad_frames, p.skipped_bytes, p.pending) == (0, 1, 0)
    p2 = Parser2()
    assert _frames(p2, b"\xff" + PING1) == [(2, 1, 0x01, b"")]
    assert (p2.bad_frames, p2.skipped_bytes, p2.pending) == (0, 1, 0)


def test_each_damaged_packet_is_counted_once_and_the_good_ones_still_parse() -> None:
    def damaged(raw: bytes) -> bytes:
        return raw[:-1] + bytes((raw[-1] ^ 0x5A,))

    p = Parser2()
    stream = damaged(READ1) + PING1 + damaged(PING1) + damaged(instruction_packet(2, 0x01)) + READ1
    assert _frames(p, stream) == [(2, 1, 0x01, b""), (2, 1, 0x02, H("84 00 04 00"))]
    assert (p.bad_frames, p.skipped_bytes, p.pending) == (3, len(stream) - len(PING1) - len(READ1), 0)
    p1 = Parser1()
    write = instruction_packet1(1, 0x03, H("1E 00 02"))
    assert _frames(p1, damaged(write), damaged(P1_PING), write) == [(1, 1, 0x03, H("1E 00 02"))]
    assert (p1.bad_frames, p1.skipped_bytes, p1.pending) == (2, len(write) + len(P1_PING), 0)


# ---- cut-off packets -------------------------------------------------------------------------------------
# A SYNC WRITE to ID 3 cut after 12 bytes: its LEN (0x6B) promises more than the rest of each stream below.
CUT = instruction_packet(3, 0x83, bytes(range(2, 106)))[:12]
READ2 = instruction_packet(2, 0x02, H("84 00 04 00"))


def test_a_cut_off_packet_gives_way_to_every_complete_packet_after_it() -> None:
    p = Parser2()
    assert CUT[5] == 0x6B and 0x01 not in CUT
    assert _frames(p, CUT + PING1 + READ2) == [(2, 1, 0x01, b""), (2, 2, 0x02, H("84 00 04 00"))]
    assert (p.bad_frames, p.skipped_bytes, p.pending) == (1, len(CUT), 0)
    assert _frames(p, CUT + READ1) == [(2, 1, 0x02, H("84 00 04 00"))]  # a second one, counted too
    assert (p.bad_frames, p.skipped_bytes, p.pending) == (2, 2 * len(CUT), 0)


def test_a_false_header_between_a_cut_off_packet_and_a_good_one_is_passed_over() -> None:
    p = Parser2()
    stream = CUT + instruction_packet(0xFF, 0x01) + PING1 + READ2
    assert _frames(p, stream) == [(2, 1, 0x01, b""), (2, 2, 0x02, H("84 00 04 00"))]
    assert (p.bad_frames, p.skipped_bytes + p.pending) == (1, len(stream) - len(PING1) - len(READ2))
    # 1.0: a cut-off READ (LEN 0x40 promised), a stray FF, then two packets
    p1 = Parser1()
    read = instruction_packet1(2, 0x02, H("24 02"))
    stream1 = H("FF FF 07 40 03 1E") + b"\xff" + P1_PING + read
    assert _frames(p1, stream1) == [(1, 1, 0x01, b""), (1, 2, 0x02, H("24 02"))]
    assert (p1.bad_frames, p1.skipped_bytes, p1.pending) == (1, 7, 0)


def test_ff_ff_inside_a_protocol_1_packet_does_not_cut_it_short() -> None:
    # Protocol 1.0 has no stuffing: a parameter pair FF FF looks like a header until the packet is whole
    write = instruction_packet1(1, 0x03, H("06 FF FF FF 0F"))  # WRITE at 6: FF FF mid-packet
    p = Parser1()
    assert _frames(p, *(bytes((b,)) for b in write)) == [(1, 1, 0x03, H("06 FF FF FF 0F"))]
    assert (p.bad_frames, p.skipped_bytes, p.pending) == (0, 0, 0)


def test_a_partial_packet_is_dropped_after_an_inter_byte_gap() -> None:
    # the servo's receive timeout: what arrives after the gap does not complete the old packet
    for parser, raw in ((Parser2(), READ1), (Parser1(), P1_PING)):
        assert _frames(parser, b"\x00" + raw[:5]) == []  # one byte of noise, then the start of a packet
        assert (parser.skipped_bytes, parser.pending) == (1, 5)
        parser.expire()
        assert _frames(parser, raw[5:]) == []
        assert (parser.bad_frames, parser.skipped_bytes + parser.pending, parser.pending) == (
            0,
            1 + len(raw),
            0,
        )
        assert _frames(parser, raw) != []  # and the next whole packet parses


# ---- garbage accounting (the bus's `garbage` counter) ----------------------------------------------------
def test_garbage_is_counted_at_once_and_only_a_possible_header_start_waits() -> None:
    cases2 = [
        (H("00 01 02 03"), 0),
        (H("00 FF"), 1),
        (H("00 FF FF"), 2),
        (H("00 FF FF FD"), 3),
        (H("00 FF FD"), 0),
        (H("FF FF FD 00 FF 03 00"), 0),  # reserved ID 0xFF: dropped as soon as the ID arrives
        (H("FF FF FD 00 01 02 00"), 0),  # LEN 2: dropped as soon as the LEN arrives
        (H("FF FF FD 00 01 03 00"), 7),  # a plausible start: waits for the rest
    ]
    for data, waiting in cases2:
        p = Parser2()
        assert _frames(p, data) == []
        assert (p.pending, p.skipped_bytes, p.bad_frames) == (waiting, len(data) - waiting, 0), data.hex()
    cases1 = [
        (H("00 00"), 0),
        (H("00 00 FF"), 1),
        (H("FF FF 01 01"), 0),  # LEN 1: not a packet, known at the fourth byte
        (H("FF FF 01 02"), 4),
    ]
    for data, waiting in cases1:
        p1 = Parser1()
        assert _frames(p1, data) == []
        assert (p1.pending, p1.skipped_bytes, p1.bad_frames) == (waiting, len(data) - waiting, 0), data.hex()


def _noisy_stream2(r: random.Random) -> tuple[bytes, list[tuple[int, int, int, bytes]], int]:
    """Valid packets with noise, damaged and cut-off packets between them; returns the stream, the packets
    that must come out, and the bytes they take."""
    out, want, used = bytearray(), [], 0
    for _ in range(r.randrange(1, 6)):
        kind = r.randrange(4)
        if kind == 0:  # noise without FF, so it cannot start a header by itself
            out += bytes(r.randrange(0xFF) for _ in range(r.randrange(1, 9)))
        elif kind == 1:  # a damaged packet
            raw = bytearray(
                instruction_packet(r.randrange(253), 0x03, bytes(r.randrange(256) for _ in range(6)))
            )
            raw[-2] ^= 1 + r.randrange(255)
            out += raw
        elif kind == 2:  # a cut-off packet that promises more than the whole stream
            out += instruction_packet(r.randrange(253), 0x83, bytes(400))[: r.randrange(7, 20)]
        pid, inst = r.randrange(253), r.choice((0x01, 0x02, 0x03, 0x83))
        params = bytes(r.choice((0x00, 0xFD, 0xFF, r.randrange(256))) for _ in range(r.randrange(12)))
        raw = instruction_packet(pid, inst, params)
        out += raw
        want.append((2, pid, inst, params))
        used += len(raw)
    return bytes(out), want, used


def test_noisy_streams_give_every_packet_and_account_for_every_other_byte() -> None:
    r = random.Random(17)
    for _ in range(150):
        stream, want, used = _noisy_stream2(r)
        p = Parser2()
        assert _frames(p, stream) == want
        assert p.skipped_bytes + p.pending + used == len(stream)
        # split anywhere, the same packets and the same count of damaged packets
        k = r.randrange(len(stream) + 1)
        q = Parser2()
        assert _frames(q, stream[:k], stream[k:]) == want
        assert (q.bad_frames, q.skipped_bytes + q.pending) == (p.bad_frames, p.skipped_bytes + p.pending)


def test_a_stream_split_at_every_byte_gives_the_same_packets() -> None:
    stream2 = b"\x00\xff" + CUT + b"\xff\xff\xfd" + PING1 + READ1[:-1] + b"\x00" + READ2 + b"\xff"
    want2 = [(2, 1, 0x01, b""), (2, 2, 0x02, H("84 00 04 00"))]
    write = instruction_packet1(1, 0x03, H("06 FF FF FF 0F"))
    stream1 = b"\x00\xff" + H("FF FF 07 40 03") + b"\xff" + P1_PING + write[:-1] + b"\x00" + write + b"\xff"
    want1 = [(1, 1, 0x01, b""), (1, 1, 0x03, H("06 FF FF FF 0F"))]
    for make, stream, want in ((Parser2, stream2, want2), (Parser1, stream1, want1)):
        whole = make()
        assert _frames(whole, stream) == want
        for k in range(len(stream) + 1):
            p = make()
            assert _frames(p, stream[:k], stream[k:]) == want, (make.__name__, k)
            assert (p.bad_frames, p.skipped_bytes, p.pending) == (
                whole.bad_frames,
                whole.skipped_bytes,
                whole.pending,
            ), (make.__name__, k)
        p = make()
        assert _frames(p, *(bytes((b,)) for b in stream)) == want


# ---- the host-side status splitter (tests and tools) -----------------------------------------------------
def test_split_status_keeps_only_whole_valid_status_packets() -> None:
    long_read = bytes(range(256)) + bytes(44)
    good = [
        instruction_packet(1, 0x55, H("00 06 04 26")),  # e-manual Ping status of ID 1
        instruction_packet(2, 0x55, b"\x00" + long_read),  # LEN 305
        instruction_packet(3, 0x55, H("80 FF FF FD 00")),  # stuffed
    ]
    bad = bytearray(instruction_packet(4, 0x55, H("00 A6 00 00 00")))
    bad[-1] ^= 0x33
    stream = (
        b"\x00\xff"
        + bytes(bad)  # damaged
        + good[0]
        + _with_crc(H("FF FF FD 00 05 03 00 55"))  # LEN 3: no room for the error byte
        + PING1  # an instruction packet, not a status
        + good[1]
        + good[2]
        + H("FF FF FD 00 06")  # cut off at the end
    )
    assert split_status2(stream) == [(1, 0, H("06 04 26")), (2, 0, long_read), (3, 0x80, H("FF FF FD 00"))]
    assert split_status2(good[0][:-1]) == []
    assert split_status2(bytes(bad) + good[0][:9]) == []
