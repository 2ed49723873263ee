"""End to end through the real dynamixel_sdk against the in-process emulator (virtual time, lock step)."""

from __future__ import annotations

import math

import pytest

from drivers.dynamixel import Bus
from drivers.errors import (
    CommTimeout,
    CorruptReply,
    FirmwareUnsupported,
    HardwareError,
    ServoReset,
    UnsupportedServo,
    WatchdogTripped,
)
from drivers.motor_model import MotorModel
from drivers.scan import scan
from drivers.servo import DriverSettings, ServoSettings
from tests.drivers.conftest import RigFactory

RAD_PER_TICK = 2 * math.pi / 4096
RAD_S_PER_LSB = 0.229 * 2 * math.pi / 60


# ---------------------------------------------------------------- scan


@pytest.mark.parametrize(
    ("protocol", "baud", "ids"),
    [
        (2, 57600, (1,)),
        (2, 1_000_000, (1, 2, 5)),
        (2, 4_500_000, (3,)),  # not in the SDK's baud whitelist
        (1, 1_000_000, (1,)),  # 1.0 at 57600 is 57143 bps (code 34): the emulator wants an exact match
        (1, 2_000_000, (2, 4)),
    ],
)
def test_scan_finds_every_servo_and_only_them(
    rig: RigFactory, protocol: int, baud: int, ids: tuple[int, ...]
) -> None:
    r = rig(ids=ids, baud=baud, protocol=protocol, torque_servo=False)
    found = scan(
        r.port, baudrates=(4_500_000, 2_000_000, 1_000_000, 57600), protocols=(2, 1), ids=range(0, 8)
    ).found
    model = 30 if protocol == 2 else 29
    assert [(f.servo_id, f.model_number, f.protocol, f.baudrate) for f in found] == [
        (i, model, protocol, baud) for i in ids
    ]
    assert all(f.firmware is not None for f in found)


# ---------------------------------------------------------------- configuration


def test_configure_sets_every_register_and_leaves_torque_off(rig: RigFactory) -> None:
    r = rig(servos=[ServoSettings(id=1, pwm_limit=0.8)], settings=DriverSettings(watchdog_s=0.1))
    emu = r.emu.servo(1)
    assert emu.register("Return Delay Time") != 0 and emu.register("Operating Mode") != 16  # factory state
    r.servo.configure()
    expected = {
        "Return Delay Time": 0,
        "Operating Mode": 16,
        "PWM Limit": round(0.8 * 885),
        "Status Return Level": 1,
        "Goal PWM": 0,
        "Bus Watchdog": 5,  # 100 ms / 20 ms
        "Torque Enable": 0,
    }
    assert {name: emu.register(name) for name in expected} == expected
    r.servo.enable()
    truth = emu.true_state()
    assert truth.torque_enable and truth.goal_pwm == 0 and truth.duty == 0.0


def test_eeprom_values_already_right_are_not_rewritten(rig: RigFactory) -> None:
    r = rig(servos=[ServoSettings(id=1, pwm_limit=0.8)])  # all three EEPROM values differ from the factory's
    r.servo.configure()
    first = r.emu.counters.received["WRITE"]
    r.emu.counters.reset()
    r.servo.configure()
    second = r.emu.counters.received["WRITE"]
    assert first - second == 3  # Return Delay Time, Operating Mode, PWM Limit skipped the second time


def test_enable_never_applies_the_pwm_limit_left_by_the_mode_switch(rig: RigFactory) -> None:
    # Switching to PWM mode sets Goal PWM to PWM Limit (full duty): torque must come on at zero duty.
    r = rig()
    r.servo.configure()
    r.servo.enable()
    state = r.servo.read_all()[0]
    assert state.duty == 0.0 and r.emu.servo(1).register("Goal PWM") == 0


def test_protocol_1_firmware_reads_but_refuses_torque_control(rig: RigFactory) -> None:
    r = rig(protocol=1, baud=1_000_000)
    r.clock.advance(0.001)
    state = r.servo.read_all()[0]
    truth = r.emu.servo(1).true_state()
    assert state.voltage == pytest.approx(truth.voltage, abs=0.1)
    assert state.theta == pytest.approx(truth.theta % (2 * math.pi), abs=RAD_PER_TICK)
    with pytest.raises(FirmwareUnsupported, match=r"DYNAMIXEL Wizard 2\.0"):
        r.servo.configure()
    with pytest.raises(FirmwareUnsupported):
        r.servo.command_torques((0.1,))[0]


def test_an_unknown_model_is_refused_with_its_number_and_name(rig: RigFactory) -> None:
    r = rig()
    r.emu.servo(1).poke("Model Number", 12)
    with pytest.raises(UnsupportedServo, match=r"model number 12 \(AX-12A\)"):
        r.servo.configure()


