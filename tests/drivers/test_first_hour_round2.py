"""Issue 25, what a newcomer with a U2D2 still hit: doctor's values after a late reply (item 1), two servos on
one ID in doctor and setup (item 2), Homing Offset and Drive Mode (item 8). The real CLI and dynamixel-sdk
against the emulator; in lock step where a fault must land at an exact packet, on a pty (a thread of this
process, generous reply margins) where the CLI needs a device path.

Addresses from the MX-28(2.0) e-manual: Return Delay Time 9, Drive Mode 10, Homing Offset 20, Status
Return Level 68."""

from __future__ import annotations

import sys

import pytest

from drivers.dynamixel import Bus
from hil.cli import main
from hil.clock import VirtualClock
from hil.commands.doctor import DOCTOR_REGISTERS, _doctor_checks, read_block
from sim_backend import EmulatedPortHandler, EmulatorConfig, build_bus
from tests.drivers.pty_thread import real_time_bus, served

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs Linux ptys")
M = ["--reply-margin-ms", "50"]
# the emulator's register names for the driver's (sim_backend/control_table.py, e-manual wording)
EMU_NAME = {
    "return_delay_time": "Return Delay Time",
    "drive_mode": "Drive Mode",
    "operating_mode": "Operating Mode",
    "homing_offset": "Homing Offset",
    "temperature_limit": "Temperature Limit",
    "max_voltage_limit": "Max Voltage Limit",
    "min_voltage_limit": "Min Voltage Limit",
    "pwm_limit": "PWM Limit",
    "status_return_level": "Status Return Level",
    "hardware_error_status": "Hardware Error Status",
    "bus_watchdog": "Bus Watchdog",
    "present_input_voltage": "Present Input Voltage",
    "present_temperature": "Present Temperature",
}


class Ticking(VirtualClock):
    """Virtual time that moves 0.1 ms at every look, so that a reply held for 10 us misses its own
    transaction and lands in the next request's (a late reply on a loaded host), deterministically."""

    def now(self) -> float:
        self.advance(1e-4)
        return super().now()


def _lock_step(clock: VirtualClock | None = None) -> tuple[object, Bus]:
    emu = build_bus(EmulatorConfig(ids=(1,), baud=57600), clock or VirtualClock(), wire_timing=False)
    servo = emu.servo(1)
    # values distinct from one another, so that one register's value passing for another's shows
    for name, value in (("Return Delay Time", 250), ("Operating Mode", 16), ("Bus Watchdog", 7)):
        servo.poke(name, value)
    return emu, Bus.open(EmulatedPortHandler(emu), 57600, 2)


@pytest.mark.parametrize("held", [1, 2, 3])
def test_doctor_reads_true_values_when_replies_come_late(held: int) -> None:
    """Item 1: the first `held` replies each land in the next transaction. Read register by register, as
    doctor did, the second late reply (Return Delay Time, 250) passed for Drive Mode: a Protocol 2.0 status
    packet carries no address, and both are 1 byte. doctor printed 'status return level 250' that way.
    Every value must be the servo's own, compared with the emulator's registers."""
    emu, bus = _lock_step(Ticking())
    servo = emu.servo(1)  # type: ignore[attr-defined]
    emu.faults.delay_next(held, 1e-5, late="next_request")  # type: ignore[attr-defined]
    values = read_block(bus, 1, DOCTOR_REGISTERS)
    assert set(values) == set(DOCTOR_REGISTERS)
    for name, got in values.items():
        assert got == servo.register(EMU_NAME[name]), name


def test_doctor_reads_its_registers_in_one_block() -> None:
    emu, bus = _lock_step()
    emu.counters.reset()  # type: ignore[attr-defined]
    from drivers.dynamixel import PingResult

    checks = _doctor_checks(bus, PingResult(1, 30, 41, 2, 57600))
    assert dict(emu.counters.received) == {"READ": 1}  # type: ignore[attr-defined]
    by_name = {c.name: c for c in checks}
    assert by_name["return delay"].value == "500 us" and not by_name["return delay"].ok
    assert by_name["bus watchdog"].value == "140 ms"
    assert by_name["homing offset"].ok and by_name["drive mode"].ok


@linux_only
def test_doctor_and_setup_refuse_two_servos_on_one_id(capsys: pytest.CaptureFixture[str]) -> None:
    """Item 2: two factory-new servos (both ID 1). setup renamed both and said 'verified'; doctor printed
    garbage. Both now refuse, and no servo was renamed."""
    bus = real_time_bus((1, 1), 57600, duplicates_ok=True)
    with served(bus) as path:
        code = main(["doctor", *M, "--port", path, "--id", "1", "--baud", "57600", "--protocol", "2"])
        doctor = capsys.readouterr()
        code_setup = main(["setup", *M, "--port", path, "--id", "1", "--new-id", "2", "--baud", "57600"])
        setup = capsys.readouterr()
    assert code == 2 and code_setup == 2
    for err in (doctor.err, setup.err):
        (line,) = err.strip().splitlines()
        assert "two servos answer this ID" in line and "one at a time" in line, line
    assert "verified" not in setup.out
    assert [s.register("ID") for s in bus.servos] == [1, 1]


