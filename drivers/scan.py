"""Find the servos on a port: Protocol 2.0 broadcast ping per baud rate, then a Protocol 1.0 sweep.

Order (what a first hour on the bench needs, fastest answer first):
1. Protocol 2.0: one broadcast PING per baud rate, common rates first. Every 2.0 servo answers it with
   model number and firmware, "according to their arranged order" (Protocol 2.0 e-manual, Ping): each
   waits its turn by ID, which is why the SDK allows 3 ms per ID (its broadcastPing). The scan stops at
   the first rate where servos answer (servos on one bus share a rate) unless `all_bauds`.
2. Protocol 1.0 (no broadcast ping in 1.0 that answers per servo): one PING per ID and rate, only when
   asked or when 2.0 found nothing.

ID conflicts: two servos with one ID answer the same instruction at the same time. On a real bus their
bytes collide (a status packet with a bad CRC/checksum); where they take turns, the host sees two status
packets from one ID. Both are reported as `Conflict`s, never dropped. Each found ID is pinged once more on
its own, and that reply window is checked for either sign.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import dynamixel_sdk as sdk
import serial

from drivers.dynamixel import Bus, PingResult
from drivers.errors import BenchError, CommError, PortError, ServoNotFound, rate_text

# Common rates first: 57600 is the factory default, 1 M and 3 M what setups use (facts file, addr 8).
SCAN_BAUDRATES: tuple[int, ...] = (57600, 1_000_000, 3_000_000, 115200, 2_000_000, 4_000_000, 4_500_000, 9600)
BROADCAST_SLOT_MS = 3.0  # per ID: the SDK's broadcastPing allowance for the servos' turns
P2_PING_STATUS = 14  # bytes: header 4, ID, length 2, 0x55, error, model 2, firmware, CRC 2
P1_PING_STATUS = 6  # FF FF ID LEN ERR CHK


@dataclass(frozen=True, slots=True)
class Conflict:
    """Replies that collided: a possible ID conflict (or noise) at one baud rate and protocol."""

    servo_id: int | None
    baudrate: int
    protocol: int
    detail: str
    two_replies: bool = False  # two valid status packets for one ID (not just a corrupt one)

    def message(self) -> str:
        who = f"ID {self.servo_id}" if self.servo_id is not None else "the broadcast ping"
        return (
            f"warning: {who} at {self.baudrate} bps, protocol {self.protocol}: {self.detail}: two servos may "
            f"share an ID; connect them one at a time and give each its own (`tbg-hil setup --new-id`)"
        )


@dataclass(frozen=True, slots=True)
class ScanReport:
    found: tuple[PingResult, ...]
    conflicts: tuple[Conflict, ...] = ()
    bauds_tried: tuple[tuple[int, int], ...] = ()  # (protocol, baud) in the order tried


_Hits = tuple[list[PingResult], list["Conflict"]]


@dataclass
class _Frames:
    """Status packets parsed from raw bytes: (id, parameters) of the valid ones, and the corrupt count."""

    valid: list[tuple[int, bytes]] = field(default_factory=list)
    corrupt: int = 0


def parse_status2(raw: bytes, packet: Any) -> _Frames:
    """Protocol 2.0 status packets (FF FF FD 00 ID LEN_L LEN_H 0x55 ERR PARAM.. CRC_L CRC_H) in `raw`."""
    out = _Frames()
    i, n = 0, len(raw)
    while i + 3 <= n:
        if raw[i : i + 4] != b"\xff\xff\xfd\x00":
            i += 1
            continue
        if i + 7 > n:
            out.corrupt += 1  # a truncated header: bytes lost in a collision
            break
        length = raw[i + 5] | (raw[i + 6] << 8)
        end = i + 7 + length
        if length < 4 or end > n:
            out.corrupt += 1
            i += 3
            continue
        crc = raw[end - 2] | (raw[end - 1] << 8)
        if raw[i + 7] == 0x55 and packet.updateCRC(0, list(raw[i : end - 2]), end - 2 - i) == crc:
            out.valid.append((raw[i + 4], bytes(raw[i + 9 : end - 2])))
            i = end
        else:
            out.corrupt += 1
            i += 3
    return out


def parse_status1(raw: bytes) -> _Frames:
    """Protocol 1.0 status packets (FF FF ID LEN ERR PARAM.. CHK, CHK = ~sum(ID..PARAM)) in `raw`."""
    out = _Frames()
    i, n = 0, len(raw)
    while i + 1 < n:
        if raw[i] != 0xFF or raw[i + 1] != 0xFF or (i + 2 < n and raw[i + 2] == 0xFF):
            i += 1
            continue
        if i + 4 > n:
            out.corrupt += 1
            break
        length = raw[i + 3]
        end = i + 4 + length
        if length < 2 or end > n:
            out.corrupt += 1
            i += 2
            continue
        if (~sum(raw[i + 2 : end - 1])) & 0xFF == raw[end - 1]:
            out.valid.append((raw[i + 2], bytes(raw[i + 5 : end - 1])))
            i = end
        else:
            out.corrupt += 1
            i += 2
    return out


def _exchange(bus: Bus, txpacket: list[int], wait_ms: float) -> bytes:
    """Send one instruction through the SDK and collect every byte that arrives within `wait_ms`."""
    port = bus.port
    try:
        result = bus.packet.txPacket(port, txpacket)  # it clears the input first
        if result != sdk.COMM_SUCCESS:
            raise bus.comm_error(result, None, "PING")
        port.packet_start_time = port.getCurrentTime()
        port.packet_timeout = wait_ms
        raw = bytearray()
        while True:
            raw += bytes(port.readPort(4096))
            if port.isPacketTimeout():
                raw += bytes(port.readPort(4096))
                break
    except (OSError, serial.SerialException) as exc:
        raise PortError(bus.name, f"ping failed ({exc})", "check the adapter and cable") from None
    finally:
        port.is_using = False
    return bytes(raw)


def broadcast_ping(bus: Bus, max_id: int = 252) -> tuple[dict[int, tuple[int, int]], list[Conflict]]:
    """Protocol 2.0 PING to the broadcast ID: {id: (model number, firmware)} and the collisions seen.
    Waits for the wire time of `max_id + 1` replies plus the servos' turns (3 ms per ID, as the SDK)."""
    slots = max_id + 1
    wait = bus.reply_timeout_ms(10 + P2_PING_STATUS * slots) + BROADCAST_SLOT_MS * slots
    raw = _exchange(bus, [0, 0, 0, 0, sdk.BROADCAST_ID, 3, 0, sdk.INST_PING, 0, 0], wait)
    frames = parse_status2(raw, bus.packet)
    found: dict[int, tuple[int, int]] = {}
    conflicts: list[Conflict] = []
    for sid, params in frames.valid:
        if len(params) != 3:
            continue
        if sid in found:
            conflicts.append(Conflict(sid, bus.baudrate, 2, "two status packets for one ID", True))
            continue
        found[sid] = (params[0] | (params[1] << 8), params[2])
    if frames.corrupt:
        conflicts.append(Conflict(None, bus.baudrate, 2, f"{frames.corrupt} corrupt status packet(s)"))
    return found, conflicts


