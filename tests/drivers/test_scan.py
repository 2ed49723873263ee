"""`scan`: Protocol 2.0 broadcast ping per baud rate (common rates first), collisions reported, a 1.0 sweep
only when needed. Status-packet bytes are the e-manual's (Protocol 2.0, Ping, Example 2)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator

import dynamixel_sdk as sdk
import pytest

from drivers.dynamixel import Bus
from drivers.scan import SCAN_BAUDRATES, parse_status1, parse_status2, scan
from hil.cli import main
from hil.clock import VirtualClock
from sim_backend import EmulatedPortHandler, EmulatorConfig, build_bus
from sim_backend.physics import PhysicsParams, ServoPhysics
from sim_backend.servo import EmulatedServo
from sim_backend.transport import EmulatedBus
from tests.drivers.pty_thread import real_time_bus, served

# e-manual, Protocol 2.0, Ping Example 2: XM430 (model 1030 = 0x0406, firmware 38) with IDs 1 and 2.
EMANUAL_ID1 = bytes.fromhex("FF FF FD 00 01 07 00 55 00 06 04 26 65 5D")
EMANUAL_ID2 = bytes.fromhex("FF FF FD 00 02 07 00 55 00 06 04 26 6F 6D")
P2 = sdk.PacketHandler(2.0)
linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs Linux ptys")


def test_parse_status2_reads_the_emanual_packets() -> None:
    frames = parse_status2(b"\x00" + EMANUAL_ID1 + EMANUAL_ID2, P2)
    assert frames.valid == [(1, bytes([0x06, 0x04, 0x26])), (2, bytes([0x06, 0x04, 0x26]))]
    assert frames.corrupt == 0


def test_parse_status2_counts_a_garbled_packet() -> None:
    bad = bytearray(EMANUAL_ID2)
    bad[10] ^= 0x40  # one bit of the model number: the CRC no longer matches
    frames = parse_status2(EMANUAL_ID1 + bytes(bad), P2)
    assert [sid for sid, _ in frames.valid] == [1]
    assert frames.corrupt == 1
    assert parse_status2(EMANUAL_ID1[:9], P2).corrupt == 1  # cut short, as when two senders collide


def test_parse_status1_checksum() -> None:
    # Protocol 1.0 e-manual status packet for a PING of ID 1: FF FF 01 02 00 FC (~(1+2+0) & 0xFF = 0xFC)
    assert parse_status1(bytes.fromhex("FFFF010200FC")).valid == [(1, b"")]
    assert parse_status1(bytes.fromhex("FFFF010200FD")).corrupt == 1


def test_common_rates_come_first() -> None:
    assert SCAN_BAUDRATES[:3] == (57600, 1_000_000, 3_000_000)  # factory default, then the usual setups
    assert sorted(SCAN_BAUDRATES) == [
        9600,
        57600,
        115200,
        1_000_000,
        2_000_000,
        3_000_000,
        4_000_000,
        4_500_000,
    ]


def _lock_step(ids: tuple[int, ...], baud: int, protocol: int = 2) -> EmulatedPortHandler:
    emu = build_bus(EmulatorConfig(ids=ids, baud=baud, protocol=protocol), VirtualClock(), wire_timing=False)
    return EmulatedPortHandler(emu)


def test_broadcast_finds_both_servos_and_stops_at_their_rate() -> None:
    port = _lock_step((3, 7), 1_000_000)
    steps: list[int] = []
    report = scan(port, progress=steps.append)
    assert [(f.servo_id, f.model_number, f.protocol, f.baudrate) for f in report.found] == [
        (3, 30, 2, 1_000_000),
        (7, 30, 2, 1_000_000),
    ]
    assert all(f.firmware is not None for f in report.found)
    assert report.bauds_tried == ((2, 57600), (2, 1_000_000))  # 2.0 found them: no 1.0 sweep
    assert report.conflicts == ()
    # One broadcast PING per rate (at 57600 nobody hears it), plus one per servo found (collision check)
    assert port.bus.counters.unheard == 1
    assert port.bus.counters.received["PING"] == 1 + 2
    assert sum(steps) >= 2


def test_protocol_1_sweep_runs_only_when_2_finds_nothing() -> None:
    port = _lock_step((4,), 1_000_000, protocol=1)
    report = scan(port, baudrates=(57600, 1_000_000), ids=range(0, 6))
    assert [(f.servo_id, f.model_number, f.protocol) for f in report.found] == [(4, 29, 1)]
    assert report.bauds_tried == ((2, 57600), (2, 1_000_000), (1, 57600), (1, 1_000_000))


def _conflict_bus(baud: int) -> EmulatedBus:
    clock = VirtualClock()
    servos = [EmulatedServo(i, ServoPhysics(PhysicsParams()), clock, baud=baud) for i in (1, 1, 2)]
    return EmulatedBus(servos, clock, allow_duplicate_ids=True)


def test_two_servos_with_one_id_are_reported_not_dropped() -> None:
    port = EmulatedPortHandler(_conflict_bus(57600))
    report = scan(port, baudrates=(57600,))
    assert sorted(f.servo_id for f in report.found) == [1, 2]
    assert {c.servo_id for c in report.conflicts} == {1}
    assert all("share an ID" in c.message() for c in report.conflicts)


def test_a_corrupt_broadcast_reply_is_a_warning() -> None:
    emu = build_bus(EmulatorConfig(ids=(1, 2), baud=57600), VirtualClock(), wire_timing=False)
    emu.faults.corrupt_next(1)  # the first status packet of the broadcast, as a collision garbles it
    report = scan(EmulatedPortHandler(emu), baudrates=(57600,))
    assert [c.servo_id for c in report.conflicts] == [None]
    assert "corrupt" in report.conflicts[0].detail


@linux_only
def test_cli_warns_of_an_id_conflict_on_a_pty(capsys: pytest.CaptureFixture[str]) -> None:
    with served(real_time_bus((1, 1, 2), 57600, duplicates_ok=True)) as path:
        code = main(["scan", "--port", path, "--baud", "57600", "--reply-margin-ms", "50", "--json"])
    captured = capsys.readouterr()
    assert code == 0
    assert sorted(r["servo_id"] for r in json.loads(captured.out)) == [1, 2]
    warnings = [line for line in captured.err.splitlines() if line.startswith("warning: ID 1 ")]
    assert warnings and "share an ID" in warnings[0]


@pytest.fixture
def emulate_1m() -> Iterator[str]:
    """`tbg-hil emulate` with two servos at 1 Mbps (not the 57600 factory default)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "hil", "emulate", "--ids", "1,2", "--baud", "1000000"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        assert proc.stdout is not None
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/"), path
        with Bus.open(path, 1_000_000, 2, margin_ms=200.0) as bus:  # wait out the emulator's start-up
            assert bus.ping(1) is not None
        yield path
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()


@pytest.mark.realtime  # a wall-clock bound: a loaded host decides it
@linux_only
def test_cli_scan_finds_two_servos_at_1mbps_within_5_s(
    emulate_1m: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """The issue's bound: under 5 s of wire time for a full scan (all IDs) that ends at a non-default rate.
    The old scan pinged 253 IDs per rate and protocol (~70 s on a silent bus)."""
    assert os.path.exists(emulate_1m)
    t0 = time.monotonic()
    code = main(["scan", "--port", emulate_1m, "--json"])
    elapsed = time.monotonic() - t0
    rows = json.loads(capsys.readouterr().out)
    assert code == 0
    assert [(r["servo_id"], r["model_number"], r["protocol"], r["baudrate"]) for r in rows] == [
        (1, 30, 2, 1_000_000),
        (2, 30, 2, 1_000_000),
    ]
    assert elapsed < 5.0, f"scan took {elapsed:.1f} s"
