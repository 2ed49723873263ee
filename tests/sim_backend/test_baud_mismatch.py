"""Issue 25 item 5: a reply sent at one baud rate and read by a port that has moved to another is garbage,
as on a real wire (`scan` once reported 1000000 bps for a 57600 servo: its late reply to the 57600 ping
was read after the switch to 1 Mbps, and the emulator delivered it intact).

PING packet and status from the Protocol 2.0 e-manual ("Ping" example: ID 1 -> model 30 on an MX-28)."""

from __future__ import annotations

import sys
import time

import pytest
import serial
from dynamixel_sdk import PacketHandler

from drivers.scan import parse_status2
from hil.clock import VirtualClock
from sim_backend.transport import EmulatedPortHandler, EmulatorConfig, build_bus
from tests.drivers.pty_thread import real_time_bus, served

PING_1 = bytes.fromhex("FF FF FD 00 01 03 00 01 19 4E")
STATUS_LEN = 14  # header 4, ID, length 2, 0x55, error, model 2, firmware, CRC 2


def _late_reply(read_baud: int) -> bytes:
    """PING at 57600 to a 57600 servo whose reply is 5 ms late; the host's port is at `read_baud` when the
    reply arrives."""
    clock = VirtualClock()
    emu = build_bus(EmulatorConfig(ids=(1,), baud=57600), clock, wire_timing=False)
    port = EmulatedPortHandler(emu)
    assert port.setBaudRate(57600)
    emu.faults.delay_next(1, 0.005, late="on_time")
    port.writePort(list(PING_1))
    clock.advance(0.01)
    if read_baud != 57600:
        assert port.setBaudRate(read_baud)
    return bytes(port.readPort(64))


def test_a_late_reply_read_at_another_baud_rate_is_no_valid_packet() -> None:
    same = _late_reply(57600)
    frames = parse_status2(same, PacketHandler(2.0))
    assert [(sid, p[:2]) for sid, p in frames.valid] == [(1, bytes([30, 0]))]  # model 30, as sent
    for other in (1_000_000, 115200, 9600):
        raw = _late_reply(other)
        frames = parse_status2(raw, PacketHandler(2.0))
        assert len(raw) == STATUS_LEN and raw != same  # bytes arrive, but not the packet
        assert frames.valid == [] and 0xFF not in raw


def test_within_the_uart_tolerance_the_reply_still_frames() -> None:
    """3 % of rate error still frames (the 1.0 servo at 2 Mbps / 35 = 57143 talks to 57600): not garbled."""
    raw = _late_reply(57143)
    assert parse_status2(raw, PacketHandler(2.0)).valid[0][0] == 1


@pytest.mark.realtime  # wall clock: the reply must still be in flight when the client switches
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs Linux ptys")
def test_over_a_pty_a_reply_in_flight_across_a_baud_change_is_garbled() -> None:
    bus = real_time_bus([1], 57600)
    bus.faults.delay_next(1, 0.3, late="on_time")
    with served(bus) as path, serial.Serial(path, 57600, timeout=0) as s:
        time.sleep(0.05)  # the server's start-up
        s.write(PING_1)
        s.flush()
        time.sleep(0.1)  # the server has read the PING at 57600 (it reads the rate per chunk)
        s.baudrate = 1_000_000  # the reply is due 300 ms after the PING
        deadline = time.monotonic() + 3.0
        raw = b""
        while len(raw) < STATUS_LEN and time.monotonic() < deadline:
            raw += s.read(64)
            time.sleep(0.01)
    assert len(raw) == STATUS_LEN
    assert parse_status2(raw, PacketHandler(2.0)).valid == []


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="termios of this platform")
def test_tty_baud_takes_a_bsd_speed_as_the_rate_itself(monkeypatch: pytest.MonkeyPatch) -> None:
    """Item 10: macOS and the BSDs store the rate itself in termios (B57600 == 57600), no TCGETS2."""
    import termios

    from sim_backend import pty_server

    def no_tcgets2(*_a: object) -> bytes:
        raise OSError("ENOTTY")

    monkeypatch.setattr(pty_server.fcntl, "ioctl", no_tcgets2)
    for speed, want in ((termios.B57600, 57600), (230400, 230400), (1_000_000, 1_000_000), (0, 0)):
        # a Linux B* code, BSD rates stored as themselves, and B0 (hang up: no rate)
        monkeypatch.setattr(pty_server.termios, "tcgetattr", lambda fd, s=speed: [0, 0, 0, 0, s, s, []])
        assert pty_server.tty_baud(0) == want
