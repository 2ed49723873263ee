"""Goal PWM through dynamixel_sdk to the emulated MX-28(2.0): the PWM clamp at its edge, the bytes of a
SYNC WRITE, and the refusals of `command_torques` / `write_duty` (e-manual: Goal PWM (100), 2 bytes,
signed, 885 = 100 % duty; PWM Limit (36)). The motor equation is written out here:
d = (tau + k_t k_e / R omega) / (k_t / R V), with the datasheet constants and no friction."""

from __future__ import annotations

import math

import pytest

from drivers.errors import DriverError
from drivers.servo import ServoSettings
from tests.drivers.conftest import Rig, RigFactory

K_T, R = 1.79, 8.6


def _armed(rig: RigFactory, ids: tuple[int, ...] = (1,), pwm_limit: float = 1.0) -> Rig:
    r = rig(ids=ids, servos=[ServoSettings(id=i, pwm_limit=pwm_limit) for i in ids])
    r.servo.configure()
    r.servo.enable()
    return r


def test_a_torque_that_needs_exactly_full_duty_is_not_reported_clipped(rig: RigFactory) -> None:
    r = _armed(rig)
    volts = r.servo.supply_voltages[0]
    full = K_T / R * volts  # the stall torque at this supply: duty 1 at rest
    for tau, goal, clipped in ((full, 885, False), (-full, -885, False), (full * 1.01, 885, True)):
        cmd = r.servo.command_torques((tau,))[0]
        assert (cmd.telemetry_value("goal_pwm"), cmd.saturated) == (goal, clipped)
        assert r.emu.servo(1).register("Goal PWM") == goal


def test_a_duty_at_the_pwm_limit_is_not_clipped_and_one_beyond_is(rig: RigFactory) -> None:
    r = _armed(rig, pwm_limit=0.3)
    limit = r.emu.servo(1).register("PWM Limit")
    edge = limit / 885
    cmd = r.servo.write_duty([edge])
    assert cmd.telemetry["goal_pwm"].tolist() == [limit] and not cmd.saturated[0]
    assert cmd.telemetry["duty"].tolist() == [limit / 885]
    cmd = r.servo.write_duty([-edge - 1e-6])
    assert cmd.telemetry["goal_pwm"].tolist() == [-limit] and cmd.saturated[0]


def test_a_sync_write_carries_each_goal_as_two_little_endian_bytes(rig: RigFactory) -> None:
    r = _armed(rig, ids=(1, 2))
    for duties in ((0.5, -0.75), (-0.3, 0.9)):  # |Goal PWM| above 255: the high byte matters
        cmd = r.servo.write_duty(list(duties))
        want = [round(d * 885) for d in duties]
        assert cmd.telemetry["goal_pwm"].tolist() == want
        assert [r.emu.servo(i).register("Goal PWM") for i in (1, 2)] == want
    assert r.emu.counters.received["SYNC_WRITE"] == 2


def test_write_duty_says_why_it_refuses(rig: RigFactory) -> None:
    r = rig()
    r.servo.configure()
    with pytest.raises(
        DriverError, match=r"^write_duty\(\) before enable\(\): call configure\(\) and enable"
    ):
        r.servo.write_duty([0.1])
    r.servo.enable()
    with pytest.raises(ValueError, match=r"^servo ID 1: duty nan is not finite$"):
        r.servo.write_duty([math.nan])
    with pytest.raises(ValueError, match=r"^expected 1 duties \(servos \(1,\)\), got 2$"):
        r.servo.write_duty([0.1, 0.1])
    with pytest.raises(ValueError, match=r"^expected 1 torques \(servos \(1,\)\), got 0$"):
        r.servo.command_torques(())
    assert r.emu.servo(1).register("Goal PWM") == 0  # nothing was sent
