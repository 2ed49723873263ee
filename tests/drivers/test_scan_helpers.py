"""drivers/scan.py beyond the scan itself: where a silent servo does answer (answers_at, not_found_here),
two servos on one ID (id_conflict, ping_one), the scan's worst-case duration and its progress units.

Each against the lock-step emulator (real dynamixel-sdk bytes) or a formula written here: the wire time of a
byte is 10 bits / baud (8N1), a Protocol 2.0 PING status is 14 bytes and a 1.0 one 6 bytes (e-manual,
Protocol 2.0 / 1.0, Ping), and the SDK's broadcastPing allows 3 ms per ID for the servos' turns."""

from __future__ import annotations

import pytest

from drivers.dynamixel import Bus
from drivers.errors import FirmwareUnsupported, ServoNotFound
from drivers.scan import (
    FACTORY_BAUD,
    Conflict,
    answers_at,
    broadcast_ping,
    count_steps,
    id_conflict,
    not_found_here,
    parse_status1,
    ping_one,
    require_here,
    scan,
    scan_duration_s,
)
from hil.clock import RealClock, VirtualClock
from sim_backend import EmulatedPortHandler, EmulatorConfig, build_bus
from sim_backend.physics import PhysicsParams, ServoPhysics
from sim_backend.servo import EmulatedServo
from sim_backend.transport import EmulatedBus


def _bus_of(servos: list[tuple[int, int]], protocol: int = 2, duplicates: bool = False) -> EmulatedBus:
    clock = VirtualClock()
    emu = [
        EmulatedServo(i, ServoPhysics(PhysicsParams()), clock, protocol=protocol, baud=b) for i, b in servos
    ]
    return EmulatedBus(emu, clock, allow_duplicate_ids=duplicates)


def _open(emu: EmulatedBus, baud: int, protocol: int = 2) -> Bus:
    return Bus.open(EmulatedPortHandler(emu), baud, protocol)


# ---------------------------------------------------------------- where a silent servo answers


def test_answers_at_finds_the_servos_rate_and_puts_the_bus_back() -> None:
    emu = _bus_of([(1, 1_000_000)])
    bus = _open(emu, 3_000_000)
    assert answers_at(bus, 1) == 1_000_000
    assert bus.baudrate == 3_000_000 and bus.ping(1) is None  # back at its own rate, where 1 is silent
    assert answers_at(bus, 1, (115200, 57600)) is None  # not among the rates given
    assert bus.baudrate == 3_000_000


def test_answers_at_skips_the_bus_rate_and_an_absent_servo_is_none() -> None:
    emu = _bus_of([(1, 57600)])
    bus = _open(emu, 57600)
    emu.counters.reset()
    assert answers_at(bus, 1, (57600,)) is None  # its own rate is not "elsewhere"
    assert emu.counters.received.get("PING", 0) == 0
    assert answers_at(bus, 2, (1_000_000, 115200)) is None
    assert bus.baudrate == 57600


def test_not_found_here_names_the_factory_rate_and_the_setup_command() -> None:
    bus = _open(_bus_of([(4, FACTORY_BAUD)]), 3_000_000)
    err = not_found_here(bus, 4)
    assert isinstance(err, ServoNotFound)
    setup = f"`tbg-hil setup --port {bus.name} --id 4 --new-baud 3000000`"
    assert str(err) == (
        f"servo ID 4 not found on {bus.name} at 3 Mbps, protocol 2; it answers at 57600 bps (the factory "
        f"rate): run {setup} once to set it to 3 Mbps"
    )


def test_not_found_here_at_another_set_rate_is_not_called_the_factory_rate() -> None:
    bus = _open(_bus_of([(4, 1_000_000)]), 57600)
    msg = str(require_raises(bus, 4))
    assert "it answers at 1 Mbps: run `tbg-hil setup" in msg and "factory" not in msg
    assert msg.endswith("once to set it to 57600 bps")


def require_raises(bus: Bus, sid: int) -> ServoNotFound:
    with pytest.raises(ServoNotFound) as info:
        require_here(bus, sid)
    return info.value


