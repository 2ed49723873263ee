"""The pty server when the emulator falls behind real time (`tbg-hil emulate` on a LaggingClock), in
injected time: `PtyServer.on_bytes` is what the reader thread does with each chunk it reads.

The race, replayed by hand: the reader stamps a chunk's arrival, then the serving loop's idle tick takes the
lock first and its catch-up of a 10 s backlog is cut short (the lag grows by ~10 s), then the chunk reaches
the bus with its stamp from before. The reply must be due within its wire time of the emulator's now (a
torque-off packet is answered promptly) and the backlog counted as lag once. Taken at its stale stamp, the
packet was caught up to again and its reply came due ~10 s later.

A server that keeps up is the server before this: the same replies at the same times as the bus fed
directly at the reader's stamps (what the reader did before `on_bytes`).
"""

from __future__ import annotations

import struct
import sys

import pytest

from hil.clock import VirtualClock
from sim_backend.catchup import LaggingClock
from sim_backend.protocol import encode2, split_status2
from sim_backend.transport import EmulatorConfig, build_bus
from tests.sim_backend.test_catchup import CostlyClock

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs Linux ptys")
pty_server = pytest.importorskip("sim_backend.pty_server")  # termios, fcntl: POSIX only
CHUNK = pty_server.CATCH_UP_CHUNK_S
PTY_CATCH_UP = (pty_server.CATCH_UP_BUDGET_S, CHUNK, pty_server.CATCH_UP_PACKET_BUDGET_S)

BAUD = 3_000_000
READ, WRITE = 0x02, 0x03
TORQUE_ENABLE, OPERATING_MODE, GOAL_PWM, PRESENT_POSITION = 64, 11, 100, 132
# the wire time of a 4-byte READ, computed here from the protocol: 14 bytes out, the default Return Delay
# Time (500 us), 15 bytes back, each byte 10 bits at BAUD, and the adapter's 1 ms latency
READ_WIRE_S = (14 + 15) * 10 / BAUD + 500e-6 + 1e-3


def _write(reg: int, value: int, size: int) -> bytes:
    return encode2(1, WRITE, struct.pack("<H", reg) + value.to_bytes(size, "little", signed=True))


READ_POS = encode2(1, READ, struct.pack("<HH", PRESENT_POSITION, 4))
SETUP = (_write(OPERATING_MODE, 16, 1), _write(TORQUE_ENABLE, 1, 1), _write(GOAL_PWM, 300, 2))


def _server(clock):
    bus = build_bus(EmulatorConfig(ids=(1,), baud=BAUD, theta0=0.3), clock)  # wire timing on
    return bus, pty_server.PtyServer(bus)


def _exchange(bus, server, data: bytes, t_rx: float) -> tuple[float, bytes]:
    """`data` through the reader's path, stamped `t_rx`; (when the reply is due, the reply)."""
    nxt = server.on_bytes(data, BAUD, t_rx)
    assert nxt is not None
    return nxt, bus.take(-1, nxt, BAUD)


def test_a_chunk_stamped_before_a_cut_short_tick_is_answered_at_once_and_lagged_once() -> None:
    host = CostlyClock(1e-4)
    clock = LaggingClock(host, *PTY_CATCH_UP)
    bus, server = _server(clock)
    try:
        for pkt in SETUP:
            _exchange(bus, server, pkt, clock.now())
        assert clock.cut_short == 0
        host.advance(10.0)  # a 10 s backlog: the plant cost more than real time for a while
        t_rx = clock.now()  # the reader's stamp
        bus.tick(clock.now())  # the serving loop's idle tick takes the lock first: cut short
        assert clock.cut_short == 1 and clock.lag > 9.0
        lag = clock.lag
        nxt, reply = _exchange(bus, server, READ_POS, t_rx)
        due_in = nxt - clock.now()
        assert due_in <= READ_WIRE_S + 0.005, due_in  # its wire time (+ a few costly clock readings)
        assert clock.cut_short == 1 and clock.lag == lag  # the backlog is lag once, not twice
        [(sid, err, params)] = split_status2(reply)
        assert (sid, err, len(params)) == (1, 0, 4)
        # the physics stands where the catch-up stopped, far short of the host's 10 s
        assert bus.servo(1).physics.state.t < 1.0
    finally:
        server.close()


def test_a_packet_behind_has_its_own_short_budget_and_the_idle_ticks_a_longer_one() -> None:
    host = CostlyClock(1e-4)
    clock = LaggingClock(host, *PTY_CATCH_UP)
    bus, server = _server(clock)
    physics = bus.servo(1).physics
    try:
        for pkt in SETUP:
            _exchange(bus, server, pkt, clock.now())
        assert clock.cut_short == 0
        host.advance(0.5)  # the emulator process was descheduled, or its plant is slow
        t0 = physics.state.t
        nxt, _ = _exchange(bus, server, READ_POS, clock.now())
        # one clock reading per chunk: the budget is spent after budget / cost chunks, then one more
        chunks = pty_server.CATCH_UP_PACKET_BUDGET_S / host.cost + 1
        assert physics.state.t - t0 == pytest.approx(chunks * CHUNK, abs=1.5 * CHUNK)  # not 0.5 s
        assert nxt - clock.now() <= READ_WIRE_S + 0.001  # answered from there, at its wire time
        assert clock.cut_short == 1 and clock.lag > 0.49
        t1 = physics.state.t
        host.advance(0.5)
        bus.tick(clock.now())  # an idle tick (no reply timeout runs) has the longer budget
        chunks = pty_server.CATCH_UP_BUDGET_S / host.cost + 1
        assert physics.state.t - t1 == pytest.approx(chunks * CHUNK, abs=1.5 * CHUNK)
    finally:
        server.close()


def test_a_server_that_keeps_up_is_the_server_before() -> None:
    plain, lagging = VirtualClock(), VirtualClock()
    clock = LaggingClock(lagging, *PTY_CATCH_UP)
    bus_a = build_bus(EmulatorConfig(ids=(1,), baud=BAUD, theta0=0.3), plain)
    bus_b, server = _server(clock)
    try:
        gaps = [1e-3] * 200 + [0.05, 1e-3, 0.2, 3e-3]
        for k, pkt in enumerate((*SETUP, *[READ_POS] * len(gaps))):
            if k >= len(SETUP):
                plain.advance(gaps[k - len(SETUP)])
                lagging.advance(gaps[k - len(SETUP)])
            t_rx = plain.now()
            # the chunk waits for the lock while an idle tick runs and real time goes on
            bus_a.tick(plain.now())
            bus_b.tick(clock.now())
            plain.advance(2e-4)
            lagging.advance(2e-4)
            bus_a.receive(pkt, BAUD, t_rx)  # what the reader did before on_bytes
            nxt_a = bus_a.next_ready_time()
            assert nxt_a is not None
            a = (nxt_a, bus_a.take(-1, nxt_a, BAUD))
            assert _exchange(bus_b, server, pkt, t_rx) == a
        assert abs(bus_a.servo(1).physics.state.theta - 0.3) > 0.1  # it moved
        assert clock.lag == 0.0 and clock.cut_short == 0
    finally:
        server.close()