def ping_one(bus: Bus, servo_id: int) -> tuple[bool, Conflict | None]:
    """PING one ID and watch the whole window of two replies: (answered, the collision if any)."""
    if bus.protocol == 2:
        tx = [0, 0, 0, 0, servo_id, 3, 0, sdk.INST_PING, 0, 0]
        frames = parse_status2(_exchange(bus, tx, bus.reply_timeout_ms(10 + 2 * P2_PING_STATUS)), bus.packet)
    else:
        tx = [0, 0, servo_id, 2, sdk.INST_PING, 0]
        frames = parse_status1(_exchange(bus, tx, bus.reply_timeout_ms(6 + 2 * P1_PING_STATUS)))
    mine = [params for sid, params in frames.valid if sid == servo_id]
    if len(mine) > 1:
        detail = f"{len(mine)} status packets for one ID"
        return True, Conflict(servo_id, bus.baudrate, bus.protocol, detail, True)
    if frames.corrupt:
        return bool(mine), Conflict(servo_id, bus.baudrate, bus.protocol, "a corrupt status packet")
    return bool(mine), None


def count_steps(baudrates: Sequence[int], protocols: Sequence[int], ids: Sequence[int]) -> int:
    """Units of work `scan` reports through `progress` (one per 2.0 rate, one per 1.0 rate and ID)."""
    return sum(len(baudrates) * (1 if p == 2 else len(ids)) for p in protocols)


