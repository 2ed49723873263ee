"""ServoSettings.restore_mode (drivers/operating_mode.py): the Operating Mode found at the first configure
is written back on close, only with Torque Enable read back 0 (the e-manual writes EEPROM with torque off
only); without the setting (`run`) the mode the driver set stays."""

from __future__ import annotations

import pytest

from drivers.dynamixel import Bus
from drivers.servo import DriverSettings, ServoSettings, TorqueServo
from hil.clock import VirtualClock
from sim_backend import EmulatedPortHandler, EmulatorConfig, build_bus

CURRENT, POSITION, PWM = 0, 3, 16  # Operating Mode (11), XM430-W350 e-manual


def _servo(restore: bool, found: int):
    clock = VirtualClock()
    emu = build_bus(EmulatorConfig(ids=(1,), baud=1_000_000, model="XM430-W350"), clock, wire_timing=False)
    emu.servo(1).poke("Operating Mode", found)
    bus = Bus.open(EmulatedPortHandler(emu), 1_000_000, 2)
    settings = ServoSettings(id=1, model="XM430-W350", actuation="pwm", restore_mode=restore)
    return clock, emu, TorqueServo(bus, [settings], clock=clock, settings=DriverSettings(watchdog_s=0.1))


@pytest.mark.parametrize("found", [CURRENT, POSITION])
def test_the_mode_found_is_back_after_close_and_pwm_while_driving(found: int) -> None:
    clock, emu, servo = _servo(True, found)
    servo.configure()
    servo.enable()
    clock.advance(1e-3)
    servo.write_duty([0.1])
    assert emu.servo(1).register("Operating Mode") == PWM
    servo.safe_stop()
    servo.configure()  # identify configures again between experiments: the first mode found is kept
    servo.close()
    assert emu.servo(1).register("Operating Mode") == found
    assert emu.servo(1).register("Torque Enable") == 0
    assert not [n for n in servo.stop_log if "Operating Mode" in n]


def test_without_restore_mode_the_driver_s_mode_stays() -> None:
    _clock, emu, servo = _servo(False, CURRENT)
    servo.configure()
    servo.close()
    assert emu.servo(1).register("Operating Mode") == PWM


def test_torque_not_off_keeps_pwm_mode_and_says_so() -> None:
    _clock, emu, servo = _servo(True, CURRENT)
    servo.configure()
    emu.servo(1).poke("Torque Enable", 1)  # something else switched it on after the driver's stop
    servo.close()
    assert emu.servo(1).register("Operating Mode") == PWM  # EEPROM not touched with torque on
    assert any("torque not off: Operating Mode left at 16" in n for n in servo.stop_log)