@linux_only
def test_homing_offset_and_reverse_mode_are_reported_by_doctor_and_reset_by_setup(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Item 8: Homing Offset 1024 (90 deg) and Reverse Mode left by another program."""
    bus = real_time_bus((1,), 57600)
    servo = bus.servo(1)
    servo.poke("Homing Offset", 1024)
    servo.poke("Drive Mode", 0x05)  # reverse + time-based profile
    with served(bus) as path:
        assert main(["doctor", *M, "--port", path, "--id", "1", "--baud", "57600", "--protocol", "2"]) == 1
        out = capsys.readouterr().out
        assert main(["setup", *M, "--port", path, "--id", "1", "--baud", "57600"]) == 0
        setup = capsys.readouterr().out
    homing = next(x for x in out.splitlines() if "homing offset" in x)
    drive = next(x for x in out.splitlines() if "drive mode" in x)
    assert "FIX" in homing and "1024 ticks (90.0 deg)" in homing and "tbg-hil setup" in homing
    assert "FIX" in drive and "reverse" in drive
    assert "homing offset 1024 ticks (90.0 deg) -> 0" in setup and "drive mode reverse -> normal" in setup
    assert servo.register("Homing Offset") == 0
    assert servo.register("Drive Mode") == 0x04  # the profile bit is not ours to change


def test_one_corrupt_reply_is_noise_two_servos_on_one_id_are_not() -> None:
    from drivers.scan import id_conflict
    from sim_backend.physics import PhysicsParams, ServoPhysics
    from sim_backend.servo import EmulatedServo
    from sim_backend.transport import EmulatedBus

    emu, bus = _lock_step()
    emu.faults.corrupt_next(1)  # type: ignore[attr-defined]
    assert id_conflict(bus, 1) is None  # the next PINGs answer cleanly
    emu.faults.corrupt_next(3)  # type: ignore[attr-defined]
    clash = id_conflict(bus, 1)  # corrupt on every try: a collision each time
    assert clash is not None and "corrupt" in clash.detail
    clock = VirtualClock()
    twins = [EmulatedServo(1, ServoPhysics(PhysicsParams()), clock, baud=57600) for _ in range(2)]
    two = EmulatedBus(twins, clock, allow_duplicate_ids=True)
    clash = id_conflict(Bus.open(EmulatedPortHandler(two), 57600, 2), 1)
    assert clash is not None and clash.two_replies and clash.detail == "2 status packets for one ID"


def test_scan_duration_is_the_sum_of_its_waits() -> None:
    """Item 9: a dead bus took 46.6 s, a 1.0 servo 18.2 s; the README states the durations. Counted here:
    per rate, a broadcast PING waits for 253 replies of 14 B and 3 ms of turn per ID, plus 2 latencies and
    the margin; a Protocol 1.0 PING waits for two 6 B replies plus the same, per ID."""
    from drivers.scan import SCAN_BAUDRATES, scan_duration_s

    def by_hand(latency_ms: float, margin_ms: float, protocol: int) -> float:
        s = 0.0
        for b in SCAN_BAUDRATES:
            if protocol == 2:
                s += (10 + 14 * 253) * 10 / b + 0.003 * 253 + (2 * latency_ms + margin_ms) / 1e3
            else:
                s += 253 * ((6 + 12) * 10 / b + (2 * latency_ms + margin_ms) / 1e3)
        return s

    for lat in (1.0, 16.0):
        for proto in (1, 2):
            got = scan_duration_s(SCAN_BAUDRATES, [proto], 253, lat, 10.0)
            assert got == pytest.approx(by_hand(lat, 10.0, proto), rel=1e-12)
    assert 80 < scan_duration_s(SCAN_BAUDRATES, [1], 253, 16.0, 10.0) < 100  # the "about 85 s"


@linux_only
def test_a_scan_that_finds_nothing_says_what_the_1_0_sweep_costs(capsys: pytest.CaptureFixture[str]) -> None:
    bus = real_time_bus((1,), 57600)
    bus.faults.muted.add(1)
    with served(bus) as path:
        assert main(["scan", *M, "--port", path, "--baud", "57600", "--ids", "1-3"]) == 2
        (line,) = capsys.readouterr().err.strip().splitlines()
        assert "the Protocol 1.0 sweep alone takes up to" in line and "`--protocol 2` skips it" in line
        assert main(["scan", *M, "--port", path, "--baud", "57600", "--protocol", "2"]) == 2
        assert "sweep" not in capsys.readouterr().err