def test_a_servo_answering_nowhere_is_told_the_factory_rate_power_and_scan() -> None:
    bus = _open(_bus_of([(1, 57600)]), 1_000_000)
    msg = str(not_found_here(bus, 7))
    assert msg.startswith(
        f"servo ID 7 not found on {bus.name} at 1 Mbps, protocol 2; the factory rate is 57600"
    )
    assert f"run `tbg-hil setup --port {bus.name} --id 7 --new-baud 1000000` for a new servo" in msg
    assert f"`tbg-hil scan --port {bus.name}` finds ID and rate" in msg


def test_a_protocol_1_firmware_at_the_factory_rate_is_named() -> None:
    emu = build_bus(EmulatorConfig(ids=(2,), baud=57600, protocol=1), VirtualClock(), wire_timing=False)
    bus = _open(emu, 3_000_000)
    assert isinstance(not_found_here(bus, 2), FirmwareUnsupported)
    assert bus.baudrate == 3_000_000


def test_on_a_protocol_1_bus_no_other_rate_is_tried() -> None:
    emu = build_bus(EmulatorConfig(ids=(2,), baud=1_000_000, protocol=1), VirtualClock(), wire_timing=False)
    bus = _open(emu, 57600, protocol=1)
    emu.counters.reset()
    err = not_found_here(bus, 2)
    assert isinstance(err, ServoNotFound) and "the factory rate is 57600" in str(err)
    assert sum(emu.counters.received.values()) == 0


# ---------------------------------------------------------------- two servos, one ID


def test_two_servos_on_one_id_are_a_conflict_of_two_replies() -> None:
    bus = _open(_bus_of([(1, 57600), (1, 57600), (2, 57600)], duplicates=True), 57600)
    clash = id_conflict(bus, 1)
    assert clash is not None and clash.two_replies and clash.servo_id == 1
    assert clash.baudrate == 57600 and clash.protocol == 2
    assert clash.detail == "2 status packets for one ID"
    assert id_conflict(bus, 2) is None
    assert ping_one(bus, 2) == (True, None)
    assert ping_one(bus, 9) == (False, None)


def test_a_corrupt_reply_once_is_noise_every_time_a_collision() -> None:
    emu = build_bus(EmulatorConfig(ids=(1,), baud=57600), VirtualClock(), wire_timing=False)
    bus = _open(emu, 57600)
    emu.faults.corrupt_next(1)
    assert id_conflict(bus, 1) is None  # one corrupt packet in three pings: line noise
    emu.faults.corrupt_next(3)
    clash = id_conflict(bus, 1)
    assert clash is not None and not clash.two_replies and clash.detail == "a corrupt status packet"
    emu.faults.corrupt_next(2)
    assert id_conflict(bus, 1, tries=3) is None


def test_ping_one_on_protocol_1_reads_the_1_0_status() -> None:
    emu = build_bus(EmulatorConfig(ids=(3,), baud=57600, protocol=1), VirtualClock(), wire_timing=False)
    bus = _open(emu, 57600, protocol=1)
    assert ping_one(bus, 3) == (True, None)
    assert ping_one(bus, 4) == (False, None)
    emu.faults.corrupt_next(1)
    answered, clash = ping_one(bus, 3)
    assert not answered and clash is not None and clash.protocol == 1


def test_the_broadcast_ping_reads_each_servos_model_and_firmware() -> None:
    emu = build_bus(
        EmulatorConfig(ids=(2, 6), baud=57600, models=("XM430-W350", "MX-64(2.0)")),
        VirtualClock(),
        wire_timing=False,
    )
    bus = _open(emu, 57600)
    found, conflicts = broadcast_ping(bus, 10)
    fw = emu.servo(2).register("Firmware Version")
    assert found == {2: (1020, fw), 6: (311, emu.servo(6).register("Firmware Version"))}
    assert conflicts == []


# ---------------------------------------------------------------- duration and progress


def _worst_case(bauds: list[int], p2: bool, p1: bool, n_ids: int, lat_ms: float, margin_ms: float) -> float:
    total = 0.0
    for b in bauds:
        byte = 10 / b
        slack = (2 * lat_ms + margin_ms) / 1000
        if p2:
            total += (10 + 14 * 253) * byte + slack + 253 * 0.003
        if p1:
            total += n_ids * ((6 + 12) * byte + slack)
    return total


