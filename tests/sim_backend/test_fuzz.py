"""Fuzzing the device side: random and mutated frames straight into the bus (parser + servo firmware).

Properties: no exception escapes, nothing hangs (pytest-timeout), and after any junk the next valid frame
is answered. The "next valid frame" is a PING to the servo's current ID, protocol and baud rate, because a
random frame with a good CRC may legitimately rewrite them (WRITE to ID, FACTORY_RESET, ...).
"""

from __future__ import annotations

import random

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hil.clock import VirtualClock
from sim_backend.physics import PhysicsParams
from sim_backend.protocol import encode1, encode2, split_status2
from sim_backend.transport import EmulatedBus, EmulatorConfig, build_bus

INSTRUCTIONS = (
    0x01,
    0x02,
    0x03,
    0x04,
    0x05,
    0x06,
    0x08,
    0x10,
    0x82,
    0x83,
    0x92,
    0x93,
    0x8A,
    0x55,
    0x00,
    0xFF,
)


def _valid(r: random.Random, protocol: int) -> bytes:
    pid = r.choice((1, 2, 0xFE, r.randrange(256)))
    inst = r.choice(INSTRUCTIONS)
    params = bytes(r.randrange(256) for _ in range(r.choice((0, 1, 2, 4, 5, 6, 9, r.randrange(40)))))
    return encode2(pid, inst, params) if protocol == 2 else encode1(pid, inst, params[:200])


def _mutate(r: random.Random, frame: bytes) -> bytes:
    b = bytearray(frame)
    kind = r.randrange(5)
    if kind == 0 and b:  # flip bits
        for _ in range(r.randrange(1, 4)):
            b[r.randrange(len(b))] ^= 1 << r.randrange(8)
    elif kind == 1:  # truncate
        del b[r.randrange(len(b) + 1) :]
    elif kind == 2:  # insert garbage
        i = r.randrange(len(b) + 1)
        b[i:i] = bytes(r.randrange(256) for _ in range(r.randrange(1, 8)))
    elif kind == 3:  # huge length field
        if len(b) > 6:
            b[5], b[6] = r.randrange(256), r.randrange(256)
    else:  # header soup
        b = bytearray(b"\xff\xff\xfd\x00" * r.randrange(1, 3)) + b
    return bytes(b)


def _answers_ping(bus: EmulatedBus) -> bool:
    servo = bus.servos[0]
    bus.discard_readable()
    proto = servo.listens_protocol
    bus.receive((encode2 if proto == 2 else encode1)(servo.id, 0x01), servo.baud)
    data = bus.take(-1)
    if proto == 2:
        return any(pid == servo.id for pid, _, _ in split_status2(data))
    return len(data) >= 6 and data[2] == servo.id


def _bus(protocol: int) -> tuple[VirtualClock, EmulatedBus]:
    clock = VirtualClock()
    cfg = EmulatorConfig(ids=(1, 2), protocol=protocol, plant=PhysicsParams())
    return clock, build_bus(cfg, clock, wire_timing=False)


@pytest.mark.parametrize("protocol", [2, 1])
def test_100k_random_and_mutated_frames_per_protocol(protocol: int) -> None:
    r = random.Random(20240 + protocol)
    clock, bus = _bus(protocol)
    failures = 0
    for i in range(100_000):
        kind = r.randrange(3)
        if kind == 0:
            data = bytes(r.randrange(256) for _ in range(r.randrange(1, 30)))
        elif kind == 1:
            data = _mutate(r, _valid(r, protocol))
        else:
            data = _valid(r, protocol)
        s = bus.servos[0]
        bus.receive(data, s.baud)
        clock.advance(1e-5)
        if i % 100 == 99 and not _answers_ping(bus):
            failures += 1
    assert failures == 0
    assert bus.counters.bad_frames > 1000 and bus.counters.garbage > 10_000  # the junk really was junk


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.binary(max_size=40), max_size=6), st.sampled_from([1, 2]))
def test_any_byte_chunks_then_a_valid_ping_is_answered(chunks: list[bytes], protocol: int) -> None:
    _, bus = _bus(protocol)
    for c in chunks:
        bus.receive(c, bus.servos[0].baud)
    assert _answers_ping(bus)
