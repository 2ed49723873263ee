"""TorqueServo's 1 kHz cycle through dynamixel_sdk against the emulated MX-28(2.0), in virtual time: which
READ goes out (the instruction bytes the emulator hears), what a state is made of (control-table bytes
and e-manual units), and how a failed or late reply is counted.

e-manual Protocol 2.0 Instruction Packet: FF FF FD 00, ID, LEN_L, LEN_H, INST (0x02 READ), then the start
address and the length, 2 bytes each, little-endian. The narrow read is Realtime Tick (120) .. Present
Position (135), 16 bytes; the widened one Torque Enable (64) .. Present Temperature (146), 83 bytes.
Times are binary fractions (1/1024 s steps) so that "exactly 100 ms later" is exact in floating point.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from drivers.errors import CommTimeout, CorruptReply, HardwareError, ServoReset, WatchdogTripped
from drivers.servo import DriverSettings
from tests.drivers.conftest import Rig, RigFactory
from tests.sim_backend.emanual_client import crc_16

NARROW, WIDE = (120, 16), (64, 83)
DT = 1 / 1024


def reads_heard(r: Rig) -> list[tuple[int, int]]:
    """(start address, length) of every READ instruction packet the emulated bus receives from now on."""
    heard: list[tuple[int, int]] = []
    receive = r.emu.receive

    def tap(data: Any, baud: int, t: float | None = None) -> None:
        b = bytes(data)
        if len(b) >= 14 and b[:4] == b"\xff\xff\xfd\x00" and b[7] == 0x02:
            heard.append((b[8] | b[9] << 8, b[10] | b[11] << 8))
        receive(data, baud, t)

    r.emu.receive = tap
    return heard


def armed(rig: RigFactory, **settings: Any) -> Rig:
    r = rig(settings=DriverSettings(**settings))
    r.servo.configure()
    r.servo.enable()
    return r


def cycle(r: Rig, dt: float = DT, tau: float = 0.2) -> Any:
    r.clock.advance(dt)
    st = r.servo.read_all()[0]
    r.servo.command_torques((tau,))
    return st


def test_the_read_is_widened_first_then_every_slow_period_exactly(rig: RigFactory) -> None:
    r = armed(rig, slow_period_s=128 * DT, watchdog_s=0.1)
    heard = reads_heard(r)
    for _ in range(300):
        cycle(r)
    wide_at = [k for k, rd in enumerate(heard) if rd == WIDE]
    assert wide_at == [0, 128, 256]  # at t0 + 128/1024 s exactly, not one cycle later
    assert all(rd == NARROW for k, rd in enumerate(heard) if k not in wide_at)


def test_a_host_silent_for_more_than_half_the_watchdog_widens_the_next_read(rig: RigFactory) -> None:
    # watchdog 0.5 s: after 0.25 s of silence a trip is possible, so the read looks at Bus Watchdog
    r = armed(rig, slow_period_s=100.0, watchdog_s=0.5)
    heard = reads_heard(r)
    cycle(r)  # the first read is widened anyway
    cycle(r, dt=0.25)  # exactly half: not yet
    cycle(r, dt=0.25 + DT)
    r.clock.advance(0.125)
    r.servo.read_all()  # a read is a packet too: it restarts the servo's watchdog as a write does
    r.clock.advance(0.125 + DT)
    r.servo.read_all()
    assert heard == [WIDE, NARROW, WIDE, NARROW, NARROW]
    assert r.emu.servo(1).true_state().torque_enable


def test_with_the_watchdog_off_a_long_silence_does_not_widen_and_bus_watchdog_0_is_no_reset(
    rig: RigFactory,
) -> None:
    r = armed(rig, slow_period_s=100.0, watchdog_s=0.0)
    assert r.emu.servo(1).register("Bus Watchdog") == 0
    heard = reads_heard(r)
    states = [cycle(r), cycle(r, dt=2.0), cycle(r, dt=5.0)]
    assert heard == [WIDE, NARROW, NARROW]
    assert not any(st.stale for st in states) and r.servo.enabled


def test_a_reset_is_seen_with_the_shortest_watchdog_too(rig: RigFactory) -> None:
    r = armed(rig, watchdog_s=0.02)  # Bus Watchdog 1 (20 ms), the smallest armed value
    assert r.emu.servo(1).register("Bus Watchdog") == 1
    cycle(r)
    r.emu.faults.brown_out(1)
    with pytest.raises(ServoReset, match="servo ID 1 reset itself"):
        for _ in range(200):
            cycle(r, dt=1e-3)


def test_a_state_is_the_control_table_in_si_units(rig: RigFactory) -> None:
    r = armed(rig)
    for _ in range(200):
        st = cycle(r, tau=-0.6)
    emu = r.emu.servo(1)
    r.clock.advance(DT)
    st = r.servo.read_all()[0]
    # the registers at the same (virtual) instant, decoded here from the e-manual's units
    assert st.theta == emu.register("Present Position") * 2 * math.pi / 4096
    assert st.dtheta == pytest.approx(emu.register("Present Velocity") * 0.229 * 2 * math.pi / 60, rel=1e-12)
    assert st.duty == emu.register("Present PWM") / 885
    load = emu.register("Present Load")
    assert load != 0 and st.load == pytest.approx(load * 0.001, rel=1e-12)  # 0.1 % per unit
    assert st.t == r.clock.now()


def test_the_first_failed_read_stops_at_once_and_says_one_cycle(rig: RigFactory) -> None:
    r = armed(rig, failure_tolerance=3)
    r.emu.faults.drop_next(1)
    r.clock.advance(DT)
    with pytest.raises(CommTimeout) as info:  # no earlier state to hold: not a stale read
        r.servo.read_all()
    assert "servo ID 1 to READ state (1 consecutive failed cycle, tolerance 3; torque stopped)" in str(
        info.value
    )
    assert "no reply from servo ID 1 to READ state (" in str(info.value.__cause__)
    assert not r.emu.servo(1).true_state().torque_enable


def _own_read_answered_late(r: Rig, late_s: float) -> None:
    """A READ of 120..135 sent by the test itself times out; its reply is held `late_s` and then lands in
    the next transaction (sim_backend.faults late="next_request"), as a late reply does on a real bus."""
    r.emu.faults.delay_next(1, late_s, late="next_request")
    with pytest.raises(CommTimeout):
        r.bus.read(1, *NARROW)


def test_a_late_reply_older_than_the_last_state_is_a_missed_read_and_the_next_read_widens(
    rig: RigFactory,
) -> None:
    r = armed(rig, failure_tolerance=3, slow_period_s=100.0)
    for _ in range(3):
        cycle(r)
    _own_read_answered_late(r, 64 * DT)
    heard = reads_heard(r)
    states = [cycle(r) for _ in range(70)]
    stale = [k for k, st in enumerate(states) if st.stale]
    assert len(stale) == 1  # the late packet: its Realtime Tick is behind the last state's
    k = stale[0]
    assert states[k].t == states[k - 1].t  # the last good state, held
    assert heard[k + 1] == WIDE and heard[k + 2] == NARROW  # a reset restarts the tick: look
    assert not states[k + 1].stale


def test_beyond_tolerance_a_late_reply_is_reported_with_its_tick(rig: RigFactory) -> None:
    r = armed(rig, failure_tolerance=0)
    for _ in range(3):
        cycle(r)
    tick = r.emu.servo(1).register("Realtime Tick")  # what the late packet carries: it is read now
    _own_read_answered_late(r, 64 * DT)
    with pytest.raises(CorruptReply, match="1 consecutive failed cycle, tolerance 0") as info:
        for _ in range(70):
            cycle(r)
    assert f"servo ID 1 to READ state (late reply (Realtime Tick {tick}))" in str(info.value.__cause__)


def _flag_next_status(r: Rig, error: int) -> None:
    """The next status packet goes out with `error` in its Error byte (e-manual Status Packet, byte 8)
    and the CRC recomputed: a well-formed reply that flags an error, full parameters included."""
    faults = r.emu.faults
    on_reply = faults.on_reply

    def flag(servo_id: int, data: bytes) -> Any:
        faults.on_reply = on_reply
        body = bytearray(data[:-2])
        body[8] = error
        crc = crc_16(bytes(body))
        return on_reply(servo_id, bytes(body) + bytes([crc & 0xFF, crc >> 8]))

    faults.on_reply = flag


@pytest.mark.parametrize("error", [0x01, 0x04])  # Result Fail, Data Range Error; the alert bit 0x80 clear
def test_an_instruction_error_in_the_state_reply_is_a_missed_read_not_a_hardware_error(
    rig: RigFactory, error: int
) -> None:
    r = armed(rig, failure_tolerance=1)
    good = cycle(r)
    _flag_next_status(r, error)
    held = cycle(r)
    assert held.stale and held.theta == good.theta and r.emu.servo(1).true_state().torque_enable
    assert not cycle(r).stale
    r.servo.safe_stop()
    r2 = armed(rig, failure_tolerance=0)
    cycle(r2)
    _flag_next_status(r2, error)
    with pytest.raises(CorruptReply) as info:
        cycle(r2)
    assert f"servo ID 1 to READ state (instruction error {error})" in str(info.value.__cause__)


def test_an_alert_whose_error_status_cannot_be_read_is_still_a_hardware_error(rig: RigFactory) -> None:
    r = armed(rig)
    cycle(r)
    r.emu.faults.raise_hardware_error(1, 0x20)
    faults = r.emu.faults
    on_reply = faults.on_reply
    seen = [0]

    def drop_the_second(servo_id: int, data: bytes) -> Any:
        # the state reply gets through with its alert bit; the READ of Hardware Error Status does not
        seen[0] += 1
        return (None, 0.0, False) if seen[0] == 2 else on_reply(servo_id, data)

    faults.on_reply = drop_the_second
    with pytest.raises(HardwareError, match=r"servo ID 1 hardware error: bits 0x00") as info:
        cycle(r)
    assert info.value.reasons == ("bits 0x00",)
    assert not r.emu.servo(1).true_state().torque_enable


def test_read_and_write_are_the_joint_group_seam_of_read_all_and_command_torques(rig: RigFactory) -> None:
    r = armed(rig)
    cycle(r)
    r.clock.advance(DT)
    js = r.servo.read()
    emu = r.emu.servo(1)
    assert js.theta.tolist() == [emu.register("Present Position") * 2 * math.pi / 4096]
    assert js.t == r.clock.now() and js.m == 1
    cmd = r.servo.write(np.array([0.5]))
    assert cmd.telemetry["goal_pwm"].tolist() == [emu.register("Goal PWM")] and emu.register("Goal PWM") > 0


def _late_widened_reply_saying(r: Rig, watchdog: int) -> None:
    """The test's own READ of 64..146 is answered with Bus Watchdog `watchdog` in it (poked for that one
    reply, as after a trip or a reset) and held until the driver's next widened read, 64 cycles on."""
    emu = r.emu.servo(1)
    keep = emu.register("Bus Watchdog")
    emu.poke("Bus Watchdog", watchdog)
    r.emu.faults.delay_next(1, 63.5 * DT, late="next_request")
    with pytest.raises(CommTimeout):
        r.bus.read(1, *WIDE)
    emu.poke("Bus Watchdog", keep)  # the servo itself never tripped nor reset


