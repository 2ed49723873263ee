"""Reading an MX-28 with the Protocol 1.0 firmware (model 29) through dynamixel_sdk against the emulator.

e-manual MX-28 (Protocol 1.0) control table: Present Position 36 (0..4095, 0.088 deg), Present Speed 38
(0.114 rpm per unit, bit 10 set = CW, i.e. negative), Present Load 40 (about 0.1 % per unit, bit 10 =
CW), Present Voltage 42 (0.1 V), Present Temperature 43 (deg C); status packet error byte: bit 0 input
voltage, 2 overheating, 5 overload (the alarms that stop the servo). The joint is spun in wheel mode
(CW/CCW Angle Limit 0) with the test's own writes: the driver does not command a 1.0 servo.
"""

from __future__ import annotations

import math

import pytest

from drivers.errors import CommTimeout, HardwareError
from drivers.servo import DriverSettings
from tests.drivers.conftest import Rig, RigFactory


def _spinning(rig: RigFactory, tolerance: int = 3) -> Rig:
    r = rig(protocol=1, settings=DriverSettings(failure_tolerance=tolerance))
    for name, value in (("cw_angle_limit", 0), ("ccw_angle_limit", 0), ("torque_enable", 1)):
        r.bus.write_register(1, name, value)
    r.bus.write_register(1, "moving_speed", -400)  # CW
    for _ in range(200):
        r.clock.advance(1e-3)
        r.servo.read_all()
    return r


def _signed10(raw: int) -> int:
    return -(raw & 0x3FF) if raw & 0x400 else raw & 0x3FF


def test_a_protocol_1_state_is_its_control_table_in_si_units(rig: RigFactory) -> None:
    r = _spinning(rig)
    r.clock.advance(1e-3)
    st = r.servo.read_all()[0]
    emu = r.emu.servo(1)
    speed, load = emu.register("Present Speed"), emu.register("Present Load")
    assert speed & 0x400 and load & 0x400  # turning CW, against its friction
    assert st.theta == emu.register("Present Position") * 2 * math.pi / 4096
    assert st.dtheta == pytest.approx(_signed10(speed) * 0.114 * 2 * math.pi / 60, rel=1e-12)
    assert st.load == pytest.approx(_signed10(load) * 0.001, rel=1e-12)
    assert st.voltage == pytest.approx(emu.register("Present Voltage") * 0.1, rel=1e-12)
    assert st.temperature == emu.register("Present Temperature")
    assert st.duty == 0.0 and st.hardware_error == 0 and not st.stale
    assert st.t == r.clock.now()


@pytest.mark.parametrize(
    ("bits", "reason"), [(0x01, "input voltage"), (0x04, "overheat"), (0x20, "overload")]
)
def test_a_protocol_1_alarm_bit_is_a_hardware_error(rig: RigFactory, bits: int, reason: str) -> None:
    r = _spinning(rig)
    r.emu.faults.raise_hardware_error(1, bits)
    r.clock.advance(1e-3)
    with pytest.raises(HardwareError, match=rf"^servo ID 1 hardware error: [^:]*{reason}") as info:
        r.servo.read_all()
    assert info.value.bits & bits
    # Protocol 1.0 has no REBOOT instruction: the fix offered is a power cycle
    assert "power-cycle" in str(info.value) and "reboot" not in str(info.value)


def test_a_protocol_1_status_bit_that_is_no_alarm_is_reported_in_the_state(rig: RigFactory) -> None:
    r = _spinning(rig)
    faults = r.emu.faults
    on_reply = faults.on_reply

    def flag(servo_id: int, data: bytes) -> object:
        # e-manual 1.0 Status Packet: FF FF ID LEN ERROR PARAMS CHECKSUM, checksum = ~(ID + .. + last)
        faults.on_reply = on_reply
        body = bytearray(data[:-1])
        body[4] |= 0x02  # bit 1: Angle Limit Error
        return on_reply(servo_id, bytes(body) + bytes([~sum(body[2:]) & 0xFF]))

    faults.on_reply = flag
    r.clock.advance(1e-3)
    st = r.servo.read_all()[0]
    assert st.hardware_error == 0x02 and not st.stale
    assert r.emu.servo(1).register("Torque Enable") == 1  # not an alarm: nothing stopped


def test_protocol_1_lost_replies_are_stale_reads_counted_consecutively(rig: RigFactory) -> None:
    r = _spinning(rig, tolerance=1)
    good = r.servo.read_all()[0]
    for _ in range(3):  # lost, good, lost, good ...: never two in a row, never fatal
        r.emu.faults.drop_next(1)
        r.clock.advance(1e-3)
        held = r.servo.read_all()[0]
        assert held.stale and held.t == good.t
        r.clock.advance(1e-3)
        good = r.servo.read_all()[0]
        assert not good.stale
    r.emu.faults.drop_next(2)
    r.clock.advance(1e-3)
    assert r.servo.read_all()[0].stale
    r.clock.advance(1e-3)
    with pytest.raises(CommTimeout) as info:
        r.servo.read_all()
    assert "2 consecutive failed cycles, tolerance 1" in str(info.value)
    assert "servo ID 1 to READ state" in str(info.value.__cause__)
    assert not r.emu.servo(1).register("Torque Enable")  # the safe stop reached it
