"""TorqueServo.write_duty: raw PWM duty through dynamixel_sdk to the emulated MX-28 (identification)."""

from __future__ import annotations

import math

import pytest

from drivers.errors import DriverError
from drivers.servo import ServoSettings

# e-manual MX-28(2.0) "Goal PWM (100)" / "PWM Limit (36)": 885 = 100 % duty, 0.113 % per unit.
FULL_SCALE = 885


def test_write_duty_sets_goal_pwm_in_emanual_units_and_drives_the_bridge(rig):
    r = rig(servos=[ServoSettings(id=1)])
    r.servo.configure()
    r.servo.enable()
    cmd = r.servo.write_duty([0.2])
    r.clock.advance(2e-3)
    emu = r.emu.servo(1)
    assert emu.register("Goal PWM") == round(0.2 * FULL_SCALE) == 177
    assert cmd.telemetry["goal_pwm"].tolist() == [177] and not cmd.saturated[0] and math.isnan(cmd.tau[0])
    truth = emu.true_state()
    assert not truth.bridge_open and truth.duty == pytest.approx(177 / FULL_SCALE)
    r.servo.write_duty([-0.05])
    assert emu.register("Goal PWM") == -round(0.05 * FULL_SCALE)


def test_write_duty_is_clamped_to_the_pwm_limit_the_servo_holds(rig):
    r = rig(servos=[ServoSettings(id=1, pwm_limit=0.3)])
    r.servo.configure()
    r.servo.enable()
    cmd = r.servo.write_duty([-0.9])
    emu = r.emu.servo(1)
    limit = emu.register("PWM Limit")
    assert limit == round(0.3 * FULL_SCALE)
    assert emu.register("Goal PWM") == -limit and cmd.saturated[0]


def test_write_duty_refuses_before_enable_and_non_finite_duties(rig):
    r = rig()
    r.servo.configure()
    with pytest.raises(DriverError):
        r.servo.write_duty([0.1])
    r.servo.enable()
    with pytest.raises(ValueError):
        r.servo.write_duty([math.nan])
    with pytest.raises(ValueError):
        r.servo.write_duty([0.1, 0.1])
