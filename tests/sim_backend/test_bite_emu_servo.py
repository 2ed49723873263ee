"""The emulated servo's control modes and register writes, through the real dynamixel_sdk (issue 28).

Each test drives the emulator with SDK packets and checks what the firmware puts on the bridge (the duty,
`true_state()`) or reports (registers) against numbers written here from the e-manual: Protocol 1.0
"Torque Limit (34)" caps the output at its share of the full PWM, 885 steps (MX-28 1.0: 1023 = 100 %);
"Goal PWM (100)" is the duty itself in PWM Control Mode; "Bus Watchdog (98)" stops the output and holds
-1 until 0 is written; "Drive Mode (10)" bit 0 reverses position and output; "Homing Offset (20)" is added
to Present Position; REBOOT brings the multi-turn count into 0..4095; "Shutdown (63)" latches every named
condition in "Hardware Error Status (70)", each kept until REBOOT; MX 1.0 "Alarm LED (17)" lights while a
named condition holds. Lock step, virtual time: each test runs well under a second.
"""

from __future__ import annotations

import math

import pytest
from dynamixel_sdk import COMM_SUCCESS

from sim_backend.firmware_models import firmware_model
from sim_backend.physics import InertiaLoad, PhysicsParams

PWM_FULL = 885
TICK = 2 * math.pi / 4096
# Protocol 2.0 (MX-28(2.0) / X series) addresses
DRIVE_MODE, OPERATING_MODE, HOMING_OFFSET, TEMP_LIMIT, MAX_VOLT = 10, 11, 20, 31, 32
SHUTDOWN, TORQUE_ENABLE, HW_ERROR, BUS_WATCHDOG = 63, 64, 70, 98
GOAL_PWM, GOAL_CURRENT, GOAL_VELOCITY, PRESENT_CURRENT, PRESENT_VELOCITY = 100, 102, 104, 126, 128
PRESENT_POSITION, PRESENT_VOLTAGE, PRESENT_TEMP = 132, 144, 146
# Protocol 1.0 (MX-28 1.0)
P1_MULTI_TURN_OFFSET, P1_MAX_VOLT, P1_ALARM_LED, P1_SHUTDOWN = 20, 13, 17, 18
P1_TORQUE_ENABLE, P1_GOAL_POSITION, P1_TORQUE_LIMIT, P1_PRESENT_POSITION = 24, 30, 34, 36
RANGE_ERROR = 4


def _s(v: int, bits: int) -> int:
    return v - (1 << bits) if v >= 1 << (bits - 1) else v


def _light(make_rig, protocol: int = 2, model: str | None = None):
    """A joint with no gravity (an inertia) so that only the firmware's output moves it."""
    kw = {"model": model} if model else {}
    motor = {"motor": firmware_model(model).motor} if model else {}
    return make_rig(protocol=protocol, plant=PhysicsParams(load=InertiaLoad(0.01), **motor), **kw)


def _ok(result) -> None:
    assert tuple(result) == (COMM_SUCCESS, 0)


def _read(r, addr: int, size: int) -> int:
    read = {1: r.ph.read1ByteTxRx, 2: r.ph.read2ByteTxRx, 4: r.ph.read4ByteTxRx}[size]
    value, result, _ = read(r.port, 1, addr)
    assert result == COMM_SUCCESS
    return _s(value, 8 * size)


