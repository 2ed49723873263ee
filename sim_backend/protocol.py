"""Device-side framing of Dynamixel Protocol 2.0 and 1.0 (e-manual "Protocol 2.0" / "Protocol 1.0").

Protocol 2.0 instruction packet: ``FF FF FD 00 ID LEN_L LEN_H INST PARAM... CRC_L CRC_H`` with
``LEN = params + 3``; status packet ``FF FF FD 00 ID LEN_L LEN_H 55 ERR PARAM... CRC_L CRC_H`` with
``LEN = params + 4``. The CRC is CRC-16 with polynomial 0x8005, initial value 0, no reflection (the
e-manual's "CRC Calculation" table), computed over everything from the first header byte to the last
parameter *after* byte stuffing. Stuffing ("Packet Process"): in the instruction..parameter field every
``FF FF FD`` gets an extra ``FD``; LEN counts the stuffed bytes.

Protocol 1.0 packet: ``FF FF ID LEN INST PARAM... CHKSUM`` with ``LEN = params + 2`` and
``CHKSUM = ~(ID + LEN + INST + params) & 0xFF``; a status packet carries ERR in place of INST.

Receiving ("Processing Order of Reception"): search the header, check the ID, wait for LEN bytes, check the
CRC, then unstuff. The stream parsers here do exactly that and resynchronise after garbage:

* garbage before a header is skipped;
* a frame whose CRC (2.0) or checksum (1.0) does not match is discarded and *not answered*. The e-manual
  lists an error number for it (2.0: 0x03 "CRC Error"; 1.0: bit 4 "Checksum Error"), but a damaged frame's
  ID byte cannot be trusted, and MX firmware stays silent on such frames; the host sees a timeout. The
  parser counts these (`bad_frames`) and rescans from the byte after the bad header, so a valid frame hidden
  inside the damaged one is still found;
* a truncated frame (its LEN promises more bytes than ever arrive) is abandoned as soon as a complete,
  CRC-valid frame starts after its header, or when the owner calls `expire()` (the real servo drops a
  partial packet after an inter-byte timeout; the transport calls `expire()` on such a gap);
* a LEN that is impossible (below the minimum or above `MAX_LENGTH`) marks a false header: skip one byte.
"""

from __future__ import annotations

from dataclasses import dataclass

HEADER2 = b"\xff\xff\xfd\x00"
HEADER1 = b"\xff\xff"
BROADCAST_ID = 0xFE
STATUS_INSTRUCTION = 0x55
# The MX's receive buffer is far smaller; 1024 matches dynamixel_sdk's TXPACKET_MAX_LEN so that anything
# the SDK can send parses, while a random LEN_H still marks a false header most of the time.
MAX_LENGTH = 1024
MAX_LENGTH_1 = 253


def _make_crc_table() -> tuple[int, ...]:
    table = []
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


CRC_TABLE: tuple[int, ...] = _make_crc_table()


def crc16(data: bytes | bytearray | memoryview, crc: int = 0) -> int:
    """CRC-16 (poly 0x8005, MSB first, init 0) as in the e-manual's `update_crc` (Protocol 2.0 "CRC")."""
    table = CRC_TABLE
    for b in data:
        crc = ((crc << 8) & 0xFFFF) ^ table[((crc >> 8) ^ b) & 0xFF]
    return crc


def checksum1(body: bytes | bytearray) -> int:
    """Protocol 1.0 checksum over ID..last parameter: ones' complement of the low byte of the sum."""
    return (~sum(body)) & 0xFF


def stuff(field: bytes) -> bytes:
    """Byte stuffing of the instruction..parameter field: ``FF FF FD`` -> ``FF FF FD FD``.

    The pattern may straddle the header (``... LEN_H`` cannot be ``FF FF``-terminated in practice), so
    only the field itself is scanned, as the e-manual's inspection range says. Left to right, without
    overlap, as the e-manual's "add Byte Stuffing" reads and dynamixel_sdk's addStuffing does: exactly
    `bytes.replace`.
    """
    return field.replace(b"\xff\xff\xfd", b"\xff\xff\xfd\xfd")


def unstuff(field: bytes) -> bytes:
    """Inverse of `stuff`: ``FF FF FD FD`` -> ``FF FF FD``."""
    return field.replace(b"\xff\xff\xfd\xfd", b"\xff\xff\xfd")


@dataclass(frozen=True, slots=True)
class Frame:
    """One received, verified instruction packet (parameters already unstuffed)."""

    protocol: int
    id: int
    instruction: int
    params: bytes


def encode2(packet_id: int, instruction: int, params: bytes = b"") -> bytes:
    """A Protocol 2.0 packet (instruction, or status when `instruction` is 0x55 and params start with ERR)."""
    field = stuff(bytes((instruction,)) + bytes(params))
    length = len(field) + 2
    head = HEADER2 + bytes((packet_id, length & 0xFF, length >> 8))
    body = head + field
    crc = crc16(body)
    return body + bytes((crc & 0xFF, crc >> 8))


def status2(packet_id: int, error: int, params: bytes = b"") -> bytes:
    """A Protocol 2.0 status packet: instruction 0x55, then the error byte, then the parameters."""
    return encode2(packet_id, STATUS_INSTRUCTION, bytes((error,)) + bytes(params))


