"""The two actuations (drivers/actuation) against the equations written out here."""

from __future__ import annotations

import math

import pytest

from drivers.actuation import CurrentActuation, PwmActuation, for_model
from drivers.models import model_by_name
from drivers.motor_model import MotorModel

XM430 = model_by_name("XM430-W350")
MX28 = model_by_name("MX-28(2.0)")


def test_auto_picks_current_where_the_model_senses_current_and_pwm_elsewhere():
    assert isinstance(for_model(XM430, "auto", None, 1.0), CurrentActuation)
    assert isinstance(for_model(MX28, "auto", None, 1.0), PwmActuation)
    assert isinstance(for_model(model_by_name("XL430-W250"), "auto", None, 1.0), PwmActuation)
    assert isinstance(for_model(XM430, "pwm", None, 1.0), PwmActuation)
    with pytest.raises(ValueError, match="no current sensing"):
        for_model(MX28, "current", None, 1.0)


def test_goal_current_is_torque_over_k_t_plus_friction_in_the_model_unit():
    motor = MotorModel(k_t=1.8, k_e=2.5, R=5.2, friction_coulomb=0.05, friction_viscous=0.01)
    act = CurrentActuation(XM430, motor, 1.0)
    assert (act.operating_mode, act.goal.address, act.goal.size) == (0, 102, 2)
    for tau, omega in ((0.9, 0.0), (-1.2, 1.0), (0.3, -0.5)):
        goal, cmd = act.command(tau, omega, 12.0)
        friction = 0.05 * math.copysign(1.0, omega) + 0.01 * omega if omega else 0.0
        i = (tau + friction) / 1.8
        assert goal == round(i / 2.69e-3)  # XM430-W350 Goal Current unit: about 2.69 mA
        assert cmd.current == pytest.approx(goal * 2.69e-3)
        assert not cmd.saturated
        assert cmd.tau_commanded == pytest.approx(1.8 * goal * 2.69e-3 - friction)
        assert math.isnan(cmd.telemetry_value("goal_pwm"))


def test_goal_current_is_clamped_to_current_limit_and_to_what_the_supply_can_push():
    motor = MotorModel(k_t=1.8, k_e=2.5, R=5.2)
    act = CurrentActuation(XM430, motor, 1.0)
    goal, cmd = act.command(10.0, 0.0, 12.0)  # 5.6 A wanted; Current Limit 1193 x 2.69 mA = 3.21 A
    assert goal == 1193 and cmd.saturated
    # the supply bound: at 4 rad/s, |I| <= (12 - 2.5 * 4) / 5.2 = 0.385 A
    goal, cmd = act.command(1.0, 4.0, 12.0)
    assert goal == round(1.0 / 1.8 / 2.69e-3) and cmd.saturated
    assert cmd.tau_commanded == pytest.approx(1.8 * (12.0 - 10.0) / 5.2)


def test_current_capability_is_one_at_the_tighter_bound():
    motor = MotorModel(k_t=1.8, k_e=2.5, R=3.0)
    cap = CurrentActuation(XM430, motor, 1.0).capability()
    i_lim = 1193 * 2.69e-3  # 3.21 A < V / R = 4 A: at rest Current Limit binds
    assert cap.duty_for_torque(1.8 * i_lim, 0.0, 12.0) == pytest.approx(1.0)
    assert cap.torque_for_duty(1.0, 0.0, 12.0) == pytest.approx(1.8 * i_lim)
    # at speed the supply bound is tighter: (R I + k_e w) / V
    assert cap.duty_for_torque(0.9, 3.0, 12.0) == pytest.approx((3.0 * 0.5 + 7.5) / 12.0)
    # with the datasheet R (5.2 ohm: stall current 2.3 A) the supply binds even at rest
    cap = CurrentActuation(XM430, MotorModel(k_t=1.8, k_e=2.5, R=5.2), 1.0).capability()
    assert cap.torque_for_duty(1.0, 0.0, 12.0) == pytest.approx(1.8 * 12.0 / 5.2)


def test_pwm_actuation_is_the_motor_model_duty_in_counts():
    motor = MotorModel()
    act = PwmActuation(MX28, motor, 0.5)
    goal, cmd = act.command(0.4, 1.0, 12.0)
    d = (0.4 + 1.79 * 2.08 / 8.6 * 1.0) / (1.79 / 8.6 * 12.0)
    assert goal == round(d * 885) and cmd.telemetry_value("goal_pwm") == goal
    assert math.isnan(cmd.current)
    goal, cmd = act.command(5.0, 0.0, 12.0)
    assert goal == round(0.5 * 885) and cmd.saturated