# ---------------------------------------------------------------- the cycle


def test_torque_command_yields_the_pwm_the_motor_model_predicts(rig: RigFactory) -> None:
    motor = MotorModel(k_t=1.7, R=9.0, friction_coulomb=0.02, friction_viscous=0.004)
    r = rig(servos=[ServoSettings(id=1, pwm_limit=0.9, motor=motor)])
    r.servo.configure()
    r.servo.enable()
    emu = r.emu.servo(1)
    for tau in (0.0, 0.4, -0.7, 1.2, -2.4, 3.0):
        r.clock.advance(1e-3)
        state = r.servo.read_all()[0]
        cmd = r.servo.command_torques((tau,))[0]
        # the motor equation written out (drivers/motor_model.py docstring), not MotorModel: k_t 1.7,
        # k_e 2.08 (default), R 9.0, Coulomb 0.02 (full beyond 0.05 rad/s, linear inside), viscous 0.004
        w = state.dtheta
        coulomb = 0.02 * (w / 0.05 if abs(w) < 0.05 else (1.0 if w > 0 else -1.0))
        duty = (tau + coulomb + 0.004 * w + 1.7 * 2.08 / 9.0 * w) / (1.7 / 9.0 * state.voltage)
        clamped = max(-0.9, min(0.9, duty))
        assert cmd.telemetry_value("goal_pwm") == round(clamped * 885)
        assert emu.register("Goal PWM") == cmd.telemetry_value("goal_pwm")
        assert cmd.saturated == (abs(duty) > round(0.9 * 885) / 885)
        assert cmd.telemetry_value("duty") == pytest.approx(cmd.telemetry_value("goal_pwm") / 885)
    assert cmd.saturated and cmd.telemetry_value("goal_pwm") == round(0.9 * 885)


def test_state_is_in_si_units_and_sign_converted(rig: RigFactory) -> None:
    r = rig()
    r.servo.configure()
    r.servo.enable()
    states = r.cycles(300, tau=-0.8)  # spins the joint backwards: negative angle, velocity, duty
    state = states[-1]
    truth = r.emu.servo(1).true_state()
    assert state.theta < -0.1 and state.dtheta < -0.1 and state.duty < 0
    assert state.theta == pytest.approx(truth.theta, abs=2 * RAD_PER_TICK)
    assert state.dtheta == pytest.approx(truth.omega, abs=0.02 * abs(truth.omega) + 2 * RAD_S_PER_LSB)
    assert state.duty == pytest.approx(truth.duty, abs=1 / 885)
    assert state.voltage == pytest.approx(truth.voltage, abs=0.1)
    assert state.temperature == pytest.approx(truth.temperature, abs=1.0)
    assert state.t == pytest.approx(r.clock.now())


def test_one_round_trip_per_cycle_plus_the_unacknowledged_write(rig: RigFactory) -> None:
    r = rig()
    r.servo.configure()
    r.servo.enable()
    r.emu.counters.reset()
    r.cycles(250, tau=0.2)
    c = r.emu.counters
    assert dict(c.received) == {"READ": 250, "WRITE": 250}
    assert dict(c.sent) == {"READ": 250}  # the writes were not answered


def test_several_servos_cost_one_sync_read_and_one_sync_write(rig: RigFactory) -> None:
    motors = [MotorModel(), MotorModel(k_t=1.5)]
    r = rig(ids=(1, 2), servos=[ServoSettings(id=i, motor=m) for i, m in zip((1, 2), motors, strict=True)])
    r.servo.configure()
    r.servo.enable()
    r.emu.counters.reset()
    states = r.cycles(120, tau=(0.3, -0.3))
    c = r.emu.counters
    assert dict(c.received) == {"SYNC_READ": 120, "SYNC_WRITE": 120}
    assert dict(c.sent) == {"SYNC_READ": 240}
    s1, s2 = states[-1]
    assert s1.dtheta > 0 > s2.dtheta
    for sid, st in ((1, s1), (2, s2)):
        assert st.theta == pytest.approx(r.emu.servo(sid).true_state().theta, abs=0.02)
    # Each servo's command goes through its own motor model.
    cmds = r.servo.command_torques((0.3, 0.3))
    for cmd, motor, st in zip(cmds, motors, (s1, s2), strict=True):
        assert cmd.telemetry_value("goal_pwm") == round(
            885 * motor.duty_for_torque(0.3, st.dtheta, st.voltage)
        )
    assert [r.emu.servo(i).register("Goal PWM") for i in (1, 2)] == [
        c.telemetry_value("goal_pwm") for c in cmds
    ]


# ---------------------------------------------------------------- faults