@pytest.mark.parametrize(
    ("bauds", "protocols", "n_ids", "lat", "margin"),
    [
        ([57600], [2], 253, 1.0, 1.5),
        ([9600, 1_000_000], [1], 253, 16.0, 1.5),
        ([57600, 3_000_000, 115200], [1, 2], 20, 2.0, 10.0),
    ],
)
def test_the_worst_case_scan_duration(
    bauds: list[int], protocols: list[int], n_ids: int, lat: float, margin: float
) -> None:
    got = scan_duration_s(bauds, protocols, n_ids, lat, margin)
    assert got == pytest.approx(
        _worst_case(bauds, 2 in protocols, 1 in protocols, n_ids, lat, margin), rel=1e-12
    )


def test_a_1_0_sweep_at_the_ftdi_default_latency_takes_minutes() -> None:
    # 253 IDs x 8 rates x (2 x 16 ms + 1.5 ms): ~68 s of latency alone
    assert scan_duration_s([57600] * 8, [1], 253, 16.0, 1.5) > 8 * 253 * 0.0335


def test_progress_units_are_one_per_2_0_rate_and_one_per_1_0_rate_and_id() -> None:
    assert count_steps([57600, 1_000_000], [2], range(253)) == 2
    assert count_steps([57600, 1_000_000], [1], range(10)) == 20
    assert count_steps([57600, 1_000_000, 3_000_000], [2, 1], range(5)) == 3 + 15


# ---------------------------------------------------------------- Protocol 1.0 status packets


def p1_status(sid: int, params: bytes = b"", error: int = 0) -> bytes:
    """FF FF ID LEN ERR PARAM.. CHK with LEN = len(params) + 2 and CHK = ~(ID + LEN + ERR + PARAMS) & 0xFF
    (Protocol 1.0 e-manual, Status Packet)."""
    body = bytes([sid, len(params) + 2, error]) + params
    return b"\xff\xff" + body + bytes([~sum(body) & 0xFF])


def test_parse_status1_reads_packets_with_parameters_back_to_back_after_noise() -> None:
    a, b = p1_status(3, b"\x1d\x00"), p1_status(250, b"")
    frames = parse_status1(b"\x00\x17" + a + b)
    assert frames.valid == [(3, b"\x1d\x00"), (250, b"")] and frames.corrupt == 0
    assert parse_status1(a).valid == [(3, b"\x1d\x00")]  # a packet that ends the buffer exactly


def test_parse_status1_counts_each_damaged_packet_and_still_finds_the_next() -> None:
    good = p1_status(5, b"\x01\x02\x03")
    bad_sum = bytearray(p1_status(4, b"\x10"))
    bad_sum[-1] ^= 0x01
    frames = parse_status1(bytes(bad_sum) + good)
    assert frames.valid == [(5, b"\x01\x02\x03")] and frames.corrupt == 1
    short_len = b"\xff\xff\x04\x01\x00"  # LEN 1 < 2 (no room for ERR and CHK)
    frames = parse_status1(short_len + good)
    assert frames.valid == [(5, b"\x01\x02\x03")] and frames.corrupt == 1
    cut = p1_status(6, b"\x01\x02")[:-2]  # LEN says more than arrived
    assert parse_status1(good + cut).valid == [(5, b"\x01\x02\x03")]
    assert parse_status1(good + cut).corrupt == 1
    assert parse_status1(good + b"\xff\xff\x07").corrupt == 1  # a header cut short at the end
    assert parse_status1(b"\xff\xff\x07").valid == []


def test_parse_status1_takes_a_third_ff_as_the_start_of_the_header() -> None:
    """FF FF FF ID ...: an ID of 0xFF is no servo's (1.0 broadcast is 0xFE); the header is the last two."""
    pkt = p1_status(8, b"\x2a")
    assert parse_status1(b"\xff" + pkt).valid == [(8, b"\x2a")]
    assert parse_status1(b"\xff\xff" + pkt).valid == [(8, b"\x2a")]
    assert parse_status1(b"\xff").valid == [] and parse_status1(b"").corrupt == 0


def test_the_broadcast_pings_conflict_names_the_broadcast() -> None:
    msg = Conflict(None, 57600, 2, "2 corrupt status packet(s)").message()
    assert msg == (
        "warning: the broadcast ping at 57600 bps, protocol 2: 2 corrupt status packet(s): two servos may "
        "share an ID; connect them one at a time and give each its own (`tbg-hil setup --new-id`)"
    )


