"""The drive divides by the measured supply, not a nominal 12 V (issue 17 survivor).

Expected Goal PWM written out from the e-manual and the motor equation, not from MotorModel: Goal PWM
(100) counts 885 per full duty (MX-28(2.0), PWM Limit 885 = 100 %), Present Input Voltage (144) is in
0.1 V; the duty for torque tau at speed omega is d = (tau + k_t k_e / R omega) / (k_t / R V) with the
datasheet constants k_t 1.79 N m/A, k_e 2.08 V s/rad, R 8.6 ohm (no friction compensation configured)."""

from __future__ import annotations

import pytest

from sim_backend.supply import SupplyConfig
from tests.drivers.conftest import RigFactory

K_T, K_E, R = 1.79, 2.08, 8.6


def _goal_pwm(tau: float, omega: float, volts: float) -> int:
    duty = (tau + K_T * K_E / R * omega) / (K_T / R * volts)
    return round(max(-1.0, min(1.0, duty)) * 885)


def test_a_supply_of_11_1_v_is_used_for_the_duty(rig: RigFactory) -> None:
    r = rig()
    r.emu.servo(1).physics.set_supply_voltage(11.1)
    r.servo.configure()
    r.servo.enable()
    for tau in (0.4, -0.9, 1.5):
        r.clock.advance(1e-3)
        state = r.servo.read_all()[0]
        assert state.voltage == pytest.approx(11.1, abs=0.05)  # 111 x 0.1 V
        cmd = r.servo.command_torques((tau,))[0]
        assert cmd.telemetry_value("goal_pwm") == _goal_pwm(tau, state.dtheta, 11.1)
        assert cmd.telemetry_value("goal_pwm") != _goal_pwm(tau, state.dtheta, 12.0)
        assert r.emu.servo(1).register("Goal PWM") == cmd.telemetry_value("goal_pwm")


def test_goal_pwm_follows_a_sag_from_12_to_10_5_v_while_armed(rig: RigFactory) -> None:
    r = rig()
    r.emu.set_supply(SupplyConfig(sag_to_v=10.5, sag_time_s=0.3))
    r.servo.configure()
    r.servo.enable()
    seen: list[tuple[float, int]] = []
    for _ in range(600):  # 0.6 s at 1 kHz: the sag and 0.3 s after it
        r.clock.advance(1e-3)
        state = r.servo.read_all()[0]
        cmd = r.servo.command_torques((0.08,))[0]
        assert cmd.telemetry_value("goal_pwm") == _goal_pwm(0.08, state.dtheta, state.voltage)
        seen.append((state.voltage, cmd.telemetry_value("goal_pwm")))
    assert seen[0][0] == pytest.approx(12.0, abs=0.05)
    assert seen[-1][0] == pytest.approx(10.5, abs=0.05)  # the measured supply reached the sagged value
    assert r.emu.servo(1).register("Present Input Voltage") == 105
    volts = sorted({v for v, _ in seen})
    assert len(volts) >= 3  # read more than once on the way down, not only at arming
