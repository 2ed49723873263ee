"""drivers.dynamixel.Bus: opening a port, the typed errors of a failed transaction, and the servo-level
operations (ping_info, require, the Protocol 1.0 probe, calibrate, reboot), through the real SDK against
the emulator. e-manual facts: MX-28(2.0) model 30, firmware 45 (the emulator's), MX-28 1.0 model 29,
firmware 40; AX-12A model 12; REBOOT is Protocol 2.0 instruction 0x08, PING 0x01 in both protocols."""

from __future__ import annotations

import os
import time

import dynamixel_sdk as sdk
import pytest

from drivers import latency
from drivers.control_table import MX28_P1
from drivers.dynamixel import Bus, PingResult
from drivers.errors import (
    CommError,
    CommTimeout,
    CorruptReply,
    FirmwareUnsupported,
    PortError,
    ProtocolTypeOne,
    ServoNotFound,
    UnsupportedServo,
)
from drivers.models import P2_ANY
from hil.clock import RealClock, VirtualClock
from sim_backend import EmulatedPortHandler, EmulatorConfig, build_bus
from tests.drivers.wire import TapPort, tapped
from tests.sim_backend.emanual_client import instruction_packet, instruction_packet1


def _bus(protocol: int = 2, ids: tuple[int, ...] = (1,), baud: int = 1_000_000) -> tuple[TapPort, Bus]:
    port = tapped(VirtualClock(), ids=ids, protocol=protocol, baud=baud)
    return port, Bus.open(port, baud, protocol)


# ---------------------------------------------------------------- opening


def test_a_bus_on_a_port_object_takes_its_name_table_and_given_timing() -> None:
    _port, bus = _bus()
    assert bus.name == "emu://bus0" and bus.table is P2_ANY and bus.protocol == 2
    assert bus.latency_ms == 0.0 and bus.margin_ms == 1.5 and bus.latency_known
    assert bus.round_trip_ms is None
    p1 = Bus.open(tapped(VirtualClock(), protocol=1), 1_000_000, 1, latency_ms=3.0, margin_ms=0.5)
    assert p1.table is MX28_P1 and p1.latency_ms == 3.0 and p1.margin_ms == 0.5


def test_an_open_port_object_is_moved_to_the_bus_baud_rate() -> None:
    port = tapped(VirtualClock(), baud=1_000_000)
    port.setBaudRate(57600)
    bus = Bus.open(port, 1_000_000)
    assert port.getBaudRate() == 1_000_000 and bus.ping(1) == 30


@pytest.mark.parametrize(
    ("protocol", "baud", "words"),
    [
        (3, 57600, "^port emu://bus0: protocol 3 is not a DYNAMIXEL protocol: use 1 or 2$"),
        (2, 0, "^port emu://bus0: baud rate 0 is not positive: use e.g. 57600 or 1000000$"),
    ],
)
def test_a_bad_protocol_or_baud_rate_is_refused_with_the_fix(protocol: int, baud: int, words: str) -> None:
    port = tapped(VirtualClock())
    with pytest.raises(PortError, match=words):
        Bus.open(port.getPortName(), baud, protocol)
    with pytest.raises(PortError, match=words):
        Bus.open(port, baud, protocol)
    assert Bus.open(port, 1).baudrate == 1  # any positive rate: pyserial sets custom rates


def test_a_baud_rate_the_sdk_port_cannot_set_is_refused() -> None:
    """The stock PortHandler's whitelist lacks 4.5 Mbps (facts file): it returns False without opening."""
    with pytest.raises(PortError, match="port /dev/ttyUSB9: baud rate 4500000 refused: use another rate"):
        Bus.open(sdk.PortHandler("/dev/ttyUSB9"), 4_500_000)


@pytest.mark.parametrize("as_object", [False, True])
def test_a_missing_device_is_a_port_error_naming_it(tmp_path: os.PathLike[str], as_object: bool) -> None:
    path = f"{tmp_path}/ttyUSB7"
    with pytest.raises(PortError, match=f"port {path}: does not exist"):
        Bus.open(sdk.PortHandler(path) if as_object else path, 57600)


