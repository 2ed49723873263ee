"""TorqueServo's lifecycle (identify, configure, enable, disable, safe_stop) through dynamixel_sdk against
the emulated MX-28(2.0): every expectation is a register of the emulator's control table or a count of the
instruction packets it heard (e-manual MX-28(2.0): Torque Enable 64, Status Return Level 68, Hardware
Error Status 70, Bus Watchdog 98 (20 ms/LSB, -1 after a trip, cleared by writing 0), Goal PWM 100
(885 = 100 %), Present Input Voltage 144 (0.1 V))."""

from __future__ import annotations

import math
import time

import pytest

from drivers.dynamixel import Bus
from drivers.errors import (
    BenchError,
    CommTimeout,
    ConfigMismatch,
    DriverError,
    FirmwareUnsupported,
    HardwareError,
    ServoNotFound,
    UnsupportedServo,
)
from drivers.servo import DriverSettings, ServoSettings, TorqueServo
from hil.clock import VirtualClock
from sim_backend import EmulatedPortHandler, EmulatorConfig, build_bus
from tests.drivers.conftest import Rig, RigFactory

K_T, K_E, R = 1.79, 2.08, 8.6  # the datasheet-derived defaults (facts file), no friction configured


def _configured(rig: RigFactory, **settings: object) -> Rig:
    r = rig(settings=DriverSettings(**settings))  # type: ignore[arg-type]
    r.servo.configure()
    return r


# ---------------------------------------------------------------- construction and identify


def test_a_servo_list_that_is_empty_or_repeats_an_id_is_refused(rig: RigFactory) -> None:
    r = rig(torque_servo=False)
    with pytest.raises(ValueError, match=r"^TorqueServo needs at least one servo$"):
        TorqueServo(r.bus, [])
    with pytest.raises(ValueError, match=r"^servo IDs must be distinct, got \[1, 2, 1\]$"):
        TorqueServo(r.bus, [1, 2, 1])


def test_without_a_clock_the_driver_stamps_states_with_perf_counter(rig: RigFactory) -> None:
    r = rig(torque_servo=False)
    servo = TorqueServo(r.bus, [1])
    before = time.perf_counter()
    st = servo.read_all()[0]
    after = time.perf_counter()
    assert before <= st.t <= after  # the same time base, not a timing assertion


def test_a_new_driver_is_disarmed_and_has_measured_nothing(rig: RigFactory) -> None:
    r = rig()
    assert r.servo.enabled is False and r.servo.consecutive_failures == 0
    assert all(math.isnan(v) for v in r.servo.supply_voltages)  # unknown, not 0 V
    r.servo.configure()
    assert r.servo.supply_voltages == pytest.approx((12.0,), abs=1e-9)


def test_an_mx28_2_0_set_to_protocol_1_is_refused_not_misread(rig: RigFactory) -> None:
    # the 2.0 firmware answers Protocol 1.0 once Protocol Type (13) is 1, with its 2.0 control table:
    # read as a 1.0 table, PWM Limit (36) would pass for Present Position
    clock = VirtualClock()
    emu = build_bus(EmulatorConfig(ids=(6,), baud=1_000_000, protocol=2), clock, wire_timing=False)
    emu.servo(6).poke("Protocol Type", 1)
    bus = Bus.open(EmulatedPortHandler(emu), 1_000_000, 1)
    servo = TorqueServo(bus, [6], clock)
    with pytest.raises(
        BenchError,
        match=r"^servo ID 6 is an MX-28\(2\.0\) \(model 30\) set to Protocol 1\.0 "
        r"\(Protocol Type \(13\) = 1\): its 2\.0 control table cannot be read as a 1\.0 one; "
        r"set Protocol Type to 2",
    ):
        servo.identify()
    with pytest.raises(BenchError, match="set Protocol Type to 2"):
        servo.configure()


def test_an_mx28_2_0_set_to_protocol_1_on_a_2_0_bus_is_named_not_called_another_model() -> None:
    """Silent to Protocol 2.0, it answers the 1.0 probe with model 30 (e-manual MX-28(2.0) Model Number):
    the fix is its Protocol Type, not another servo."""
    clock = VirtualClock()
    emu = build_bus(EmulatorConfig(ids=(6,), baud=1_000_000, protocol=2), clock, wire_timing=False)
    emu.servo(6).poke("Protocol Type", 1)
    bus = Bus.open(EmulatedPortHandler(emu), 1_000_000, 2)
    with pytest.raises(
        BenchError, match=r"^servo ID 6 is an MX-28\(2\.0\) \(model 30\) set to Protocol 1\.0"
    ) as info:
        TorqueServo(bus, [6], clock).identify()
    assert "silent to Protocol 2.0" in str(info.value) and "set Protocol Type to 2" in str(info.value)
    assert "supports the MX-28 only" not in str(info.value)


