"""sim_backend.physics, step by step: the winding temperature's exact per-step update (both gear trains, a
split step included), what a duty source is shown, and the supply's bounds.

The thermal model, from the module docstring: over a step of length dt with the step's starting current i
held, T <- T_ss + (T - T_ss) exp(-dt / tau_th), T_ss = T_amb + R_th i^2 R (T_ss = T_amb with the bridge
open). The current is i = (d V - k_e w) / R with w the motor-side speed (the gear's, with backlash)."""

from __future__ import annotations

import math

import pytest

from sim_backend.physics import PhysicsState, ServoPhysics, clip_duty
from sim_backend.plant import FrictionParams, InertiaLoad, MotorParams, PendulumLoad, PhysicsParams

MOTOR = MotorParams(k_t=1.8, k_e=2.1, resistance=8.0, rotor_inertia=9e-8, gear_ratio=193.0)
H = 1e-4  # the plant's step
TAU_TH, R_TH, T_AMB = 0.02, 40.0, 21.0  # a fast thermal node, so each step's update shows


def _params(backlash: float) -> PhysicsParams:
    return PhysicsParams(
        motor=MOTOR,
        friction=FrictionParams(coulomb=0.02, viscous=0.004, backlash=backlash),
        load=PendulumLoad(mass=0.1, length=0.2, damping=0.1),
        thermal_resistance=R_TH,
        thermal_time_constant=TAU_TH,
        ambient_temperature=T_AMB,
    )


def _t_ss(i: float | None) -> float:
    return T_AMB if i is None else T_AMB + R_TH * i * i * MOTOR.resistance


class _Recorder:
    """A duty source that alternates duties (and opens the bridge every 5th step) and keeps what it saw."""

    def __init__(self) -> None:
        self.seen: list[PhysicsState] = []
        self.given: list[float | None] = []

    def __call__(self, s: PhysicsState) -> float | None:
        self.seen.append(s)
        k = len(self.seen)
        d = None if k % 5 == 0 else (0.7 if k % 2 else -0.4)
        self.given.append(d)
        return d


@pytest.mark.parametrize("backlash", [0.0, 0.01], ids=["rigid", "backlash"])
def test_the_temperature_takes_the_exact_first_order_step_at_each_steps_current(backlash: float) -> None:
    """Step k runs from the state shown at grid point k with duty d_k. Its current at the start is
    (d_k V - k_e w_k) / R; w_k is the state's omega (rigid) or, with backlash, the gear's speed, which the
    state's current under the previous duty gives: w_k = (d_(k-1) V - i_k R) / k_e (steps after an open
    bridge are skipped there)."""
    src = _Recorder()
    ServoPhysics(_params(backlash), theta0=0.3).advance_to(201 * H, src)
    seen, given = src.seen, src.given
    assert len(seen) == 201
    decay = math.exp(-H / TAU_TH)
    v, ke, r = MOTOR.supply_voltage, MOTOR.k_e, MOTOR.resistance
    checked = 0
    for k in range(1, len(seen) - 1):
        d, s = given[k], seen[k]
        if d is None:
            i = None
        elif not backlash:
            i = (d * v - ke * s.omega) / r
        elif given[k - 1] is not None:
            w = (given[k - 1] * v - s.current * r) / ke
            i = (d * v - ke * w) / r
        else:
            continue
        want = _t_ss(i) + (s.temperature - _t_ss(i)) * decay
        assert seen[k + 1].temperature == pytest.approx(want, rel=1e-12, abs=1e-12), k
        checked += 1
    assert checked > 150
    assert seen[-1].temperature - T_AMB > 0.5  # the node did heat up


@pytest.mark.parametrize("backlash", [0.0, 0.01], ids=["rigid", "backlash"])
def test_each_state_shown_to_the_source_carries_the_current_of_the_previous_duty(backlash: float) -> None:
    """The duty source is shown the state at the grid point with the current that flows there under the
    duty of the step just ended: i = (d_prev V - k_e w) / R, 0 with the bridge open."""
    src = _Recorder()
    ServoPhysics(_params(backlash), theta0=0.3).advance_to(60 * H, src)
    assert src.seen[0].current == 0.0  # before the first duty: the bridge has been open
    for k in range(1, len(src.seen)):
        d, s = src.given[k - 1], src.seen[k]
        if d is None:
            assert s.current == 0.0 and s.torque_motor == 0.0, k
        elif not backlash:
            i = (d * MOTOR.supply_voltage - MOTOR.k_e * s.omega) / MOTOR.resistance
            assert s.current == pytest.approx(i, rel=1e-12), k
            assert s.torque_motor == pytest.approx(MOTOR.k_t * i, rel=1e-12), k
        else:  # the gear's speed is not in the state: the current's sign still follows the duty here
            assert s.current != 0.0 and math.copysign(1.0, s.current) == math.copysign(1.0, d), k


def test_a_split_step_heats_over_each_part_with_that_parts_current() -> None:
    """A duty written at 1.5 steps: [1, 1.5] H at the first duty's current, [1.5, 2] H at the second's."""
    plant = ServoPhysics(_params(0.0), theta0=0.3)
    plant.advance_to(1.0 * H, 0.8)
    a = plant.advance_to(1.5 * H, 0.8)
    plant.advance_to(1.5 * H, -0.5)  # the write: nothing integrated yet
    b = plant.advance_to(2.0 * H, -0.5)
    i2 = (-0.5 * MOTOR.supply_voltage - MOTOR.k_e * a.omega) / MOTOR.resistance
    want = _t_ss(i2) + (a.temperature - _t_ss(i2)) * math.exp(-0.5 * H / TAU_TH)
    assert b.temperature == pytest.approx(want, rel=1e-12)
    assert abs(b.temperature - a.temperature) > 1e-3


@pytest.mark.parametrize("v", [0.0, 7.4, 16.0])
def test_any_finite_supply_from_0_v_is_taken(v: float) -> None:
    plant = ServoPhysics(PhysicsParams(load=InertiaLoad(inertia=1e-3)))
    plant.advance_to(0.01, 0.5)
    plant.set_supply_voltage(v)
    assert plant.advance_to(0.02, 0.5).voltage == v


@pytest.mark.parametrize("v", [-0.1, -12.0, math.inf, -math.inf, math.nan])
def test_a_negative_or_infinite_supply_is_refused(v: float) -> None:
    plant = ServoPhysics(PhysicsParams(load=InertiaLoad(inertia=1e-3)))
    with pytest.raises(ValueError, match=r"supply voltage .*: use a finite value >= 0"):
        plant.set_supply_voltage(v)
    assert plant.state.voltage == 12.0


@pytest.mark.parametrize(
    ("d", "applied"),
    [(-1.5, -1.0), (1.5, 1.0), (-1.0, -1.0), (1.0, 1.0), (0.3, 0.3), (-1e9, -1.0), (None, None)],
)
def test_a_duty_beyond_full_scale_is_applied_as_full_scale(d: float | None, applied: float | None) -> None:
    assert clip_duty(d) == applied


def test_a_nan_duty_is_refused() -> None:
    with pytest.raises(ValueError, match=r"^duty is NaN$"):
        clip_duty(math.nan)
