"""sim_backend.physics.equations_of_motion, the smooth right-hand side the solve_ivp references integrate,
against the model written out here from the module docstring, at random states, both gear trains:

    rigid:     J omega' = k_t (V - k_e omega) / R - F(omega) - (K_v + k l^2) omega - m g l sin(theta - mount)
    backlash:  J_m w_g' = k_t (V - k_e w_g) / R - F(w_g) - K_v w_g - tau_c
               J_l omega' = tau_c - k l^2 omega - m g l sin(theta - mount)
    tau_c = 0 for |g - theta| <= b/2, else k_g (g - theta -+ b/2) + c_g (w_g - omega), kept only if it pushes
    F(w) = (F_c + (F_s - F_c) exp(-(w / v_s)^2)) tanh(w / eps)   (F_s - F_c only when stiction > coulomb)

J = rotor inertia x gear ratio^2 + m l^2, J_m the reflected rotor alone, J_l = m l^2. An open bridge
(volts None) passes no current: no motor torque and no back-EMF braking."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from sim_backend.physics import ServoPhysics, equations_of_motion
from sim_backend.plant import FrictionParams, MotorParams, PendulumLoad, PhysicsParams

MOTOR = MotorParams(k_t=1.9, k_e=2.2, resistance=8.7, rotor_inertia=1.1e-7, gear_ratio=193.0)
LOAD = PendulumLoad(mass=0.13, length=0.21, damping=0.09, mount_angle=0.4)


def _friction(fr: FrictionParams, w: float) -> float:
    extra = fr.stiction - fr.coulomb if fr.stiction > fr.coulomb else 0.0
    return (fr.coulomb + extra * math.exp(-((w / fr.stribeck_velocity) ** 2))) * math.tanh(
        w / fr.smoothing_velocity
    )


def _contact(fr: FrictionParams, delta: float, rel: float) -> float:
    hb = fr.backlash / 2
    if abs(delta) <= hb:
        return 0.0
    tau = fr.gear_stiffness * (delta - math.copysign(hb, delta)) + fr.gear_damping * rel
    return tau if tau * delta > 0 else 0.0


def _gravity(th: float) -> float:
    return LOAD.mass * LOAD.gravity * LOAD.length * math.sin(th - LOAD.mount_angle)


def _motor(volts: float | None, w: float) -> float:
    return 0.0 if volts is None else MOTOR.k_t * (volts - MOTOR.k_e * w) / MOTOR.resistance


def _states(n: int, dims: int, seed: int) -> list[list[float]]:
    rng = random.Random(seed)
    scale = (3.0, 4.0, 3.0, 4.0)
    return [[rng.uniform(-s, s) for s in scale[:dims]] for _ in range(n)]


@pytest.mark.parametrize("volts", [None, 0.0, 7.3, -11.5])
@pytest.mark.parametrize("stiction", [0.0, 0.05])
def test_the_rigid_right_hand_side_is_the_servo_and_pendulum_model(
    volts: float | None, stiction: float
) -> None:
    fr = FrictionParams(
        coulomb=0.031, viscous=0.006, stiction=stiction, stribeck_velocity=0.4, smoothing_velocity=0.02
    )
    p = PhysicsParams(motor=MOTOR, friction=fr, load=LOAD)
    f = equations_of_motion(p)
    j = MOTOR.rotor_inertia * MOTOR.gear_ratio**2 + LOAD.mass * LOAD.length**2
    states = [*_states(40, 2, 1), [0.3, 0.01], [0.3, -0.01], [0.4, 0.0]]
    for th, om in states:
        tau = (
            _motor(volts, om)
            - _friction(fr, om)
            - (fr.viscous + LOAD.damping * LOAD.length**2) * om
            - _gravity(th)
        )
        got = f(0.0, np.array([th, om]), volts)
        assert got.shape == (2,)
        assert got[0] == om
        assert got[1] == pytest.approx(tau / j, rel=1e-12, abs=1e-9), (th, om)


@pytest.mark.parametrize("volts", [None, 0.0, 9.1, -6.0])
def test_the_backlash_right_hand_side_is_the_two_inertia_model(volts: float | None) -> None:
    fr = FrictionParams(
        coulomb=0.028,
        viscous=0.004,
        stiction=0.045,
        stribeck_velocity=0.3,
        smoothing_velocity=0.02,
        backlash=0.02,
        gear_stiffness=120.0,
        gear_damping=0.07,
    )
    p = PhysicsParams(motor=MOTOR, friction=fr, load=LOAD)
    f = equations_of_motion(p)
    jm = MOTOR.rotor_inertia * MOTOR.gear_ratio**2
    jl = LOAD.mass * LOAD.length**2
    rng = random.Random(7)
    states = []
    for th, om, _g, wg in _states(60, 4, 2):
        # gaps inside and beyond the play on both flanks, so every branch of the contact is visited
        states.append([th, om, th + rng.choice([-1, 1]) * rng.uniform(0.0, 0.03), wg])
    states += [[0.2, 0.5, 0.2 + 0.015, 0.5 - 100.0], [0.2, 0.5, 0.2 - 0.015, 0.5 + 100.0]]  # pulls clipped
    kinds = set()
    for th, om, g, wg in states:
        tc = _contact(fr, g - th, wg - om)
        kinds.add((abs(g - th) > fr.backlash / 2, tc != 0.0))
        a_gear = (_motor(volts, wg) - _friction(fr, wg) - fr.viscous * wg - tc) / jm
        a_load = (tc - LOAD.damping * LOAD.length**2 * om - _gravity(th)) / jl
        got = f(0.0, np.array([th, om, g, wg]), volts)
        assert got.shape == (4,)
        assert got[0] == om and got[2] == wg
        assert got[1] == pytest.approx(a_load, rel=1e-11, abs=1e-6), (th, om, g, wg)
        assert got[3] == pytest.approx(a_gear, rel=1e-11, abs=1e-3), (th, om, g, wg)
    assert kinds == {(False, False), (True, True), (True, False)}  # in the gap, pushing, a pull clipped


def test_a_play_of_one_radian_is_still_backlash() -> None:
    """Any play > 0 selects the two-inertia model (not only plays above some threshold)."""
    fr = FrictionParams(backlash=0.5)
    f = equations_of_motion(PhysicsParams(motor=MOTOR, friction=fr, load=LOAD))
    assert f(0.0, np.array([0.1, 0.2, 0.1, 0.3]), 3.0).shape == (4,)
    assert equations_of_motion(PhysicsParams(motor=MOTOR, friction=FrictionParams(backlash=0.0), load=LOAD))(
        0.0, np.array([0.1, 0.2]), 3.0
    ).shape == (2,)


def test_the_state_reports_the_current_of_the_motor_side_speed() -> None:
    """With backlash the winding sees the gear's speed, not the load's. Started at rest with the pendulum
    hanging, the gear runs up inside the play while the load stays at rest (no contact, no gravity torque);
    with no friction the gear speed is w(t) = (d V / k_e)(1 - exp(-t / tau)), tau = J_m R / (k_t k_e), so
    i = (d V - k_e w) / R, and torque_motor = k_t i. (From the load's speed, 0, i would be d V / R.)"""
    fr = FrictionParams(coulomb=0.0, viscous=0.0, backlash=0.02)
    p = PhysicsParams(motor=MOTOR, friction=fr, load=LOAD)
    sp = ServoPhysics(p, theta0=LOAD.mount_angle)
    d, t = 0.6, 3e-3
    s = sp.advance_to(t, d)
    jm = MOTOR.rotor_inertia * MOTOR.gear_ratio**2
    tau = jm * MOTOR.resistance / (MOTOR.k_t * MOTOR.k_e)
    w = d * MOTOR.supply_voltage / MOTOR.k_e * (1.0 - math.exp(-t / tau))
    assert s.omega == 0.0 and 0.0 < sp.gear_angle - LOAD.mount_angle < 0.01  # still inside the play
    i = (d * MOTOR.supply_voltage - MOTOR.k_e * w) / MOTOR.resistance
    assert s.current == pytest.approx(i, rel=1e-6)
    assert s.torque_motor == pytest.approx(MOTOR.k_t * i, rel=1e-6)
    assert s.voltage == MOTOR.supply_voltage