def test_two_lost_pings_are_not_not_found_three_are(rig: RigFactory) -> None:
    r = rig()
    r.emu.faults.drop_next(2)
    r.servo.identify()
    assert r.emu.counters.received["PING"] == 3
    r2 = rig()
    r2.emu.faults.drop_next(3)
    with pytest.raises(ServoNotFound, match="servo ID 1 not found"):
        r2.servo.identify()


def test_an_unknown_model_is_refused_naming_the_servo(rig: RigFactory) -> None:
    r = rig(ids=(4,))
    r.emu.servo(4).poke("Model Number", 12)
    with pytest.raises(UnsupportedServo, match=r"^servo ID 4 is model number 12"):
        r.servo.configure()


# ---------------------------------------------------------------- configure


def test_configure_on_a_protocol_1_bus_names_the_servo_and_its_model(rig: RigFactory) -> None:
    r = rig(ids=(3,), protocol=1)
    with pytest.raises(
        FirmwareUnsupported, match=r"servo ID 3 runs the MX-28 Protocol 1\.0 firmware \(model 29\)"
    ):
        r.servo.configure()


def test_a_torque_command_before_configure_says_what_to_do(rig: RigFactory) -> None:
    r = rig(ids=(3,), protocol=1)
    with pytest.raises(FirmwareUnsupported, match=r"servo ID 3 .*\(model 29\)"):
        r.servo.command_torques((0.1,))  # never identified: the 1.0 firmware is the only one on this bus
    r2 = rig()
    with pytest.raises(DriverError) as info:
        r2.servo.command_torques((0.1,))
    assert type(info.value) is DriverError
    assert str(info.value) == "command_torque() before configure(): call configure() and enable() first"
    with pytest.raises(
        DriverError, match=r"^TorqueServo\.enable\(\) before configure\(\): call configure\(\)"
    ):
        r2.servo.enable()


def test_configure_answers_a_servo_left_at_status_return_level_0(rig: RigFactory) -> None:
    r = rig()
    emu = r.emu.servo(1)
    emu.poke("Status Return Level", 0)  # reads are not answered at all
    r.servo.configure()
    assert emu.register("Status Return Level") == 1
    assert emu.register("Operating Mode") == 16 and emu.register("Goal PWM") == 0


def test_configure_refuses_a_servo_with_a_latched_hardware_error(rig: RigFactory) -> None:
    r = rig()
    r.emu.faults.raise_hardware_error(1, 0x04)  # bit 2: overheating
    with pytest.raises(HardwareError, match=r"^servo ID 1 hardware error: overheating") as info:
        r.servo.configure()
    assert info.value.bits == 0x04


def test_configure_clears_a_watchdog_trip_left_by_a_dead_host(rig: RigFactory) -> None:
    first = _configured(rig)
    first.servo.enable()
    first.clock.advance(0.5)  # the host dies with torque on: the 100 ms watchdog trips
    emu = first.emu.servo(1)
    assert emu.register("Bus Watchdog") == -1
    again = TorqueServo(first.bus, [1], first.clock)  # the next run, same servo
    again.configure()
    assert emu.register("Bus Watchdog") == 5 and emu.register("Goal PWM") == 0
    assert not emu.true_state().watchdog_tripped


def test_a_command_before_the_first_read_uses_the_supply_measured_at_configure(rig: RigFactory) -> None:
    r = rig()
    r.emu.servo(1).physics.set_supply_voltage(11.1)
    r.servo.configure()
    assert r.servo.supply_voltages == pytest.approx((11.1,), abs=1e-9)  # 111 x 0.1 V
    r.servo.enable()
    cmd = r.servo.command_torques((0.5,))[0]  # no state yet: the joint is taken to be at rest
    duty = 0.5 / (K_T / R * 11.1)
    assert cmd.telemetry_value("goal_pwm") == round(duty * 885) == r.emu.servo(1).register("Goal PWM")
    assert cmd.tau_requested == 0.5


# ---------------------------------------------------------------- enable


def test_enable_costs_three_verifying_reads_and_two_writes(rig: RigFactory) -> None:
    r = _configured(rig)
    r.emu.counters.reset()
    r.servo.enable()
    # Bus Watchdog checked, Goal PWM 0 written and read back, Torque Enable 1 written and read back
    assert dict(r.emu.counters.received) == {"READ": 3, "WRITE": 2}
    assert r.servo.enabled is True


