"""Limits and the feasibility check that refuses a plan the servo cannot follow."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drivers.motor_model import MotorModel
from hil.config.app import LimitsConfig, load_config
from hil.controllers.feasibility import (
    Feasibility,
    LimitMonitor,
    LimitViolation,
    check_feasibility,
    clamp_torque,
    stall_torque,
)
from hil.models.pendulum import FrictionCompensation, PendulumParams
from hil.wiring.experiment import TBGCache

MOTOR = MotorModel()
MODEL = PendulumParams(rotor_inertia=3.24e-3)
TBGS = TBGCache(load_config(None))
HANGING = np.array([-math.pi, 0.0])  # e_i from hanging at rest to upright


def feas(tau_s: float, model: PendulumParams = MODEL, voltage: float = 12.0):
    return check_feasibility(TBGS, tau_s, HANGING, math.pi, model, MOTOR, voltage, margin=0.8)


def test_the_papers_move_is_feasible_on_a_12_v_supply() -> None:
    f = feas(3.0)
    # feasible, and the smallest feasible tau_s is reported all the same: the real one, not tau_s itself
    assert f.feasible and f.min_tau_s is not None and f.min_tau_s < 3.0
    assert feas(f.min_tau_s).feasible and not feas(f.min_tau_s - 0.01).feasible
    assert feas(f.min_tau_s).min_tau_s == f.min_tau_s == feas(0.3).min_tau_s  # one answer from anywhere
    peak_tau, peak_duty = _independent_demand(3.0)
    assert f.peak_torque == pytest.approx(peak_tau, rel=1e-9)
    assert f.peak_duty == pytest.approx(peak_duty, rel=1e-9) and peak_duty <= 0.8
    assert f.capability == pytest.approx(1.79 / 8.6 * 12.0, rel=1e-12)  # k_t / R * V at stall


def test_a_too_fast_move_is_refused_with_the_smallest_feasible_tau_s() -> None:
    f = feas(0.3)
    assert not f.feasible
    assert f.min_tau_s is not None
    assert feas(f.min_tau_s).feasible
    assert not feas(f.min_tau_s - 0.01).feasible  # the grid is 0.01 s: the minimum is tight


def test_a_lower_voltage_needs_a_slower_move() -> None:
    fast12, fast9 = feas(0.3, voltage=12.0), feas(0.3, voltage=9.0)
    assert fast9.min_tau_s is not None and fast12.min_tau_s is not None
    assert fast9.min_tau_s > fast12.min_tau_s


def test_a_load_heavier_than_the_servo_can_lift_has_no_feasible_tau_s() -> None:
    heavy = PendulumParams(mass=2.0, rotor_inertia=3.24e-3)  # m g l = 3.9 N m > 2.5 N m stall
    f = feas(3.0, model=heavy)
    assert not f.feasible and f.min_tau_s is None


def test_clamp_torque_is_symmetric_and_reports_clamping() -> None:
    assert clamp_torque(3.0, 2.0) == (2.0, True)
    assert clamp_torque(-3.0, 2.0) == (-2.0, True)
    assert clamp_torque(1.0, 2.0) == (1.0, False)


def test_limit_monitor_names_each_limit() -> None:
    limits = LimitsConfig(angle_window=(-1.0, 4.0), speed_max=5.0, max_run_s=10.0, torque_clamp_trip_s=0.005)
    mon = LimitMonitor(limits, period=1e-3)
    assert mon.check(0.0, 0.0, 0.0, False) is None
    assert mon.check(4.1, 0.0, 0.0, False).limit == "angle"  # type: ignore[union-attr]
    assert mon.check(-1.1, 0.0, 0.0, False).limit == "angle"  # type: ignore[union-attr]
    assert mon.check(0.0, -5.5, 0.0, False).limit == "speed"  # type: ignore[union-attr]
    assert mon.check(0.0, 0.0, 10.5, False).limit == "max run time"  # type: ignore[union-attr]
    # a short clamp is tolerated, a sustained one is not
    results = [mon.check(0.0, 0.0, 1.0, True) for _ in range(6)]
    assert results[:5] == [None] * 5
    assert results[5] is not None and results[5].limit == "torque clamp duration"
    assert "torque clamp duration limit" in results[5].describe()


def _independent_peak_duty(tau_s: float, voltage: float = 12.0) -> float:
    return _independent_demand(tau_s, voltage)[1]


def _independent_demand(tau_s: float, voltage: float = 12.0) -> tuple[float, float]:
    """Peak |duty| of the move in tau_s, written out apart from hil.controllers.feasibility: the TBG
    reference (tested on
    its own against the KKT solve), the pendulum's computed torque J v + b dq + m g l sin q (paper (27))
    and the motor equation d = (tau + k_t k_e / R dq) / (k_t / R V) with the datasheet constants."""
    tbg = TBGS(tau_s)
    t = np.linspace(tbg.t_i, tbg.t_f, 801)
    e, v = tbg.reference(t, HANGING)
    e, v = np.asarray(e).reshape(t.size, 2), np.asarray(v).reshape(t.size)
    q, dq = math.pi + e[:, 0], e[:, 1]
    m, l = MODEL, MODEL.length
    J, b = m.mass * l**2 + m.rotor_inertia, m.damping * l**2
    tau = J * v + b * dq + m.mass * m.gravity * l * np.sin(q)
    k_t, k_e, R = 1.79, 2.08, 8.6
    duty = (tau + k_t * k_e / R * dq) / (k_t / R * voltage)
    return float(np.max(np.abs(tau))), float(np.max(np.abs(duty)))


@pytest.mark.parametrize("voltage", [12.0, 10.5])
def test_the_smallest_feasible_tau_s_is_where_the_duty_reaches_the_margin(voltage: float) -> None:
    """Issue 17 survivor (margin raised by 0.05): against the independent demand, min_tau_s needs at most
    0.8 of the PWM range and 0.01 s less (the grid step) needs more."""
    f = feas(0.3, voltage=voltage)
    assert f.peak_duty == pytest.approx(_independent_peak_duty(0.3, voltage), rel=1e-6)
    assert f.min_tau_s is not None
    assert _independent_peak_duty(f.min_tau_s, voltage) <= 0.8
    assert _independent_peak_duty(f.min_tau_s - 0.01, voltage) > 0.8
    assert f.voltage == voltage and f.margin == 0.8


def test_the_clamp_duration_counter_resets_when_the_clamp_releases() -> None:
    """Issue 17 survivor: clamped 5 ms, released one cycle, clamped 5 ms again never trips a 5 ms
    bound; 6 ms in one stretch does."""
    limits = LimitsConfig(angle_window=(-1.0, 4.0), speed_max=5.0, max_run_s=10.0, torque_clamp_trip_s=0.0055)
    mon = LimitMonitor(limits, period=1e-3)
    pattern = [True] * 5 + [False] + [True] * 5 + [False]
    assert [mon.check(0.0, 0.0, 1.0, c) for c in pattern] == [None] * len(pattern)
    trips = [mon.check(0.0, 0.0, 1.0, True) for _ in range(6)]
    assert trips[:5] == [None] * 5 and trips[5] is not None
    assert trips[5].value == pytest.approx(6e-3) and trips[5].bound == 0.0055


def test_limit_monitor_bounds_are_inclusive_and_violations_name_value_and_bound() -> None:
    limits = LimitsConfig(angle_window=(-1.0, 4.0), speed_max=5.0, max_run_s=10.0, torque_clamp_trip_s=0.0025)
    mon = LimitMonitor(limits, period=1e-3)
    assert mon.check(-1.0, 5.0, 10.0, False) is None and mon.check(4.0, -5.0, 10.0, False) is None
    assert mon.check(-1.01, 0.0, 0.0, False) == LimitViolation("angle", -1.01, -1.0, "rad")
    assert mon.check(4.02, 0.0, 0.0, False) == LimitViolation("angle", 4.02, 4.0, "rad")
    assert mon.check(0.0, -5.5, 0.0, False) == LimitViolation("speed", 5.5, 5.0, "rad/s")
    assert mon.check(0.0, 0.0, 10.5, False) == LimitViolation("max run time", 10.5, 10.0, "s")
    assert mon.check(9.0, 9.0, 11.0, True).limit == "angle"  # type: ignore[union-attr]  # angle first
    assert mon.check(0.0, 9.0, 11.0, True).limit == "speed"  # type: ignore[union-attr]
    assert mon.check(0.0, 0.0, 11.0, True).limit == "max run time"  # type: ignore[union-attr]
    trip = [mon.check(0.0, 0.0, 1.0, True) for _ in range(3)]  # 1, 2, 3 ms clamped: 3 ms > 2.5 ms
    assert trip[:2] == [None, None] and trip[2] is not None
    assert (trip[2].limit, trip[2].bound, trip[2].unit) == ("torque clamp duration", 0.0025, "s")
    assert trip[2].value == pytest.approx(0.003, abs=1e-12)
    assert LimitViolation("speed", 5.5, 5.0, "rad/s").describe() == "speed limit: 5.5 rad/s beyond 5 rad/s"


def test_a_demand_exactly_at_the_clamp_is_not_clamped() -> None:
    assert clamp_torque(2.0, 2.0) == (2.0, False) and clamp_torque(-2.0, 2.0) == (-2.0, False)


def test_the_stall_torque_is_the_motor_equation_at_rest() -> None:
    """k_t V / R (datasheet constants 1.79 N m/A, 8.6 ohm): 2.498 N m at 12 V, scaled by the duty limit."""
    assert stall_torque(MOTOR, 12.0) == pytest.approx(1.79 * 12.0 / 8.6, rel=1e-9)
    assert stall_torque(MOTOR, 10.5, 0.5) == pytest.approx(0.5 * 1.79 * 10.5 / 8.6, rel=1e-9)


FRICTION = FrictionCompensation(coulomb=0.03, viscous=0.005)


def _independent_demand_with_friction(tau_s: float, voltage: float = 12.0) -> tuple[float, float]:
    """_independent_demand plus the "reference" friction push, written out: c sign(dq) + b dq while the
    reference moves; at rest before it (|e1| > the 0.003 rad deadband) c sign(v); nothing at the target."""
    tbg = TBGS(tau_s)
    t = np.linspace(tbg.t_i, tbg.t_f, 801)
    e, v = tbg.reference(t, HANGING)
    e, v = np.asarray(e).reshape(t.size, 2), np.asarray(v).reshape(t.size)
    q, dq = math.pi + e[:, 0], e[:, 1]
    m, l = MODEL, MODEL.length
    tau = (m.mass * l**2 + m.rotor_inertia) * v + m.damping * l**2 * dq + m.mass * m.gravity * l * np.sin(q)
    at_rest = np.where(np.abs(e[:, 0]) < 0.003, 0.0, 0.03 * np.sign(v))
    tau = tau + np.where(dq != 0.0, 0.03 * np.sign(dq) + 0.005 * dq, at_rest)
    duty = (tau + 1.79 * 2.08 / 8.6 * dq) / (1.79 / 8.6 * voltage)
    return float(np.max(np.abs(tau))), float(np.max(np.abs(duty)))


def test_the_friction_feed_forward_is_part_of_the_demand_and_of_min_tau_s() -> None:
    f = check_feasibility(TBGS, 3.0, HANGING, math.pi, MODEL, MOTOR, 12.0, 0.8, friction=FRICTION)
    peak_tau, peak_duty = _independent_demand_with_friction(3.0)
    assert f.peak_torque == pytest.approx(peak_tau, rel=1e-6) and f.peak_duty == pytest.approx(
        peak_duty, rel=1e-6
    )
    assert f.peak_duty > feas(3.0).peak_duty  # the push costs duty
    assert f.min_tau_s is not None
    assert _independent_demand_with_friction(f.min_tau_s)[1] <= 0.8
    assert _independent_demand_with_friction(f.min_tau_s - 0.01)[1] > 0.8


def test_the_margin_applies_to_the_pwm_limit() -> None:
    """With the PWM limit at 90 %, the plan may use 0.8 * 0.9 of the full duty range."""
    f = check_feasibility(TBGS, 0.3, HANGING, math.pi, MODEL, MOTOR, 12.0, 0.8, duty_limit=0.9)
    assert not f.feasible and f.min_tau_s is not None and f.tau_s == 0.3
    assert _independent_peak_duty(f.min_tau_s) <= 0.72 < _independent_peak_duty(f.min_tau_s - 0.01)
    assert f.capability == pytest.approx(0.9 * 1.79 * 12.0 / 8.6, rel=1e-9)
    assert f.as_dict() == {name: getattr(f, name) for name in Feasibility.__slots__}
    assert set(f.as_dict()) >= {"tau_s", "peak_torque", "peak_duty", "capability", "voltage", "margin"}


def test_a_move_feasible_at_the_shortest_allowed_tau_s_reports_it() -> None:
    """A 1 mrad step near upright needs almost nothing: min_tau_s is the config's floor, 0.05 s."""
    f = check_feasibility(TBGS, 3.0, np.array([-1e-3, 0.0]), math.pi, MODEL, MOTOR, 12.0, 0.8)
    assert f.feasible and f.min_tau_s == 0.05 and f.tau_s == 3.0
    assert _independent_peak_duty_from(0.05, np.array([-1e-3, 0.0])) <= 0.8


def _independent_peak_duty_from(tau_s: float, e_i: np.ndarray) -> float:
    tbg = TBGS(tau_s)
    t = np.linspace(tbg.t_i, tbg.t_f, 801)
    e, v = tbg.reference(t, e_i)
    e, v = np.asarray(e).reshape(t.size, 2), np.asarray(v).reshape(t.size)
    q, dq = math.pi + e[:, 0], e[:, 1]
    m, l = MODEL, MODEL.length
    tau = (m.mass * l**2 + m.rotor_inertia) * v + m.damping * l**2 * dq + m.mass * m.gravity * l * np.sin(q)
    return float(np.max(np.abs((tau + 1.79 * 2.08 / 8.6 * dq) / (1.79 / 8.6 * 12.0))))
