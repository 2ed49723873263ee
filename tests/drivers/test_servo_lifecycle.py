"""TorqueServo's lifecycle (identify, configure, enable, disable, safe_stop) through dynamixel_sdk against
the emulated MX-28(2.0): every expectation is a register of the emulator's control table or a count of the
instruction packets it heard (e-manual MX-28(2.0): Torque Enable 64, Status Return Level 68, Hardware
Error Status 70, Bus Watchdog 98 (20 ms/LSB, -1 after a trip, cleared by writing 0), Goal PWM 100
(885 = 100 %), Present Input Voltage 144 (0.1 V))."""

from __future__ import annotations

import time

import pytest

from drivers.errors import (
    CommTimeout,
    ConfigMismatch,
    DriverError,
    FirmwareUnsupported,
    HardwareError,
    ServoNotFound,
    UnsupportedServo,
)
from drivers.servo import DriverSettings, ServoSettings, TorqueServo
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
    r.emu.servo(4).poke("Model Number", 1020)
    with pytest.raises(UnsupportedServo, match=r"^servo ID 4 is model number 1020"):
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
    assert cmd.goal_pwm == round(duty * 885) == r.emu.servo(1).register("Goal PWM")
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


def test_a_late_reply_standing_in_for_the_torque_on_read_back_is_read_again(rig: RigFactory) -> None:
    """The reply to enable's Bus Watchdog check (1 byte: 5) is held until the READ of Torque Enable (1 byte)
    goes out, and lands ahead of that one's own reply: the read-back sees 5, not 1, and must ask again."""
    r = _configured(rig)
    receive = r.emu.receive
    step = {"n": 0}

    def tap(data: bytes, baud: int, t: float | None = None) -> None:
        b = bytes(data)
        reading = len(b) == 14 and b[7] == 0x02
        addr = b[8] | b[9] << 8 if reading else -1
        if addr == 98 and step["n"] == 0:
            step["n"] = 1
            r.emu.faults.delay_next(1, 1e-4, late="next_request")
        elif addr == 64 and step["n"] == 1:
            step["n"] = 2
            r.clock.advance(1e-3)  # the held reply is due now
        receive(data, baud, t)

    r.emu.receive = tap
    r.servo.enable()
    assert step["n"] == 2 and r.servo.enabled
    assert r.emu.servo(1).register("Torque Enable") == 1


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
    assert cmd.goal_pwm == round(0.3 / (1.5 / 9.5 * 12.0) * 885)