def test_a_device_path_opens_a_port_the_bus_owns_and_closes() -> None:
    master, slave = os.openpty()
    try:
        path = os.ttyname(slave)
        with Bus.open(path, 57600) as bus:
            assert bus.latency_ms == 1.0 and bus.latency_known  # a pty: the emulator's 1 ms
            assert bus.baudrate == 57600 and bus.margin_ms == 1.5 and bus.name == path
            assert bus.port.is_open and bus.port.getBaudRate() == 57600
        assert not bus.port.is_open
        bus.close()  # a second close is harmless
        with Bus.open(path, 57600, latency_ms=4.0) as bus:
            assert bus.latency_ms == 4.0
    finally:
        os.close(master)
        os.close(slave)


def test_an_adapter_of_unknown_latency_is_assumed_at_the_ftdi_default(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(latency, "is_pty", lambda port: False)  # stand in for a non-FTDI adapter
    master, slave = os.openpty()
    try:
        with Bus.open(os.ttyname(slave), 57600) as bus:
            assert bus.latency_ms == 16.0 and not bus.latency_known
        monkeypatch.setattr(latency, "read_latency_timer", lambda port: 2)  # sysfs says 2 ms
        with Bus.open(os.ttyname(slave), 57600) as bus:
            assert bus.latency_ms == 2.0 and bus.latency_known
    finally:
        os.close(master)
        os.close(slave)


def test_closing_a_bus_leaves_a_port_object_it_was_given_open() -> None:
    port, bus = _bus()
    with bus:
        pass
    assert port.is_open and bus.ping(1) == 30


def test_set_baudrate_changes_what_the_host_talks() -> None:
    port, bus = _bus(baud=1_000_000)
    bus.set_baudrate(57600)
    assert bus.baudrate == 57600 and port.getBaudRate() == 57600
    assert bus.ping(1) is None  # the servo listens at 1 Mbps
    bus.set_baudrate(1_000_000)
    assert bus.ping(1) == 30
    with pytest.raises(
        PortError, match=r"^port emu://bus0: baud rate 0 refused by the port: use another rate$"
    ):
        bus.set_baudrate(0)
    assert bus.baudrate == 1_000_000


def test_set_baudrate_on_a_vanished_device_is_a_port_error(tmp_path: os.PathLike[str]) -> None:
    path = f"{tmp_path}/ttyUSB8"
    bus = Bus(sdk.PortHandler(path), 2, 57600, 0.0, 1.5, owns_port=False)
    with pytest.raises(PortError, match=f"port {path}: does not exist"):
        bus.set_baudrate(1_000_000)


# ---------------------------------------------------------------- typed failures


def test_no_reply_is_a_timeout_naming_rate_and_protocol() -> None:
    _port, bus = _bus()
    with pytest.raises(
        CommTimeout, match=r"no reply from servo ID 4 to READ 7\+1 \(1000000 bps, protocol 2\)"
    ):
        bus.read(4, 7, 1)
    assert bus.port.is_using is False


def test_a_port_marked_busy_by_another_user_is_named() -> None:
    _port, bus = _bus()
    bus.port.is_using = True  # the SDK's flag, as a second thread in a transaction leaves it
    with pytest.raises(
        PortError,
        match=r"^port emu://bus0: the SDK reports the port busy: do not share a Bus between threads$",
    ):
        bus.read(1, 7, 1)
    assert bus.port.is_using is False and bus.read(1, 7, 1).data == b"\x01"


def test_a_packet_the_sdk_cannot_frame_is_a_comm_error_with_the_sdk_reason() -> None:
    """The SDK refuses Protocol 1.0 instruction packets over 250 bytes (TXPACKET_MAX_LEN), COMM_TX_ERROR."""
    port, bus = _bus(1)
    with pytest.raises(
        CommError, match=r"^WRITE 30: \[TxRxResult\] Incorrect instruction packet! \(code -2000\)$"
    ):
        bus.write(1, 30, [0] * 250)
    assert bus.port.is_using is False and port.written == []


def test_a_vanished_adapter_is_a_port_error_when_writing() -> None:
    port, bus = _bus()
    port.unplug_before(1)
    with pytest.raises(
        PortError, match=r"port emu://bus0: writing failed \(.*\): check the adapter and cable"
    ):
        bus.read(1, 7, 1)
    assert bus.port.is_using is False


def test_a_vanished_adapter_is_a_port_error_when_reading() -> None:
    port, bus = _bus()
    port.unplug_after(1)  # the READ goes out, its reply cannot be read
    with pytest.raises(
        PortError, match=r"port emu://bus0: reading failed \(.*\): check the adapter and cable"
    ):
        bus.read(1, 7, 1)
    assert bus.port.is_using is False


def test_a_vanished_adapter_is_a_port_error_in_a_protocol_1_ping() -> None:
    port, bus = _bus(1)
    port.unplug_before(1)
    with pytest.raises(
        PortError, match=r"^port emu://bus0: ping failed \(.*\): check the adapter and cable$"
    ):
        bus.ping(1)
    assert bus.port.is_using is False


def test_a_corrupt_protocol_1_ping_reply_raises() -> None:
    port, bus = _bus(1)
    port.bus.faults.corrupt_next(1)
    with pytest.raises(CorruptReply, match=r"^corrupt reply from servo ID 1 to PING"):
        bus.ping(1)


# ---------------------------------------------------------------- ping_info and require


@pytest.mark.parametrize(("protocol", "model", "firmware"), [(2, 30, 45), (1, 29, 40)])
def test_ping_info_reports_model_firmware_protocol_and_rate(protocol: int, model: int, firmware: int) -> None:
    _port, bus = _bus(protocol, ids=(4,))
    assert bus.ping_info(4) == PingResult(4, model, firmware, protocol, 1_000_000)
    assert bus.ping_info(5) is None


def test_ping_info_without_a_firmware_reply_still_reports_the_servo() -> None:
    port, bus = _bus()
    port.bus.faults.drop_instructions(1, instruction="READ")
    assert bus.ping_info(1) == PingResult(1, 30, None, 2, 1_000_000)


def test_a_ping_result_names_its_model() -> None:
    assert PingResult(1, 30, 45, 2, 57600).model_name == "MX-28(2.0)"
    assert PingResult(1, 4242, None, 2, 57600).model_name == "unknown model 4242"


def test_require_returns_the_model_without_measuring_a_known_adapter() -> None:
    port, bus = _bus()
    assert bus.require(1) == 30
    assert port.written == [instruction_packet(1, 0x01)] and bus.round_trip_ms is None
    # the ping waited with the user's margin (1.5 ms), not the long one of a measurement
    assert port.packet_timeout == pytest.approx(24 * 10 / 1_000_000 * 1e3 + 1.5)


def test_require_of_an_absent_servo_probes_protocol_1_then_says_not_found() -> None:
    port, bus = _bus()
    with pytest.raises(ServoNotFound, match="servo ID 9 not found on emu://bus0 at 1000000 bps, protocol 2"):
        bus.require(9)
    assert port.written == [instruction_packet(9, 0x01), instruction_packet1(9, 0x01)]
    assert bus.port.is_using is False


def test_require_on_protocol_1_does_not_probe() -> None:
    port, bus = _bus(1)
    with pytest.raises(ServoNotFound, match="protocol 1"):
        bus.require(9)
    assert port.written == [instruction_packet1(9, 0x01)]


def test_a_servo_with_the_protocol_1_firmware_is_told_apart_from_an_absent_one() -> None:
    port = tapped(VirtualClock(), protocol=1)
    bus = Bus.open(port, 1_000_000, 2)
    with pytest.raises(FirmwareUnsupported, match=r"it answers Protocol 1\.0 only") as info:
        bus.require(1)
    assert info.value.model_number == 29 and info.value.servo_id == 1


def test_an_mx28_2_0_set_to_protocol_1_is_told_apart_from_another_model() -> None:
    """Protocol Type (13) = 1: the 2.0 firmware answers the 1.0 probe as model 30 (MX-28(2.0))."""
    port = tapped(VirtualClock(), ids=(4,))
    port.bus.servo(4).poke("Protocol Type", 1)
    with pytest.raises(ProtocolTypeOne) as info:
        Bus.open(port, 1_000_000, 2).require(4)
    assert str(info.value) == (
        "servo ID 4 is an MX-28(2.0) (model 30) set to Protocol 1.0 (Protocol Type (13) = 1): it is silent "
        "to Protocol 2.0 and answered a Protocol 1.0 ping; set Protocol Type to 2 with DYNAMIXEL Wizard 2.0 "
        "and use protocol 2"
    )
    assert (info.value.servo_id, info.value.model_number) == (4, 30)
    # the 2.0 ping, then the SDK's 1.0 ping: PING and READ Model Number (address 0, 2 bytes)
    assert port.written == [
        instruction_packet(4, 0x01),
        instruction_packet1(4, 0x01),
        instruction_packet1(4, 0x02, bytes([0, 2])),
    ]


def test_another_model_answering_protocol_1_is_named() -> None:
    port = tapped(VirtualClock(), protocol=1)
    port.bus.servo(1).poke("Model Number", 12)
    with pytest.raises(UnsupportedServo, match=r"^servo ID 1 is model number 12 \(AX-12A\)") as info:
        Bus.open(port, 1_000_000, 2).require(1)
    assert info.value.servo_id == 1


def test_require_with_an_unknown_latency_waits_long_then_measures() -> None:
    """While the latency is unknown the pings wait with a margin of at least 100 ms; afterwards the margin
    is the user's again and the latency is the measured one."""
    port, bus = _bus()
    bus.latency_known, bus.latency_ms = False, 16.0
    assert bus.require(1) == 30
    # the last ping (of the measurement) was armed with the old latency and the long margin
    assert port.packet_timeout == pytest.approx(24 * 10 / 1_000_000 * 1e3 + 2 * 16.0 + 100.0)
    assert bus.margin_ms == 1.5 and bus.latency_known and bus.round_trip_ms is not None
    assert port.bus.counters.received["PING"] == 1 + 5


def test_require_keeps_a_margin_longer_than_the_calibration_margin() -> None:
    port, bus = _bus()
    bus.latency_known, bus.latency_ms, bus.margin_ms = False, 16.0, 150.0
    bus.require(1)
    assert port.packet_timeout == pytest.approx(24 * 10 / 1_000_000 * 1e3 + 2 * 16.0 + 150.0)
    assert bus.margin_ms == 150.0


def test_require_of_an_absent_servo_restores_the_margin_and_measures_nothing() -> None:
    _port, bus = _bus()
    bus.latency_known = False
    with pytest.raises(ServoNotFound):
        bus.require(9)
    assert bus.margin_ms == 1.5 and not bus.latency_known and bus.round_trip_ms is None


# ---------------------------------------------------------------- calibrate


def _wire_ping_ms(baud: int) -> float:
    return (14 + 14) * 10 / baud * 1e3  # PING instruction and its status, 14 B each at most


def test_calibrate_sets_the_latency_from_the_slowest_ping() -> None:
    """Real time, an adapter holding each reply 5 ms and one reply 30 ms more: the slowest round trip is
    the one measured, and 2 latency = 1.5 (rtt - wire) (the docstring's headroom)."""
    emu = build_bus(
        EmulatorConfig(ids=(1,), baud=57600, latency_ms=5.0, wire_timing=True), RealClock(), wire_timing=True
    )
    bus = Bus.open(EmulatedPortHandler(emu), 57600, 2, margin_ms=1.5)
    emu.faults.delay_next(1, 0.03)
    t0 = time.perf_counter()
    rtt = bus.calibrate(1)
    elapsed_ms = (time.perf_counter() - t0) * 1e3
    assert 35.0 <= rtt <= elapsed_ms  # never sooner than 30 ms + 5 ms, never longer than the 5 pings
    assert rtt == bus.round_trip_ms
    assert bus.latency_ms == pytest.approx(1.5 * (rtt - _wire_ping_ms(57600)) / 2, rel=1e-9)
    assert bus.latency_known and bus.margin_ms == 1.5
    assert emu.counters.received["PING"] == 5


def test_calibrate_never_sets_a_negative_latency() -> None:
    """At 9600 bps a PING round trip is 29 ms of wire time; the lock-step emulator answers at once."""
    port, bus = _bus(baud=9600)
    rtt = bus.calibrate(1, pings=2)
    assert bus.latency_ms == pytest.approx(1.5 * max(0.0, rtt - _wire_ping_ms(9600)) / 2)
    assert bus.latency_ms >= 0.0 and port.bus.counters.received["PING"] == 2


def test_calibrate_with_some_pings_lost_measures_the_rest() -> None:
    port, bus = _bus()
    port.bus.faults.drop_next(4)
    assert bus.calibrate(1) > 0.0 and bus.latency_known


def test_calibrate_with_no_reply_raises_and_changes_nothing() -> None:
    port, bus = _bus()
    bus.latency_known = False
    port.bus.faults.mute(1)
    with pytest.raises(
        CommTimeout, match=r"^no reply from servo ID 1 to PING \(measuring the round trip\) \(3 tries\)"
    ):
        bus.calibrate(1, pings=3)
    assert bus.margin_ms == 1.5 and not bus.latency_known and bus.latency_ms == 0.0


# ---------------------------------------------------------------- reboot


def test_reboot_clears_a_hardware_error_and_waits_for_the_servo() -> None:
    port, bus = _bus()
    port.bus.faults.raise_hardware_error(1, 0x20)
    assert bus.hardware_error_status(1) == 0x20
    port.written.clear()
    bus.reboot(1, wait_s=0.5)
    assert port.written[0] == instruction_packet(1, 0x08)
    assert port.written[1] == instruction_packet(1, 0x01)  # answered at once: one ping
    assert bus.hardware_error_status(1) == 0 and bus.read(1, 7, 1).error == 0  # no Alert bit
    assert bus.port.is_using is False


def test_reboot_of_a_silent_servo_gives_up_after_wait_s() -> None:
    port, bus = _bus()
    port.bus.faults.mute(1)
    t0 = time.monotonic()
    with pytest.raises(CommTimeout, match=r"^no reply from servo ID 1 to PING after REBOOT \(0\.1 s\)"):
        bus.reboot(1, wait_s=0.1)
    assert time.monotonic() - t0 >= 0.1
    assert port.bus.counters.received["PING"] >= 2  # it kept asking
    assert bus.port.is_using is False


def test_reboot_through_a_busy_port_is_a_port_error() -> None:
    _port, bus = _bus()
    bus.port.is_using = True
    with pytest.raises(PortError, match="the SDK reports the port busy"):
        bus.reboot(1)
    assert bus.port.is_using is False


def test_reboot_on_protocol_1_says_power_cycle() -> None:
    port, bus = _bus(1)
    with pytest.raises(
        CommError, match=r"^REBOOT exists in Protocol 2\.0 only: power-cycle a Protocol 1\.0 servo instead$"
    ):
        bus.reboot(1)
    assert port.written == []


def test_closing_a_device_that_vanished_does_not_raise() -> None:
    master, slave = os.openpty()
    try:
        bus = Bus.open(os.ttyname(slave), 57600)
        os.close(bus.port.ser.fd)  # the device is gone under pyserial: its close fails with EBADF
        bus.close()
    finally:
        os.close(master)
        os.close(slave)


def test_a_corrupt_reply_to_reboot_is_reported_not_taken_for_success() -> None:
    port, bus = _bus()
    port.bus.faults.corrupt_next(1)
    with pytest.raises(CorruptReply, match=r"^corrupt reply from servo ID 1 to REBOOT"):
        bus.reboot(1, wait_s=0.1)
    assert bus.port.is_using is False