def test_a_protocol_1_sweep_reports_a_shared_id_and_ticks_once_per_id() -> None:
    clock = VirtualClock()
    servos = [
        EmulatedServo(i, ServoPhysics(PhysicsParams()), clock, protocol=1, baud=57600) for i in (2, 2, 4)
    ]
    emu = EmulatedBus(servos, clock, allow_duplicate_ids=True)
    steps: list[int] = []
    report = scan(
        EmulatedPortHandler(emu), baudrates=(57600,), protocols=[1], ids=range(6), progress=steps.append
    )
    assert sorted({f.servo_id for f in report.found}) == [2, 4]
    assert [c.servo_id for c in report.conflicts] == [2] and report.conflicts[0].protocol == 1
    assert steps[:6] == [1] * 6 and sum(steps) == 6  # one per ID (then the rates left: none)


def test_answers_at_goes_on_past_a_garbled_reply() -> None:
    emu = _bus_of([(1, 1_000_000)])
    bus = _open(emu, 57600)
    emu.faults.corrupt_next(1)  # the first answer at 1 Mbps is garbled; the second PING there is clean
    assert answers_at(bus, 1, (1_000_000, 1_000_000)) == 1_000_000
    assert bus.baudrate == 57600


def test_not_found_on_a_protocol_1_bus_probes_nothing_at_any_rate() -> None:
    emu = build_bus(EmulatorConfig(ids=(2,), baud=1_000_000, protocol=1), VirtualClock(), wire_timing=False)
    bus = _open(emu, 115200, protocol=1)
    emu.counters.reset()
    assert isinstance(not_found_here(bus, 2), ServoNotFound)
    assert sum(emu.counters.received.values()) == 0 and emu.counters.unheard == 0


# ---------------------------------------------------------------- conflicts, filters, progress in a scan


def test_the_broadcast_reports_each_kind_of_collision_at_its_rate_and_protocol() -> None:
    bus = _open(_bus_of([(1, 115200), (1, 115200), (2, 115200)], duplicates=True), 115200)
    found, conflicts = broadcast_ping(bus, 5)
    assert sorted(found) == [1, 2]
    assert conflicts == [Conflict(1, 115200, 2, "two status packets for one ID", True)]
    emu = build_bus(EmulatorConfig(ids=(1, 2), baud=115200), VirtualClock(), wire_timing=False)
    emu.faults.corrupt_next(1)
    _found, conflicts = broadcast_ping(_open(emu, 115200), 5)
    assert conflicts == [Conflict(None, 115200, 2, "1 corrupt status packet(s)")]


def test_a_scan_keeps_the_conflicts_of_every_rate_and_lists_only_the_ids_asked_for() -> None:
    emu = _bus_of([(1, 57600), (3, 1_000_000), (5, 1_000_000)])
    emu.faults.corrupt_next(1)  # the 57600 servo's broadcast reply garbled
    report = scan(EmulatedPortHandler(emu), baudrates=(57600, 1_000_000), protocols=[2], all_bauds=True)
    assert [(c.servo_id, c.baudrate) for c in report.conflicts] == [(None, 57600)]
    assert [(f.servo_id, f.baudrate) for f in report.found] == [(3, 1_000_000), (5, 1_000_000)]
    only = scan(EmulatedPortHandler(_bus_of([(1, 57600), (5, 57600)])), baudrates=(57600,), ids=[5])
    assert [f.servo_id for f in only.found] == [5]


def test_a_protocol_1_scan_that_stops_early_counts_the_rest_as_done() -> None:
    emu = build_bus(EmulatorConfig(ids=(2,), baud=57600, protocol=1), VirtualClock(), wire_timing=False)
    steps: list[int] = []
    rates = (57600, 1_000_000, 3_000_000)
    report = scan(
        EmulatedPortHandler(emu), baudrates=rates, protocols=[1], ids=range(4), progress=steps.append
    )
    assert [f.servo_id for f in report.found] == [2]
    assert steps == [1, 1, 1, 1, 8]  # 4 IDs at 57600, then 2 rates x 4 IDs at once
    assert sum(steps) == count_steps(rates, [1], range(4))