@pytest.mark.parametrize("torque_limit", [1023, 512, 300])
def test_p1_torque_limit_caps_the_duty_at_its_share_of_the_full_pwm(make_rig, torque_limit: int) -> None:
    """MX-28 1.0: a large position error saturates the output at Torque Limit x 885 // 1023 PWM steps."""
    r = _light(make_rig, protocol=1)
    _ok(r.ph.write2ByteTxRx(r.port, 1, P1_TORQUE_LIMIT, torque_limit))
    _ok(r.ph.write2ByteTxRx(r.port, 1, P1_GOAL_POSITION, 1500))  # from 0: 1500 ticks away
    _ok(r.ph.write1ByteTxRx(r.port, 1, P1_TORQUE_ENABLE, 1))
    r.run(0.003)
    truth = r.bus.servo(1).true_state()
    assert truth.duty == pytest.approx((torque_limit * 885 // 1023) / PWM_FULL, abs=1e-12)
    assert not truth.bridge_open


@pytest.mark.parametrize("goal_pwm", [300, -300, 885])
def test_p2_the_duty_follows_goal_pwm_and_its_limit(make_rig, goal_pwm: int) -> None:
    """Position mode with Goal PWM as the output limit, and PWM mode (16) with Goal PWM as the duty."""
    r = _light(make_rig)
    _ok(r.ph.write4ByteTxRx(r.port, 1, 116, 1500))  # Goal Position, 1500 ticks away
    _ok(r.ph.write2ByteTxRx(r.port, 1, GOAL_PWM, goal_pwm & 0xFFFF))
    _ok(r.ph.write1ByteTxRx(r.port, 1, TORQUE_ENABLE, 1))
    r.run(0.003)
    truth = r.bus.servo(1).true_state()
    assert truth.duty == pytest.approx(abs(goal_pwm) / PWM_FULL, abs=1e-12)  # saturated at |Goal PWM|
    _ok(r.ph.write1ByteTxRx(r.port, 1, TORQUE_ENABLE, 0))
    _ok(r.ph.write1ByteTxRx(r.port, 1, OPERATING_MODE, 16))
    _ok(r.ph.write2ByteTxRx(r.port, 1, GOAL_PWM, goal_pwm & 0xFFFF))
    _ok(r.ph.write1ByteTxRx(r.port, 1, TORQUE_ENABLE, 1))
    r.run(0.02)
    truth = r.bus.servo(1).true_state()
    assert truth.duty == pytest.approx(goal_pwm / PWM_FULL, abs=1e-12) and not truth.bridge_open
    assert math.copysign(1, truth.omega) == math.copysign(1, goal_pwm) and abs(truth.omega) > 0.05


def test_p2_drive_mode_reverse_turns_the_pwm_output_around(make_rig) -> None:
    r = _light(make_rig)
    _ok(r.ph.write1ByteTxRx(r.port, 1, DRIVE_MODE, 1))
    _ok(r.ph.write1ByteTxRx(r.port, 1, OPERATING_MODE, 16))
    _ok(r.ph.write2ByteTxRx(r.port, 1, GOAL_PWM, 300))
    _ok(r.ph.write1ByteTxRx(r.port, 1, TORQUE_ENABLE, 1))
    r.run(0.05)
    truth = r.bus.servo(1).true_state()
    assert truth.duty == pytest.approx(-300 / PWM_FULL, abs=1e-12) and truth.omega < -0.05
    assert _s(_read(r, PRESENT_VELOCITY, 4), 32) > 0  # reported in the reversed frame: positive


@pytest.mark.parametrize("mode,goal_addr,goal", [(1, GOAL_VELOCITY, 200), (16, GOAL_PWM, 300)])
def test_p2_an_expired_bus_watchdog_stops_the_output(make_rig, mode: int, goal_addr: int, goal: int) -> None:
    """Velocity mode (the per-step loop) and PWM mode (the held duty): 100 ms without a packet stops the
    output (duty 0: the joint brakes to rest), the register reads -1, a non-zero write keeps it -1 and the
    goals answer Data Range Error until 0 is written."""
    r = _light(make_rig)
    _ok(r.ph.write1ByteTxRx(r.port, 1, OPERATING_MODE, mode))
    _ok(r.ph.write1ByteTxRx(r.port, 1, TORQUE_ENABLE, 1))
    _ok(r.ph.write1ByteTxRx(r.port, 1, BUS_WATCHDOG, 5))  # 5 x 20 ms
    _ok(
        r.ph.write4ByteTxRx(r.port, 1, goal_addr, goal)
        if mode == 1
        else r.ph.write2ByteTxRx(r.port, 1, goal_addr, goal)
    )
    r.run(0.08)
    moving = r.bus.servo(1).true_state()
    assert moving.omega > 0.5 and not moving.watchdog_tripped
    r.run(0.6)
    truth = r.bus.servo(1).true_state()
    assert truth.watchdog_tripped and truth.duty == 0.0 and not truth.bridge_open
    assert abs(truth.omega) < 0.05 * moving.omega
    assert _read(r, BUS_WATCHDOG, 1) == -1
    _ok(r.ph.write1ByteTxRx(r.port, 1, BUS_WATCHDOG, 10))
    assert _read(r, BUS_WATCHDOG, 1) == -1
    assert r.ph.write2ByteTxRx(r.port, 1, GOAL_PWM, 100) == (COMM_SUCCESS, RANGE_ERROR)
    _ok(r.ph.write1ByteTxRx(r.port, 1, BUS_WATCHDOG, 0))
    assert _read(r, BUS_WATCHDOG, 1) == 0
    _ok(r.ph.write2ByteTxRx(r.port, 1, GOAL_PWM, 100))


def _at_ticks(r, ticks: float) -> None:
    r.bus.servo(1).physics.set_state(ticks * TICK, 0.0)


def test_p2_reboot_and_drive_mode_bring_the_turn_count_into_one_turn(make_rig) -> None:
    """At 8193.2 ticks (two turns and one tick): Present Position reads 8193 before REBOOT, 1 after it,
    4095 (= -8193 mod 4096) once Drive Mode reverses it, and Homing Offset 100 adds 100."""
    r = _light(make_rig)
    _at_ticks(r, 8193.2)
    assert _read(r, PRESENT_POSITION, 4) == 8193
    assert r.ph.reboot(r.port, 1)[0] == COMM_SUCCESS
    assert _read(r, PRESENT_POSITION, 4) == 8193 % 4096
    _ok(r.ph.write1ByteTxRx(r.port, 1, DRIVE_MODE, 1))
    assert _read(r, PRESENT_POSITION, 4) == (-8193) % 4096
    _ok(r.ph.write1ByteTxRx(r.port, 1, DRIVE_MODE, 0))
    assert _read(r, PRESENT_POSITION, 4) == 8193 % 4096
    _ok(r.ph.write4ByteTxRx(r.port, 1, HOMING_OFFSET, 100))
    assert _read(r, PRESENT_POSITION, 4) == 8193 % 4096 + 100


def test_p1_joint_mode_holds_a_goal_read_from_present_position_past_a_turn(make_rig) -> None:
    """MX-28 1.0 joint mode: with Multi Turn Offset 20000 at 3000 ticks the position is 23000, which the
    joint mode reads (and compares) as 23000 mod 4096 = 2520; holding that goal does not move the joint."""
    r = _light(make_rig, protocol=1)
    _at_ticks(r, 3000.0)
    _ok(r.ph.write2ByteTxRx(r.port, 1, P1_MULTI_TURN_OFFSET, 20000))
    present = _read(r, P1_PRESENT_POSITION, 2) & 0xFFFF
    assert present == (3000 + 20000) % 4096
    _ok(r.ph.write2ByteTxRx(r.port, 1, P1_GOAL_POSITION, present))
    _ok(r.ph.write1ByteTxRx(r.port, 1, P1_TORQUE_ENABLE, 1))
    r.run(0.2)
    truth = r.bus.servo(1).true_state()
    assert abs(truth.theta / TICK - 3000.0) < 3 and abs(truth.duty) < 0.05


def test_p2_every_condition_named_in_shutdown_latches_together_and_in_turn(make_rig) -> None:
    """Input voltage above Max Voltage Limit (bit 0) and temperature above Temperature Limit (bit 2)."""
    r = _light(make_rig)
    _ok(r.ph.write1ByteTxRx(r.port, 1, SHUTDOWN, 0x05))
    volts = _read(r, PRESENT_VOLTAGE, 2)
    temp = _read(r, PRESENT_TEMP, 1)
    _ok(r.ph.write2ByteTxRx(r.port, 1, MAX_VOLT, volts - 10))
    _ok(r.ph.write1ByteTxRx(r.port, 1, TEMP_LIMIT, temp - 5))
    r.run(0.01)
    assert _read(r, HW_ERROR, 1) == 0x05  # both at once
    # in turn: the voltage first; it then comes back into range; the temperature second
    r = _light(make_rig)
    _ok(r.ph.write1ByteTxRx(r.port, 1, SHUTDOWN, 0x05))
    _ok(r.ph.write2ByteTxRx(r.port, 1, MAX_VOLT, volts - 10))
    r.run(0.01)
    assert _read(r, HW_ERROR, 1) == 0x01
    r.ph.write2ByteTxRx(r.port, 1, MAX_VOLT, 160)
    r.run(0.01)
    r.ph.write1ByteTxRx(r.port, 1, TEMP_LIMIT, temp - 5)
    r.run(0.01)
    value, result, err = r.ph.read1ByteTxRx(r.port, 1, HW_ERROR)
    assert result == COMM_SUCCESS and value == 0x05 and err & 0x80  # kept until REBOOT: Alert bit


def test_p1_alarm_led_lights_while_a_named_condition_holds(make_rig) -> None:
    r = _light(make_rig, protocol=1)
    _ok(r.ph.write1ByteTxRx(r.port, 1, P1_SHUTDOWN, 0))  # report only: nothing latches
    _ok(r.ph.write1ByteTxRx(r.port, 1, P1_ALARM_LED, 0x01))
    r.run(0.01)
    assert not r.bus.servo(1).true_state().alarm_led  # no condition
    volts = _read(r, 42, 1)
    r.ph.write1ByteTxRx(r.port, 1, P1_MAX_VOLT, volts - 10)
    r.run(0.01)
    truth = r.bus.servo(1).true_state()
    assert truth.alarm_led and truth.hardware_error == 0
    # the error byte reports the condition (bit 0) whatever Alarm LED and Alarm Shutdown say
    assert r.ph.write1ByteTxRx(r.port, 1, P1_ALARM_LED, 0x04) == (COMM_SUCCESS, 0x01)  # overheating only
    r.run(0.01)
    assert not r.bus.servo(1).true_state().alarm_led
    assert r.ph.write1ByteTxRx(r.port, 1, P1_ALARM_LED, 0x01) == (COMM_SUCCESS, 0x01)
    r.ph.write1ByteTxRx(r.port, 1, P1_MAX_VOLT, 160)
    r.run(0.01)
    assert not r.bus.servo(1).true_state().alarm_led  # the condition is gone


def test_the_true_state_is_what_the_registers_report(make_rig) -> None:
    """XM430 in current mode: time, current, voltage, temperature, mode and Goal PWM of `true_state()`
    against the Present registers read through the SDK (each to its register's resolution)."""
    r = _light(make_rig, model="XM430-W350")
    unit = 2.69e-3
    _ok(r.ph.write1ByteTxRx(r.port, 1, OPERATING_MODE, 0))
    _ok(r.ph.write2ByteTxRx(r.port, 1, GOAL_PWM, 700))
    _ok(r.ph.write2ByteTxRx(r.port, 1, GOAL_CURRENT, 80))
    _ok(r.ph.write1ByteTxRx(r.port, 1, TORQUE_ENABLE, 1))
    r.run(0.05)
    current = _read(r, PRESENT_CURRENT, 2) * unit
    volts = _read(r, PRESENT_VOLTAGE, 2) / 10
    temp = _read(r, PRESENT_TEMP, 1)
    mode, goal_pwm = _read(r, OPERATING_MODE, 1), _read(r, GOAL_PWM, 2)
    truth = r.bus.servo(1).true_state()
    assert truth.t == pytest.approx(r.clock.now(), abs=1e-9)
    assert truth.current == pytest.approx(current, abs=unit) and truth.current == pytest.approx(
        80 * unit, rel=0.05
    )
    assert truth.voltage == pytest.approx(volts, abs=0.1)
    assert truth.temperature == pytest.approx(temp, abs=1.0)
    assert (truth.operating_mode, truth.goal_pwm) == (mode, goal_pwm) == (0, 700)


def test_writing_operating_mode_sets_goal_current_to_current_limit(make_rig) -> None:
    """As Goal PWM goes to PWM Limit on every Operating Mode write (module docstring), Goal Current goes to
    Current Limit (the emulator's stated assumption, by analogy)."""
    r = _light(make_rig, model="XM430-W350")
    _ok(r.ph.write2ByteTxRx(r.port, 1, 38, 1000))  # Current Limit
    _ok(r.ph.write1ByteTxRx(r.port, 1, OPERATING_MODE, 0))
    _ok(r.ph.write2ByteTxRx(r.port, 1, GOAL_CURRENT, 50))
    assert _read(r, GOAL_CURRENT, 2) == 50
    _ok(r.ph.write1ByteTxRx(r.port, 1, OPERATING_MODE, 0))
    assert _read(r, GOAL_CURRENT, 2) == 1000


def test_xm430_velocity_mode_runs_at_goal_velocity_not_on_the_current_loop(make_rig) -> None:
    """Velocity mode on a current-sensing model: the speed settles at Goal Velocity x 0.229 rpm."""
    r = _light(make_rig, model="XM430-W350")
    _ok(r.ph.write1ByteTxRx(r.port, 1, OPERATING_MODE, 1))
    _ok(r.ph.write1ByteTxRx(r.port, 1, TORQUE_ENABLE, 1))
    _ok(r.ph.write4ByteTxRx(r.port, 1, GOAL_VELOCITY, 100))
    r.run(0.5)
    omega = 100 * 0.229 * 2 * math.pi / 60
    assert r.bus.servo(1).true_state().omega == pytest.approx(omega, rel=0.1)


def test_a_stalled_joint_at_a_small_goal_current_is_no_overload(make_rig) -> None:
    """Overload (bit 5) is a demand at or above 80 % held on a stalled joint; 10 % of the Current Limit on a
    joint held by friction runs 2.5 s without it."""
    from sim_backend.plant import FrictionParams

    fm = firmware_model("XL330-M288")
    stuck = FrictionParams(coulomb=1.0, viscous=0.0, smoothing_velocity=0.02)
    r = make_rig(
        model="XL330-M288", plant=PhysicsParams(motor=fm.motor, load=InertiaLoad(0.01), friction=stuck)
    )
    _ok(r.ph.write1ByteTxRx(r.port, 1, OPERATING_MODE, 0))
    _ok(r.ph.write2ByteTxRx(r.port, 1, GOAL_CURRENT, 175))
    _ok(r.ph.write1ByteTxRx(r.port, 1, TORQUE_ENABLE, 1))
    r.run(2.5)
    truth = r.bus.servo(1).true_state()
    assert truth.hardware_error == 0 and truth.torque_enable and abs(truth.omega) < 0.05


def test_poke_sets_a_register_the_firmware_uses_and_eeprom_keeps_it(make_rig) -> None:
    """`poke` (tools, configuration): Homing Offset at once in Present Position; PWM Limit kept over REBOOT,
    where Goal PWM starts at it (e-manual "Goal PWM(100)": initialised to PWM Limit)."""
    r = _light(make_rig)
    servo = r.bus.servo(1)
    servo.poke("Homing Offset", 100)
    assert _read(r, PRESENT_POSITION, 4) == 100
    servo.poke("PWM Limit", 500)
    assert r.ph.reboot(r.port, 1)[0] == COMM_SUCCESS
    assert (_read(r, 36, 2), _read(r, GOAL_PWM, 2), _read(r, HOMING_OFFSET, 4)) == (500, 500, 100)


def test_torque_off_opens_the_bridge_at_once_and_stays_open(make_rig) -> None:
    """Torque Enable 0: no duty on the bridge from that packet on (e-manual "Torque Enable(64)")."""
    r = _light(make_rig)
    _ok(r.ph.write1ByteTxRx(r.port, 1, OPERATING_MODE, 16))
    _ok(r.ph.write2ByteTxRx(r.port, 1, GOAL_PWM, 400))
    _ok(r.ph.write1ByteTxRx(r.port, 1, TORQUE_ENABLE, 1))
    r.run(0.02)
    _ok(r.ph.write1ByteTxRx(r.port, 1, TORQUE_ENABLE, 0))
    now = r.bus.servo(1).true_state()
    assert now.duty == 0.0 and now.bridge_open
    r.run(0.02)
    later = r.bus.servo(1).true_state()
    assert later.duty == 0.0 and later.bridge_open


def test_pwm_mode_accelerates_in_proportion_to_goal_pwm(make_rig) -> None:
    """From rest, 20 ms of Goal PWM 300 and of 885: the drive torque k_t d V / R scales with the duty d, so
    the speed reached by the 300 run is about 300/885 of the full-duty run's (less: Coulomb friction takes
    the same share off both)."""
    speeds = []
    for goal in (300, 885):
        r = _light(make_rig)
        _ok(r.ph.write1ByteTxRx(r.port, 1, OPERATING_MODE, 16))
        _ok(r.ph.write2ByteTxRx(r.port, 1, GOAL_PWM, goal))
        _ok(r.ph.write1ByteTxRx(r.port, 1, TORQUE_ENABLE, 1))
        r.run(0.02)
        speeds.append(r.bus.servo(1).true_state().omega)
    assert 0.2 < speeds[0] / speeds[1] < 300 / 885 + 0.02


def test_overload_latches_after_two_seconds_of_stall_not_before(make_rig) -> None:
    """FirmwareParams: a demand >= 80 % on a joint below 0.05 rad/s for more than overload_time = 2 s (the
    count starts at the stall, from 0, also after a held low demand). XL330 at its Current Limit against
    1 N m of friction."""
    from sim_backend.plant import FrictionParams

    fm = firmware_model("XL330-M288")
    stuck = FrictionParams(coulomb=1.0, viscous=0.0, smoothing_velocity=0.02)
    plant = PhysicsParams(motor=fm.motor, load=InertiaLoad(0.01), friction=stuck)
    r = make_rig(model="XL330-M288", plant=plant)
    r.run(0.05)  # torque off first: nothing counts while the bridge is open
    _ok(r.ph.write1ByteTxRx(r.port, 1, OPERATING_MODE, 0))
    _ok(r.ph.write2ByteTxRx(r.port, 1, GOAL_CURRENT, 175))
    _ok(r.ph.write1ByteTxRx(r.port, 1, TORQUE_ENABLE, 1))
    r.run(0.1)  # 10 % of the limit: held, but no overload demand; the count stays at 0
    _ok(r.ph.write2ByteTxRx(r.port, 1, GOAL_CURRENT, 1750))
    r.run(1.8)
    assert r.bus.servo(1).true_state().hardware_error == 0  # 1.8 s of stall: not yet
    r.run(0.3)
    assert r.bus.servo(1).true_state().hardware_error == 0x20


def test_p1_torque_limit_above_zero_recovers_a_shutdown_but_zero_does_not(make_rig) -> None:
    """MX 1.0: a condition named in Alarm Shutdown sets Torque Limit 0 and keeps its error bit after the
    condition is gone, until a non-zero Torque Limit is written (the 1.0 recovery); writing 0 recovers
    nothing, writing 1 does."""
    r = _light(make_rig, protocol=1)
    _ok(r.ph.write1ByteTxRx(r.port, 1, P1_SHUTDOWN, 0x01))
    volts = _read(r, 42, 1)
    r.ph.write1ByteTxRx(r.port, 1, P1_MAX_VOLT, volts - 10)
    r.run(0.01)
    r.ph.write1ByteTxRx(r.port, 1, P1_MAX_VOLT, 160)
    r.run(0.01)
    assert _read(r, P1_TORQUE_LIMIT, 2) == 0
    assert r.ph.write2ByteTxRx(r.port, 1, P1_TORQUE_LIMIT, 0) == (COMM_SUCCESS, 0x01)  # latched
    assert r.ph.write2ByteTxRx(r.port, 1, P1_TORQUE_LIMIT, 0) == (COMM_SUCCESS, 0x01)  # still
    assert r.ph.write2ByteTxRx(r.port, 1, P1_TORQUE_LIMIT, 1) == (COMM_SUCCESS, 0)  # this one clears
    assert r.ph.ping(r.port, 1)[1:] == (COMM_SUCCESS, 0)


def test_a_2_0_servo_switched_to_protocol_1_reports_its_latched_errors_only(make_rig) -> None:
    """Protocol Type (13) = 1: the MX-28(2.0) answers Protocol 1.0 packets; its error byte carries the
    latched Hardware Error Status bits (here the input voltage, bit 0, named in Shutdown), not a condition
    Shutdown does not name (the temperature over its limit, bit 2), and no 2.0 Alert bit (0x80)."""
    from dynamixel_sdk import PacketHandler

    r = _light(make_rig)
    _ok(r.ph.write1ByteTxRx(r.port, 1, SHUTDOWN, 0x01))
    volts, temp = _read(r, PRESENT_VOLTAGE, 2), _read(r, PRESENT_TEMP, 1)
    _ok(r.ph.write2ByteTxRx(r.port, 1, MAX_VOLT, volts - 10))
    _ok(r.ph.write1ByteTxRx(r.port, 1, TEMP_LIMIT, temp - 5))
    r.run(0.01)
    assert _read(r, HW_ERROR, 1) == 0x01
    r.ph.write1ByteTxRx(r.port, 1, 13, 1)  # Protocol Type: 1.0 from the next packet on
    p1 = PacketHandler(1.0)
    _, result, error = p1.ping(r.port, 1)
    assert result == COMM_SUCCESS and error == 0x01


@pytest.mark.parametrize(("option", "baud_after"), [(0x01, 57600), (0x02, 1_000_000)])
def test_factory_reset_with_0x02_keeps_the_baud_rate(make_rig, option: int, baud_after: int) -> None:
    """e-manual "Factory Reset": 0x01 resets all but ID, 0x02 all but ID and Baud Rate."""
    r = _light(make_rig)
    _ok(r.ph.write2ByteTxRx(r.port, 1, 36, 600))  # PWM Limit
    _ok(r.ph.write1ByteTxRx(r.port, 1, 8, 3))  # Baud Rate 1 Mbps
    assert r.port.setBaudRate(1_000_000)
    r.ph.factoryReset(r.port, 1, option)
    servo = r.bus.servo(1)
    assert (servo.baud, servo.register("PWM Limit")) == (baud_after, 885)


def test_a_servo_just_built_drives_nothing_and_bad_arguments_are_refused() -> None:
    """A new EmulatedServo (Protocol 2.0 by default, the MX-28(2.0) firmware parameters) has its bridge
    open and no duty before any time passes; a protocol, model or baud rate it cannot have is a
    ValueError that says which."""
    from hil.clock import VirtualClock
    from sim_backend.physics import ServoPhysics
    from sim_backend.servo import EmulatedServo, FirmwareParams

    clock = VirtualClock()
    servo = EmulatedServo(1, ServoPhysics(PhysicsParams()), clock)
    truth = servo.true_state()
    assert (servo.protocol, servo.fw, truth.duty, truth.bridge_open) == (2, FirmwareParams(), 0.0, True)
    with pytest.raises(ValueError, match="protocol must be 1 or 2, got 3"):
        EmulatedServo(1, ServoPhysics(PhysicsParams()), clock, protocol=3)
    with pytest.raises(ValueError, match=r"XM430-W350 speaks Protocol 2.0 only .*use protocol 2"):
        EmulatedServo(1, ServoPhysics(PhysicsParams()), clock, protocol=1, model=firmware_model("XM430-W350"))
    with pytest.raises(ValueError, match="baud 12345 is not a Baud Rate the MX-28"):
        EmulatedServo(1, ServoPhysics(PhysicsParams()), clock, baud=12345)