def _armed(rig: RigFactory, tolerance: int = 3):  # type: ignore[no-untyped-def]
    r = rig(settings=DriverSettings(failure_tolerance=tolerance))
    r.servo.configure()
    r.servo.enable()
    r.cycles(5, tau=0.5)
    return r


def test_dropped_replies_within_tolerance_are_survived(rig: RigFactory) -> None:
    r = _armed(rig, tolerance=3)
    r.emu.faults.drop_next(3)
    stale = r.cycles(3, tau=0.5)
    assert all(s.stale for s in stale)
    fresh = r.cycles(1, tau=0.5)[0]
    assert not fresh.stale and fresh.t > stale[-1].t
    assert r.emu.servo(1).true_state().torque_enable
    assert r.port.is_using is False  # the SDK's busy flag was reset after each failure


def test_corrupt_replies_within_tolerance_are_survived(rig: RigFactory) -> None:
    r = _armed(rig, tolerance=2)
    r.emu.faults.corrupt_next(2)
    assert all(s.stale for s in r.cycles(2, tau=0.5))
    assert not r.cycles(1, tau=0.5)[0].stale


@pytest.mark.parametrize(("fault", "error"), [("drop_next", CommTimeout), ("corrupt_next", CorruptReply)])
def test_beyond_tolerance_a_clear_error_and_a_safe_stop(rig: RigFactory, fault: str, error: type) -> None:
    r = _armed(rig, tolerance=3)
    getattr(r.emu.faults, fault)(4)
    r.cycles(3, tau=0.5)
    with pytest.raises(error, match="4 consecutive failed cycles, tolerance 3; torque stopped"):
        r.cycles(1, tau=0.5)
    truth = r.emu.servo(1).true_state()
    assert truth.goal_pwm == 0 and not truth.torque_enable


def test_overload_is_reported_with_its_decoded_reason(rig: RigFactory) -> None:
    r = _armed(rig)
    r.emu.faults.raise_hardware_error(1, 0x20)
    with pytest.raises(HardwareError, match="servo ID 1 hardware error: overload") as info:
        r.cycles(1, tau=0.5)
    assert info.value.reasons == ("overload",)
    assert not r.emu.servo(1).true_state().torque_enable


def test_watchdog_trip_is_reported_at_once(rig: RigFactory) -> None:
    r = _armed(rig)
    r.clock.advance(0.25)  # the host stalls for 250 ms with torque on (watchdog 100 ms)
    with pytest.raises(WatchdogTripped, match="bus watchdog tripped") as info:
        r.cycles(1, tau=0.5)
    assert info.value.gap_s == pytest.approx(0.251, abs=1e-6)
    truth = r.emu.servo(1).true_state()
    # the safe stop that followed cleared the trip (Bus Watchdog := 0) so that Goal PWM 0 could land
    assert (
        not truth.watchdog_tripped and truth.goal_pwm == 0 and truth.duty == 0.0 and not truth.torque_enable
    )


def test_a_brown_out_while_armed_is_reported(rig: RigFactory) -> None:
    r = _armed(rig)
    r.emu.faults.brown_out(1)
    with pytest.raises(ServoReset, match="reset itself"):
        r.cycles(101, tau=0.5)  # seen by the next widened read (every 100 ms)


def test_safe_stop_never_raises_and_stops_what_it_can(rig: RigFactory) -> None:
    r = _armed(rig)
    r.emu.faults.close_port()
    t0 = r.clock.now()
    report = r.servo.safe_stop()  # the port is gone: every step fails, none raises
    assert not report.confirmed
    # issue 25 item 7: one line (not the same I/O error for every step of every try), and no retries
    # while nothing can reach the servo: the clock did not wait out the confirmation time
    (line,) = report.failures
    assert line.startswith("servo ID 1: the adapter is gone (port emu://bus0: writing failed")
    assert line.endswith("its Bus Watchdog stops the motor once the host is silent")
    assert r.clock.now() == t0
    assert r.emu.servo(1).true_state().torque_enable  # nothing reached the servo
    r.emu.faults.port_closed = False
    report = r.servo.safe_stop()
    assert report.confirmed and report.failures == ()
    truth = r.emu.servo(1).true_state()
    assert truth.goal_pwm == 0 and not truth.torque_enable


def test_a_reply_of_the_wrong_length_is_rejected(rig: RigFactory) -> None:
    # The TxOnly trap: with Status Return Level 2 a write's acknowledgement can be taken for the reply
    # to the next read. Receiving it where 12 data bytes are expected must fail, not return garbage.
    r = rig(torque_servo=False)
    bus: Bus = r.bus
    bus.write_register(1, "led", 1, ack=False)  # Status Return Level 2: the servo answers anyway
    with pytest.raises(CorruptReply, match="0 parameter bytes, expected 12"):
        bus.sync_read_receive(1, 12)
    assert r.port.is_using is False