@pytest.mark.parametrize("watchdog", [-1, 0])
def test_a_late_widened_reply_saying_trip_or_reset_is_a_missed_read(rig: RigFactory, watchdog: int) -> None:
    r = armed(rig, slow_period_s=64 * DT, failure_tolerance=3)
    heard = reads_heard(r)
    cycle(r)
    _late_widened_reply_saying(r, watchdog)
    states = [cycle(r) for _ in range(70)]
    assert [k for k, st in enumerate(states) if st.stale] == [63]  # the widened read at 64 cycles
    fresh = [k for k, rd in enumerate(heard) if rd == (98, 1)]  # a READ of Bus Watchdog alone
    assert len(fresh) == 1 and heard[fresh[0] - 1] == WIDE  # right after the widened read, once
    assert r.servo.enabled and r.emu.servo(1).true_state().torque_enable


def test_beyond_tolerance_a_late_widened_reply_says_what_the_fresh_read_found(rig: RigFactory) -> None:
    r = armed(rig, slow_period_s=64 * DT, failure_tolerance=0)
    cycle(r)
    _late_widened_reply_saying(r, 0)
    with pytest.raises(CorruptReply) as info:
        for _ in range(70):
            cycle(r)
    assert "stale reply: Bus Watchdog 0, a fresh read says 5" in str(info.value.__cause__)


def test_a_watchdog_trip_names_the_servo_the_silence_and_the_period(rig: RigFactory) -> None:
    r = armed(rig, watchdog_s=0.1)
    cycle(r)
    r.clock.advance(0.25)
    with pytest.raises(WatchdogTripped) as info:
        cycle(r)
    err = info.value
    assert (err.servo_id, err.watchdog_s) == (1, 0.1)
    assert err.gap_s == pytest.approx(0.25 + DT, abs=1e-12)
    assert "servo ID 1 bus watchdog tripped (host silent for 251 ms" in str(err)