@pytest.mark.parametrize("protocol", [2, 1])
def test_ping_one_waits_the_whole_reply_window_at_9600_bps(protocol: int) -> None:
    """With wire timing in real time (the emulator in this process): at 9600 bps a PING's reply lands
    ~25 ms after the instruction starts (10 + 14 bytes of 1.04 ms, plus the 0.5 ms Return Delay); the
    window of two replies must cover it."""
    emu = build_bus(EmulatorConfig(ids=(7,), baud=9600, protocol=protocol), RealClock(), wire_timing=True)
    bus = Bus.open(EmulatedPortHandler(emu), 9600, protocol, margin_ms=2.0)
    assert ping_one(bus, 7) == (True, None)


# -------------------------------------------------------- Protocol 2.0 parsing edges, a vanished adapter


def p2_status(sid: int, params: bytes = b"", error: int = 0) -> bytes:
    """FF FF FD 00 ID LEN_L LEN_H 0x55 ERR PARAM.. CRC_L CRC_H, LEN = len(params) + 4 (e-manual, Protocol 2.0
    Status Packet), with the SDK's CRC-16 (as in tests/drivers/test_scan.py's e-manual packets)."""
    import dynamixel_sdk as sdk

    body = (
        b"\xff\xff\xfd\x00"
        + bytes([sid, (len(params) + 4) & 0xFF, (len(params) + 4) >> 8, 0x55, error])
        + params
    )
    crc = sdk.PacketHandler(2.0).updateCRC(0, list(body), len(body))
    return body + bytes([crc & 0xFF, crc >> 8])


def test_parse_status2_edges_each_packet_counted_once() -> None:
    import dynamixel_sdk as sdk

    from drivers.scan import parse_status2

    p2 = sdk.PacketHandler(2.0)
    bare = p2_status(9)  # LEN 4: no parameters
    assert parse_status2(bare, p2).valid == [(9, b"")]  # a packet that ends the buffer exactly
    long = p2_status(4, bytes(range(256)) + b"\x01")  # LEN 261: the high length byte counts
    assert parse_status2(long + bare, p2).valid == [(4, bytes(range(256)) + b"\x01"), (9, b"")]
    short = b"\xff\xff\xfd\x00\x01\x03\x00\x55\x00\x00"  # LEN 3 < 4
    frames = parse_status2(short + bare, p2)
    assert frames.valid == [(9, b"")] and frames.corrupt == 1
    two_bad = bytearray(bare + bare)
    two_bad[9] ^= 1
    two_bad[len(bare) + 9] ^= 1
    assert parse_status2(bytes(two_bad) + bare, p2).corrupt == 2
    assert parse_status2(bytes(two_bad) + bare, p2).valid == [(9, b"")]
    head = bare[:6]  # FF FF FD 00 ID LEN_L: the header cut short at the end
    frames = parse_status2(bare + head, p2)
    assert frames.valid == [(9, b"")] and frames.corrupt == 1
    assert parse_status2(bare + bare[:7], p2).corrupt == 1  # LEN present, the rest missing
    assert parse_status2(b"\xff\xff\xfd", p2).corrupt == 0


@pytest.mark.parametrize("when", ["before", "after"])
def test_a_vanished_adapter_during_a_ping_is_a_port_error_and_frees_the_port(when: str) -> None:
    from drivers.errors import PortError
    from tests.drivers.wire import tapped

    port = tapped(VirtualClock(), ids=(1,), baud=57600)
    bus = Bus.open(port, 57600, 2)
    getattr(port, f"unplug_{when}")(1)
    with pytest.raises(PortError) as info:
        ping_one(bus, 1)
    assert str(info.value).startswith("port emu://bus0: ping failed (")
    assert str(info.value).endswith("): check the adapter and cable")
    assert bus.port.is_using is False


def test_a_busy_port_is_refused_and_left_free() -> None:
    from drivers.errors import PortError
    from tests.drivers.wire import tapped

    port = tapped(VirtualClock(), ids=(1,), baud=57600)
    bus = Bus.open(port, 57600, 2)
    bus.port.is_using = True
    with pytest.raises(PortError, match=r"^port emu://bus0: the SDK reports the port busy"):
        ping_one(bus, 1)
    assert bus.port.is_using is False
    assert port.written == []  # nothing went out