def test_a_read_back_outlasts_eight_lost_replies_but_not_nine(rig: RigFactory) -> None:
    # enable's first read-back (Bus Watchdog) is tried 3 times, each a read_register of 3 tries
    r = _configured(rig)
    r.emu.faults.drop_next(8)
    r.servo.enable()
    assert r.emu.servo(1).true_state().torque_enable
    r2 = _configured(rig)
    r2.emu.faults.drop_next(9)
    with pytest.raises(CommTimeout, match="servo ID 1 to READ bus_watchdog"):
        r2.servo.enable()
    assert r2.emu.counters.received["READ"] >= 9
    assert not r2.emu.servo(1).true_state().torque_enable


def test_enable_after_an_unconfirmed_stop_and_a_trip_clears_the_trip_and_arms_again(rig: RigFactory) -> None:
    r = _configured(rig)
    r.servo.enable()
    r.emu.faults.close_port()
    assert not r.servo.safe_stop().confirmed  # nothing reached the servo: torque stays on ...
    r.emu.faults.port_closed = False
    r.clock.advance(0.3)  # ... and its watchdog trips
    emu = r.emu.servo(1)
    assert emu.register("Bus Watchdog") == -1
    r.servo.enable()
    assert emu.register("Bus Watchdog") == 5 and emu.register("Torque Enable") == 1
    assert emu.register("Goal PWM") == 0 and not emu.true_state().watchdog_tripped


def test_enable_after_a_safe_stop_arms_the_watchdog_again(rig: RigFactory) -> None:
    r = _configured(rig, watchdog_s=0.06)
    r.servo.enable()
    assert r.servo.safe_stop().confirmed
    emu = r.emu.servo(1)
    assert emu.register("Bus Watchdog") == 0 and r.servo.enabled is False
    r.servo.enable()
    assert emu.register("Bus Watchdog") == 3 and emu.register("Torque Enable") == 1  # 60 ms / 20 ms
    r.clock.advance(1e-3)
    assert not r.servo.read_all()[0].stale  # the SDK's port is free again after the stop


def test_enable_refused_by_a_hardware_error_names_it(rig: RigFactory) -> None:
    r = _configured(rig)
    r.emu.faults.raise_hardware_error(1, 0x20)  # overload, latched after configure
    with pytest.raises(HardwareError, match=r"^servo ID 1 hardware error: overload") as info:
        r.servo.enable()
    assert info.value.bits == 0x20


def test_a_lost_torque_on_write_is_a_config_mismatch(rig: RigFactory) -> None:
    r = _configured(rig)
    r.emu.faults.drop_instructions(3, instruction="WRITE", address=64)
    with pytest.raises(ConfigMismatch, match=r"^servo ID 1: torque_enable read back 0 after writing 1"):
        r.servo.enable()


def _hold_reply(r: Rig, held: int, release: int, nth: int) -> dict[str, int]:
    """The reply to the first READ of address `held` is held back (the host times out and reads again)
    and lands ahead of the reply to the `nth` READ of address `release`, as a late reply does on a real
    bus: the same ID, length and instruction, only the data tell it apart. Returns the progress."""
    receive = r.emu.receive
    step = {"held": 0, "release": 0}

    def tap(data: bytes, baud: int, t: float | None = None) -> None:
        b = bytes(data)
        addr = b[8] | b[9] << 8 if len(b) == 14 and b[7] == 0x02 else -1
        if addr == held and not step["held"]:
            step["held"] = 1
            r.emu.faults.delay_next(1, 1e-4, late="next_request")
        elif addr == release and step["held"]:
            step["release"] += 1
            if step["release"] == nth:
                r.clock.advance(1e-3)  # the held reply is due now
        receive(data, baud, t)

    r.emu.receive = tap
    return step


def test_a_late_reply_standing_in_for_the_torque_on_read_back_is_read_again(rig: RigFactory) -> None:
    # the Bus Watchdog check's reply (1 byte: 5) lands in the read-back of Torque Enable (1 byte): 5, not 1
    r = _configured(rig)
    step = _hold_reply(r, held=98, release=64, nth=1)
    r.servo.enable()
    assert step["release"] == 2 and r.servo.enabled  # read again, and then 1
    assert r.emu.servo(1).register("Torque Enable") == 1


def test_a_late_reply_standing_in_for_a_configure_read_back_is_read_again(rig: RigFactory) -> None:
    # Return Delay Time (9) is read first (250, the factory value), then written 0 and read back; the
    # first read's late reply (250) lands in the read-back
    r = rig()
    step = _hold_reply(r, held=9, release=9, nth=2)
    r.servo.configure()
    assert step["release"] == 3  # the retry of the held read, the read-back that met 250, its re-read
    assert r.emu.servo(1).register("Return Delay Time") == 0