def _info(bus: Bus, sid: int) -> PingResult | None:
    try:
        return bus.ping_info(sid)
    except CommError:
        return None


def _scan_p2(bus: Bus, ids: Sequence[int], tick: Callable[[int], None]) -> _Hits:
    wanted = set(ids)
    seen, conflicts = broadcast_ping(bus, max(ids))
    tick(1)
    found = []
    for sid in sorted(seen):
        if sid not in wanted:
            continue
        model, firmware = seen[sid]
        found.append(PingResult(sid, model, firmware, 2, bus.baudrate))
        _ok, clash = ping_one(bus, sid)
        if clash is not None and all(c.servo_id != sid for c in conflicts):
            conflicts.append(clash)
    return found, conflicts


def _scan_p1(bus: Bus, ids: Sequence[int], tick: Callable[[int], None]) -> _Hits:
    found, conflicts = [], []
    for sid in ids:
        answered, clash = ping_one(bus, sid)
        tick(1)
        if clash is not None:
            conflicts.append(clash)
        if answered:
            info = _info(bus, sid)
            if info is not None:
                found.append(info)
    return found, conflicts


def scan(
    port: str | sdk.PortHandler,
    baudrates: Sequence[int] = SCAN_BAUDRATES,
    protocols: Sequence[int] | None = None,
    ids: Iterable[int] = range(0, 253),
    margin_ms: float = 1.5,
    all_bauds: bool = False,
    progress: Callable[[int], None] | None = None,
) -> ScanReport:
    """Servos on `port` (module docstring). protocols None: 2.0, then 1.0 only if 2.0 found nothing.
    `progress(k)` is called as k units of `count_steps` are done."""
    id_list = sorted(set(ids))
    tick = progress or (lambda k: None)
    order = list(protocols) if protocols else [2, 1]
    found: list[PingResult] = []
    conflicts: list[Conflict] = []
    tried: list[tuple[int, int]] = []
    for protocol in order:
        if protocols is None and protocol == 1 and found:
            break
        with Bus.open(port, baudrates[0], protocol, latency_ms=None if isinstance(port, str) else 0.0,
                      margin_ms=margin_ms) as bus:  # fmt: skip
            for k, baud in enumerate(baudrates):
                if k:
                    bus.set_baudrate(baud)
                tried.append((protocol, baud))
                step = _scan_p2 if protocol == 2 else _scan_p1
                hits, clashes = step(bus, id_list, tick)
                found += hits
                conflicts += clashes
                if hits and not all_bauds:
                    left = len(baudrates) - k - 1
                    tick(left * (1 if protocol == 2 else len(id_list)))
                    break
    return ScanReport(tuple(found), tuple(conflicts), tuple(tried))


FACTORY_BAUD = 57600  # a new MX-28's Baud Rate (e-manual, Baud Rate (8): 1, the factory setting)


def answers_at(bus: Bus, servo_id: int, baudrates: Sequence[int] = SCAN_BAUDRATES) -> int | None:
    """The first of `baudrates` at which `servo_id` answers a Protocol 2.0 PING, trying each once; the
    bus is back at its own rate afterwards. One PING per rate (about 25 ms at 9600 bps, 2 ms at 1 Mbps),
    never a broadcast ping (which waits for 253 servos' turns)."""
    own = bus.baudrate
    try:
        for baud in baudrates:
            if baud == own:
                continue
            bus.set_baudrate(baud)
            with contextlib.suppress(CommError):
                if bus.ping(servo_id) is not None:
                    return baud
        return None
    finally:
        with contextlib.suppress(CommError):
            bus.set_baudrate(own)


