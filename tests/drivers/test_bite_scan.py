"""drivers/scan.py's status parsers on one stream with every kind of damage, several times over: each damaged
packet is counted once, in every branch (a count that restarted at 1 in any branch shows), and every good
packet after the damage is found. Packets built here from the e-manual's layouts: Protocol 1.0 FF FF ID LEN
ERR PARAM.. CHK with CHK = ~(ID + LEN + ERR + PARAM..) & 0xFF; Protocol 2.0 from test_scan_helpers.p2_status
(the e-manual's CRC-16 of tests/sim_backend/emanual_client). Mutation run of issue 28: the `corrupt = 1`
mutants of each branch, an `and` for the first `or` of the 1.0 header test, and a 1.0 header cut to its
two FF bytes at the very end survived."""

from __future__ import annotations

import dynamixel_sdk as sdk

from drivers.scan import parse_status1, parse_status2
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