def test_a_late_reply_standing_in_for_the_torque_off_read_back_is_read_again(rig: RigFactory) -> None:
    # enable's read-back of Torque Enable (1) answers late, in disable's read-back of the same register
    r = _configured(rig)
    step = _hold_reply(r, held=64, release=64, nth=2)
    r.servo.enable()
    r.servo.disable()
    assert step["release"] == 3  # enable's retry, disable's read-back that met the 1, its re-read
    assert r.emu.servo(1).register("Torque Enable") == 0 and r.servo.enabled is False


def test_a_write_that_does_not_stick_is_a_config_mismatch_naming_the_register(rig: RigFactory) -> None:
    r = rig()
    r.emu.faults.drop_instructions(1, instruction="WRITE", address=11)  # Operating Mode 16 never arrives
    with pytest.raises(
        ConfigMismatch, match=r"^servo ID 1: operating_mode read back 3 after writing 16:"
    ) as info:
        r.servo.configure()
    assert (info.value.servo_id, info.value.register, info.value.wanted, info.value.read_back) == (
        1,
        "operating_mode",
        16,
        3,
    )
    assert r.emu.servo(1).register("Operating Mode") == 3  # position mode, as it was


# ---------------------------------------------------------------- disable and safe_stop


def test_disable_zeroes_goal_pwm_turns_torque_off_and_reads_it_back(rig: RigFactory) -> None:
    r = _configured(rig)
    r.servo.enable()
    r.servo.write_duty([0.4])
    emu = r.emu.servo(1)
    assert emu.register("Goal PWM") == round(0.4 * 885)
    r.emu.counters.reset()
    r.servo.disable()
    assert emu.register("Goal PWM") == 0 and emu.register("Torque Enable") == 0
    assert dict(r.emu.counters.received) == {"WRITE": 2, "READ": 1}
    assert dict(r.emu.counters.sent) == {"READ": 1}  # Status Return Level 1: the writes unanswered
    assert r.servo.enabled is False


def test_a_lost_torque_off_write_in_disable_is_a_config_mismatch(rig: RigFactory) -> None:
    r = _configured(rig)
    r.servo.enable()
    r.emu.faults.drop_instructions(1, instruction="WRITE", address=64)
    with pytest.raises(ConfigMismatch, match=r"^servo ID 1: torque_enable read back 1 after writing 0"):
        r.servo.disable()
    assert r.emu.servo(1).register("Torque Enable") == 1


def test_disable_on_a_protocol_1_servo_turns_its_torque_off(rig: RigFactory) -> None:
    r = rig(ids=(2,), protocol=1)
    r.bus.write_register(2, "torque_enable", 1)
    emu = r.emu.servo(2)
    assert emu.register("Torque Enable") == 1
    r.servo.disable()  # Protocol 1.0 has no Goal PWM: only Torque Enable (24) is written
    assert emu.register("Torque Enable") == 0
    assert r.emu.counters.received["WRITE"] == 2  # the test's own and the driver's


def test_with_the_watchdog_off_a_stop_writes_goal_and_torque_and_reads_back_once(rig: RigFactory) -> None:
    r = _configured(rig, watchdog_s=0.0)
    r.servo.enable()
    r.emu.counters.reset()
    assert r.servo.safe_stop().confirmed
    assert dict(r.emu.counters.received) == {"WRITE": 2, "READ": 1}  # no Bus Watchdog to clear


def test_a_trip_of_the_shortest_watchdog_is_cleared_by_the_stop(rig: RigFactory) -> None:
    r = _configured(rig, watchdog_s=0.02)
    r.servo.enable()
    r.clock.advance(0.1)  # 100 ms of silence: the 20 ms watchdog trips
    assert r.emu.servo(1).register("Bus Watchdog") == -1
    assert r.servo.safe_stop().confirmed
    truth = r.emu.servo(1).true_state()
    assert not truth.watchdog_tripped and not truth.torque_enable and truth.goal_pwm == 0


def test_close_after_a_safe_stop_sends_nothing_more(rig: RigFactory) -> None:
    r = _configured(rig)
    r.servo.enable()
    r.servo.safe_stop()
    r.emu.counters.reset()
    r.servo.close()
    assert dict(r.emu.counters.received) == {}


def test_a_servo_settings_motor_is_the_one_used(rig: RigFactory) -> None:
    from drivers.motor_model import MotorModel

    r = rig(servos=[ServoSettings(id=1, motor=MotorModel(k_t=1.5, R=9.5))])
    r.servo.configure()
    r.servo.enable()
    cmd = r.servo.command_torques((0.3,))[0]
    assert cmd.telemetry_value("goal_pwm") == round(0.3 / (1.5 / 9.5 * 12.0) * 885)
