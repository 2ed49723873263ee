"""Framing: the e-manual's example packets, agreement with dynamixel_sdk's own packet code, resync."""

from __future__ import annotations

import random

from dynamixel_sdk import Protocol2PacketHandler
from hypothesis import given, settings
from hypothesis import strategies as st

from sim_backend.protocol import (
    Parser1,
    Parser2,
    crc16,
    encode1,
    encode2,
    split_status2,
    status1,
    status2,
    stuff,
    unstuff,
)

H = bytes.fromhex

# Packets copied from the e-manual's Protocol 2.0 / 1.0 "Instruction Details" examples.
EMANUAL_P2_INSTRUCTIONS = [
    (H("FF FF FD 00 01 03 00 01 19 4E"), 1, 0x01, b""),  # ping ID 1
    (H("FF FF FD 00 FE 03 00 01 31 42"), 0xFE, 0x01, b""),  # broadcast ping
    (H("FF FF FD 00 01 07 00 02 84 00 04 00 1D 15"), 1, 0x02, H("84 00 04 00")),  # read Present Position
    (
        H("FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89"),
        1,
        0x03,
        H("74 00 00 02 00 00"),
    ),  # write Goal Position 512
    (H("FF FF FD 00 01 03 00 05 02 CE"), 1, 0x05, b""),  # action
    (H("FF FF FD 00 01 04 00 06 01 A1 E6"), 1, 0x06, H("01")),  # factory reset 0x01
    (H("FF FF FD 00 01 03 00 08 2F 4E"), 1, 0x08, b""),  # reboot
    (H("FF FF FD 00 01 08 00 10 01 44 58 4C 22 B1 DC"), 1, 0x10, H("01 44 58 4C 22")),
    (H("FF FF FD 00 FE 09 00 82 84 00 04 00 01 02 CE FA"), 0xFE, 0x82, H("84 00 04 00 01 02")),  # sync read
    (
        H("FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87"),
        0xFE,
        0x83,
        H("74 00 04 00 01 96 00 00 00 02 AA 00 00 00"),
    ),
    (
        H("FF FF FD 00 FE 0D 00 92 01 90 00 02 00 02 92 00 01 00 1A 05"),
        0xFE,
        0x92,
        H("01 90 00 02 00 02 92 00 01 00"),
    ),
    (
        H("FF FF FD 00 FE 10 00 93 01 20 00 02 00 A0 00 02 1F 00 01 00 50 B7 68"),
        0xFE,
        0x93,
        H("01 20 00 02 00 A0 00 02 1F 00 01 00 50"),
    ),
]


def test_emanual_instruction_examples_encode_and_parse_byte_for_byte() -> None:
    for raw, pid, inst, params in EMANUAL_P2_INSTRUCTIONS:
        assert encode2(pid, inst, params) == raw
        frames = Parser2().feed(raw)
        assert [(f.id, f.instruction, f.params) for f in frames] == [(pid, inst, params)]


def test_emanual_status_examples() -> None:
    assert status2(1, 0, H("06 04 26")) == H("FF FF FD 00 01 07 00 55 00 06 04 26 65 5D")
    assert status2(2, 0, H("06 04 26")) == H("FF FF FD 00 02 07 00 55 00 06 04 26 6F 6D")
    assert status2(1, 0, H("A6 00 00 00")) == H("FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0")
    assert status2(1, 0) == H("FF FF FD 00 01 04 00 55 00 A1 0C")
    assert status2(1, 0, H("77 00")) == H("FF FF FD 00 01 06 00 55 00 77 00 C3 69")


def test_emanual_protocol1_examples() -> None:
    assert encode1(1, 0x03, H("0C 64 AA")) == H("FF FF 01 05 03 0C 64 AA DC")
    assert encode1(1, 0x01) == H("FF FF 01 02 01 FB")
    assert status1(1, 0) == H("FF FF 01 02 00 FC")
    assert encode1(1, 0x02, H("2B 01")) == H("FF FF 01 04 02 2B 01 CC")
    assert status1(1, 0, H("20")) == H("FF FF 01 03 00 20 DB")
    assert encode1(0xFE, 0x92, H("00 02 01 1E 02 02 24")) == H("FF FF FE 09 92 00 02 01 1E 02 02 24 1D")
    frames = Parser1().feed(H("FF FF 01 05 03 0C 64 AA DC"))
    assert [(f.id, f.instruction, f.params) for f in frames] == [(1, 3, H("0C 64 AA"))]


def test_crc_equals_the_sdk_table_for_random_data() -> None:
    sdk = Protocol2PacketHandler()
    r = random.Random(7)
    for _ in range(200):
        data = bytes(r.randrange(256) for _ in range(r.randrange(1, 60)))
        assert crc16(data) == sdk.updateCRC(0, list(data), len(data))


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=64).map(lambda b: b.replace(b"\xfe", b"\xfd")))
def test_stuffing_round_trips_and_matches_the_sdk(field: bytes) -> None:
    # field biased towards FF/FD patterns by the replacement above
    field = b"\x03" + field
    assert unstuff(stuff(field)) == field
    assert b"\xff\xff\xfd" not in stuff(field).replace(b"\xff\xff\xfd\xfd", b"")
    sdk = Protocol2PacketHandler()
    length = len(field) + 2
    pkt = [0xFF, 0xFF, 0xFD, 0x00, 1, length & 0xFF, length >> 8, *field, 0, 0]
    out = sdk.addStuffing(pkt)
    assert bytes(out[7:-2]) == stuff(field)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 252), st.integers(0, 255), st.binary(max_size=40))
def test_frames_with_any_payload_survive_a_noisy_stream(pid: int, inst: int, params: bytes) -> None:
    raw = encode2(pid, inst, params)
    stream = b"\x00\xff\xff\xfd" + raw[:5] + raw  # garbage, then a truncated copy, then the frame
    frames = Parser2().feed(stream)
    assert (frames[-1].id, frames[-1].instruction, frames[-1].params) == (pid, inst, params)


def test_bad_crc_is_dropped_and_counted_and_the_next_frame_parses() -> None:
    good = encode2(1, 0x01)
    bad = bytearray(encode2(1, 0x02, H("84 00 04 00")))
    bad[-1] ^= 0x55
    p = Parser2()
    frames = p.feed(bytes(bad) + good)
    assert [f.instruction for f in frames] == [0x01]
    assert p.bad_frames == 1


def test_byte_at_a_time_feeding_gives_the_same_frames() -> None:
    raw = b"".join(r for r, *_ in EMANUAL_P2_INSTRUCTIONS)
    p = Parser2()
    frames = [f for b in raw for f in p.feed(bytes((b,)))]
    assert len(frames) == len(EMANUAL_P2_INSTRUCTIONS)


def test_truncated_frame_is_abandoned_for_a_later_complete_one() -> None:
    p = Parser1()
    frames = p.feed(H("FF FF 01 10") + encode1(1, 0x01))  # LEN 16 promised, never delivered
    assert [(f.id, f.instruction) for f in frames] == [(1, 1)]


def test_split_status_reads_back_what_status2_builds() -> None:
    data = status2(1, 0x80, H("FF FF FD 00")) + b"\x00" + status2(2, 4)
    assert split_status2(data) == [(1, 0x80, H("FF FF FD 00")), (2, 4, b"")]