def encode1(packet_id: int, instruction: int, params: bytes = b"") -> bytes:
    """A Protocol 1.0 packet; for a status packet pass the error byte as `instruction`."""
    body = bytes((packet_id, len(params) + 2, instruction)) + bytes(params)
    return HEADER1 + body + bytes((checksum1(body),))


def status1(packet_id: int, error: int, params: bytes = b"") -> bytes:
    """A Protocol 1.0 status packet."""
    return encode1(packet_id, error, params)


class _StreamParser:
    """Incremental instruction-packet parser: `feed(bytes) -> list[Frame]`, shared by both protocols.

    Never raises on any input. Subclasses give the header, `_check` (at a header position: the frame
    length if complete and valid, 0 if incomplete, -1 if not a header, -2 if the CRC/checksum fails),
    `_frame` (the Frame of a valid raw packet) and `_keep` (how many trailing bytes may start a header).
    See the module docstring for what happens to garbage, damaged and truncated frames.
    """

    protocol: int
    header: bytes

    def __init__(self) -> None:
        self._buf = bytearray()
        self.bad_frames = 0
        self.skipped_bytes = 0

    def expire(self) -> None:
        """Drop any partial frame (the servo's inter-byte timeout)."""
        self.skipped_bytes += len(self._buf)
        self._buf.clear()

    @property
    def pending(self) -> int:
        return len(self._buf)

    def _check(self, buf: bytearray, p: int) -> int:
        raise NotImplementedError

    def _frame(self, raw: bytes) -> Frame:
        raise NotImplementedError

    def _keep(self, buf: bytearray) -> int:
        raise NotImplementedError

    def feed(self, data: bytes) -> list[Frame]:
        buf = self._buf
        buf += data
        frames: list[Frame] = []
        header = self.header
        while True:
            p = buf.find(header)
            if p < 0:
                keep = self._keep(buf)
                self.skipped_bytes += len(buf) - keep
                del buf[: len(buf) - keep]
                return frames
            if p:
                self.skipped_bytes += p
                del buf[:p]
            r = self._check(buf, 0)
            if r > 0:
                raw = bytes(buf[:r])
                del buf[:r]
                frames.append(self._frame(raw))
                continue
            if r < 0:  # not a header here, or a damaged frame: move one byte on
                if r == -2:
                    self.bad_frames += 1
                self.skipped_bytes += 1
                del buf[:1]
                continue
            # incomplete: a complete valid frame starting later means this one was truncated
            q = buf.find(header, 1)
            while q > 0:
                if self._check(buf, q) > 0:
                    break
                q = buf.find(header, q + 1)
            if q > 0:
                self.bad_frames += 1
                self.skipped_bytes += q
                del buf[:q]
                continue
            return frames


class Parser2(_StreamParser):
    """Incremental Protocol 2.0 instruction parser; the buffer is bounded by MAX_LENGTH + header."""

    protocol = 2
    header = HEADER2

    def _check(self, buf: bytearray, p: int) -> int:
        n = len(buf)
        if n - p < 7:
            return 0
        if buf[p + 4] in (0xFF, 0xFD):
            return -1
        length = buf[p + 5] | (buf[p + 6] << 8)
        if length < 3 or length > MAX_LENGTH:
            return -1
        total = 7 + length
        if n - p < total:
            return 0
        end = p + total
        crc = crc16(memoryview(buf)[p : end - 2])
        if crc != (buf[end - 2] | (buf[end - 1] << 8)):
            return -2
        return total

    def _frame(self, raw: bytes) -> Frame:
        field = unstuff(raw[7:-2])
        return Frame(2, raw[4], field[0], field[1:])

    def _keep(self, buf: bytearray) -> int:
        for k in (3, 2, 1):  # a possible header prefix at the end (a shorter buffer never equals it)
            if buf[-k:] == HEADER2[:k]:
                return k
        return 0


class Parser1(_StreamParser):
    """Incremental Protocol 1.0 instruction parser, same contract as `Parser2`."""

    protocol = 1
    header = HEADER1

    def _check(self, buf: bytearray, p: int) -> int:
        n = len(buf)
        if n - p < 4:
            return 0
        # FF FF FF...: the first FF is line noise before the real header
        if buf[p + 2] == 0xFF:
            return -1
        length = buf[p + 3]
        if length < 2 or length > MAX_LENGTH_1:
            return -1
        total = 4 + length
        if n - p < total:
            return 0
        if checksum1(buf[p + 2 : p + total - 1]) != buf[p + total - 1]:
            return -2
        return total

    def _frame(self, raw: bytes) -> Frame:
        return Frame(1, raw[2], raw[4], raw[5:-1])

    def _keep(self, buf: bytearray) -> int:
        return 1 if buf[-1:] == b"\xff" else 0


def split_status2(data: bytes) -> list[tuple[int, int, bytes]]:
    """Host-side helper for tests and tools: every valid status packet in `data` as (id, error, params)."""
    out = []
    i = 0
    while True:
        p = data.find(HEADER2, i)
        if p < 0 or len(data) - p < 11:
            return out
        length = data[p + 5] | (data[p + 6] << 8)
        end = p + 7 + length
        if length < 4 or end > len(data) or crc16(data[p : end - 2]) != (data[end - 2] | data[end - 1] << 8):
            i = p + 1
            continue
        field = unstuff(data[p + 7 : end - 2])
        if field[0] == STATUS_INSTRUCTION:
            out.append((data[p + 4], field[1], field[2:]))
        i = end