def require_here(bus: Bus, servo_id: int) -> int:
    """`bus.require`, whose "not found" says where the servo does answer (`not_found_here`)."""
    try:
        return bus.require(servo_id)
    except ServoNotFound:
        raise not_found_here(bus, servo_id) from None


def not_found_here(bus: Bus, servo_id: int) -> BenchError:
    """The error for `servo_id` silent at the bus's rate, saying where it does answer, if anywhere: a run
    before `tbg-hil setup` meets a new servo at the factory rate (57600), the config at 3 Mbps."""
    elsewhere = answers_at(bus, servo_id) if bus.protocol == 2 else None
    if elsewhere is None and bus.protocol == 2:
        firmware = _protocol1_at(bus, servo_id, FACTORY_BAUD)
        if firmware is not None:
            return firmware
    here = rate_text(bus.baudrate)
    setup = f"`tbg-hil setup --port {bus.name} --id {servo_id} --new-baud {bus.baudrate}`"
    if elsewhere is not None:
        hint = (
            f"it answers at {rate_text(elsewhere)}"
            + (" (the factory rate)" if elsewhere == FACTORY_BAUD else "")
            + f": run {setup} once to set it to {here}"
        )
    else:
        hint = (
            f"the factory rate is {FACTORY_BAUD}: run {setup} for a new servo; otherwise check power (the "
            f"LED blinks at power-up) and cable, and `tbg-hil scan --port {bus.name}` finds ID and rate"
        )
    return ServoNotFound(bus.name, servo_id, bus.baudrate, bus.protocol, hint=hint)


def id_conflict(bus: Bus, servo_id: int, tries: int = 3) -> Conflict | None:
    """Whether two servos answer `servo_id` (two factory-new servos are both ID 1), from up to `tries`
    PINGs: two status packets in one reply window (servos that take turns) on any of them, or a corrupt
    packet (a collision) on every one of them; a corrupt packet once may be line noise. None when one servo
    (or none) answers cleanly."""
    corrupt: list[Conflict] = []
    for _ in range(tries):
        _answered, clash = ping_one(bus, servo_id)
        if clash is None:
            continue
        if clash.two_replies:
            return clash
        corrupt.append(clash)
    return corrupt[-1] if len(corrupt) == tries else None


def _protocol1_at(bus: Bus, servo_id: int, baud: int) -> BenchError | None:
    """The error a Protocol 1.0 answer at `baud` calls for (the 1.0 firmware, or a 2.0 servo set to
    Protocol 1.0), None when nothing answers it; the bus is back at its own rate afterwards."""
    own = bus.baudrate
    try:
        bus.set_baudrate(baud)
        bus.probe_protocol1(servo_id)
    except BenchError as exc:  # FirmwareUnsupported, ProtocolTypeOne, UnsupportedServo: each names its fix
        return exc
    finally:
        with contextlib.suppress(CommError):
            bus.set_baudrate(own)
    return None


def scan_duration_s(
    baudrates: Sequence[int], protocols: Sequence[int], n_ids: int, latency_ms: float, margin_ms: float
) -> float:
    """The longest `scan` can take, when nothing answers [s]: per rate, one Protocol 2.0 broadcast ping
    (the wire time of 253 replies, 3 ms per ID for the servos' turns, and 2 latencies + margin), and, for
    Protocol 1.0, one PING window of two 6 B replies per ID (the same latencies and margin each time, which
    is why an adapter at the FTDI default latency of 16 ms makes the 1.0 sweep slow)."""
    total = 0.0
    for baud in baudrates:
        wire = 10.0 / baud  # s per byte
        slack = (2.0 * latency_ms + margin_ms) * 1e-3
        if 2 in protocols:
            total += (10 + P2_PING_STATUS * 253) * wire + slack + BROADCAST_SLOT_MS * 1e-3 * 253
        if 1 in protocols:
            total += n_ids * ((6 + 2 * P1_PING_STATUS) * wire + slack)
    return total
