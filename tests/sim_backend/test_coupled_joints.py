"""The coupled two-link emulator (sim_backend.coupled) joint by joint: each joint's friction, open bridge,
supply and winding temperature are its own.

Independent model written here (as tests/sim_backend/test_coupled_back_emf.py, now with friction and the
thermal nodes): Spong's planar elbow closed form (Sec. 7.4.2; angles from the downward vertical, q2
relative to link 1) with the reflected rotor inertia on each diagonal; per joint k the motor torque
k_t (d_k V_k - k_e q_k') / R (0 with the bridge open: no back-EMF either), the smoothed friction
(F_c + (F_s - F_c) exp(-(w / v_s)^2)) tanh(w / eps) + K_v w, and the winding node
tau_th T_k' = T_amb - T_k + R_th i_k^2 R; integrated by scipy's adaptive RK45.

Bites (planted by hand, seen failing, reverted): joint 2's winding current from joint 1's speed in
CoupledArm._run (`i2 = ... - ke * w1`, the swap test_coupled_back_emf.py left uncovered): 2 of the 3 run
cases fail (421 K against 48.7 K); joint 2 braked by joint 1's friction (`r2 = u2 - b2 * w2 - f1 ...`):
all 3 fail."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sim_backend.coupled import CoupledArm, TwoLinkParams
from sim_backend.plant import FrictionParams, InertiaLoad, MotorParams, PhysicsParams

ARM = TwoLinkParams(
    mass1=0.12, length1=0.16, com1=0.09, inertia1=2.1e-4, mass2=0.08, com2=0.11, inertia2=9e-5, gravity=9.7
)
MOTOR = MotorParams(k_t=1.75, k_e=2.05, resistance=8.4, rotor_inertia=9.3e-8, gear_ratio=193.0)
FRICTION = FrictionParams(
    coulomb=0.025, stiction=0.04, viscous=0.006, smoothing_velocity=0.05, stribeck_velocity=0.3
)
TAU_TH, R_TH, T_AMB = 0.05, 60.0, 23.0


def _closed_form(a: TwoLinkParams, q1: float, q2: float, w1: float, w2: float) -> tuple[float, ...]:
    c2, s2 = math.cos(q2), math.sin(q2)
    b11 = a.mass1 * a.com1**2 + a.mass2 * (a.length1**2 + a.com2**2 + 2 * a.length1 * a.com2 * c2)
    b11 += a.inertia1 + a.inertia2
    b12 = a.mass2 * (a.com2**2 + a.length1 * a.com2 * c2) + a.inertia2
    b22 = a.mass2 * a.com2**2 + a.inertia2
    h = -a.mass2 * a.length1 * a.com2 * s2
    g2 = a.mass2 * a.com2 * a.gravity * math.sin(q1 + q2)
    g1 = (a.mass1 * a.com1 + a.mass2 * a.length1) * a.gravity * math.sin(q1) + g2
    return b11, b12, b22, h * (2 * w1 * w2 + w2**2), -h * w1**2, g1, g2


def test_the_terms_are_spongs_closed_form_at_random_states() -> None:
    rng = random.Random(3)
    for _ in range(50):
        q1, q2, w1, w2 = (rng.uniform(-3.0, 3.0) for _ in range(4))
        got = ARM.terms(q1, q2, w1, w2)
        assert got == pytest.approx(_closed_form(ARM, q1, q2, w1, w2), rel=1e-12, abs=1e-15)


def _friction(w: float) -> float:
    f = FRICTION
    level = f.coulomb + (f.stiction - f.coulomb) * math.exp(-((w / f.stribeck_velocity) ** 2))
    return level * math.tanh(w / f.smoothing_velocity) + f.viscous * w


def _currents(
    duties: tuple[float | None, float | None], volts: tuple[float, float], w: tuple[float, float]
) -> list[float]:
    return [
        0.0 if duties[k] is None else (duties[k] * volts[k] - MOTOR.k_e * w[k]) / MOTOR.resistance
        for k in (0, 1)
    ]


def _windings(sol, duties, volts, n: int, h: float) -> list[float]:  # type: ignore[no-untyped-def]
    """The winding nodes' exact first-order step with each 0.1 ms step's starting current held (the
    emulator's thermal update, sim_backend.physics), on the reference trajectory."""
    temps = [T_AMB, T_AMB]
    decay = math.exp(-h / TAU_TH)
    for k in range(n):
        x = sol.sol(k * h)
        for j, i in enumerate(_currents(duties, volts, (x[2], x[3]))):
            t_ss = T_AMB + R_TH * i * i * MOTOR.resistance
            temps[j] = t_ss + (temps[j] - t_ss) * decay
    return temps


def _rhs(duties: tuple[float | None, float | None], volts: tuple[float, float]):  # type: ignore[no-untyped-def]
    jm = MOTOR.rotor_inertia * MOTOR.gear_ratio**2

    def f(_t: float, x: np.ndarray) -> np.ndarray:
        q1, q2, w1, w2 = x
        b11, b12, b22, c1, c2, g1, g2 = _closed_form(ARM, q1, q2, w1, w2)
        cur = _currents(duties, volts, (w1, w2))
        tau = np.array(
            [MOTOR.k_t * cur[0] - _friction(w1) - c1 - g1, MOTOR.k_t * cur[1] - _friction(w2) - c2 - g2]
        )
        acc = np.linalg.solve([[b11 + jm, b12], [b12, b22 + jm]], tau)
        return np.array([w1, w2, acc[0], acc[1]])

    return f


def _params() -> PhysicsParams:
    return PhysicsParams(
        motor=MOTOR,
        friction=FRICTION,
        thermal_resistance=R_TH,
        thermal_time_constant=TAU_TH,
        ambient_temperature=T_AMB,
    )


@pytest.mark.parametrize(
    ("duties", "volts", "w0"),
    [
        ((0.6, None), (12.0, 9.0), (2.0, -3.0)),  # joint 2's bridge open: it coasts, no back-EMF
        ((None, -0.5), (11.0, 14.0), (-1.5, 2.5)),
        ((0.4, -0.7), (12.0, 7.5), (3.0, 1.0)),  # each at its own supply
    ],
)
def test_each_joint_has_its_own_friction_bridge_supply_and_winding(
    duties: tuple[float | None, float | None], volts: tuple[float, float], w0: tuple[float, float]
) -> None:
    plant = CoupledArm(ARM, _params(), 0.0, (0.5, -0.4))
    for j in (0, 1):
        plant.set_supply_voltage(j, volts[j])
        plant.set_state(j, (0.5, -0.4)[j], w0[j])
    for j in (0, 1):
        plant.advance_to(0.0, j, duties[j])
    for k in range(1, 31):  # 30 ms, a ms at a time, alternately by either joint's servo
        plant.advance_to(k * 1e-3, k % 2, duties[k % 2])
    x0 = [0.5, -0.4, w0[0], w0[1]]
    sol = solve_ivp(_rhs(duties, volts), (0.0, 0.03), x0, rtol=1e-11, atol=1e-12, dense_output=True)
    ref = sol.y[:, -1]
    windings = _windings(sol, duties, volts, 300, 1e-4)
    s = [plant.state(0), plant.state(1)]
    np.testing.assert_allclose(
        [s[0].theta, s[1].theta, s[0].omega, s[1].omega], ref[:4], atol=1e-7, err_msg="q1 q2 w1 w2"
    )
    for j in (0, 1):
        # the trajectories agree to ~1e-7 rad/s, the currents so to ~3e-8 A: 1e-6 K of a 5-80 K rise
        assert s[j].temperature == pytest.approx(windings[j], rel=0.0, abs=1e-6), j
        assert s[j].voltage == volts[j]
        d = duties[j]
        i = 0.0 if d is None else (d * volts[j] - MOTOR.k_e * s[j].omega) / MOTOR.resistance
        assert s[j].current == pytest.approx(i, rel=1e-12, abs=0.0)
        assert s[j].torque_motor == pytest.approx(MOTOR.k_t * i, rel=1e-12, abs=0.0)
    driven = [j for j in (0, 1) if duties[j] is not None]
    assert all(s[j].temperature - T_AMB > 0.01 for j in driven)  # the driven windings did heat


def test_a_plant_with_backlash_or_load_dependent_friction_is_refused() -> None:
    with pytest.raises(
        ValueError, match=r"backlash is not modelled in the coupled arm; set friction\.backlash = 0"
    ):
        CoupledArm(ARM, PhysicsParams(friction=FrictionParams(backlash=0.005)))
    with pytest.raises(ValueError, match="the coupled arm's friction is Coulomb-viscous"):
        CoupledArm(ARM, PhysicsParams(friction=FrictionParams(load_motor=0.01)))


def test_a_step_too_stiff_for_rk4_is_refused_with_the_fix() -> None:
    """step (k_t k_e / R + K_v + F_peak / eps) / J <= 1.4 with J the least inertia a joint sees (here the
    reflected rotor, 3.2e-3 kg m^2): eps = 1e-4 rad/s gives 9.3. The single-joint check passes (the unused
    load's inertia of 1 kg m^2 is in its J)."""
    heavy = InertiaLoad(inertia=1.0)
    with pytest.raises(
        ValueError, match=r"too stiff for RK4: raise motor\.rotor_inertia or friction\.smoothing_velocity"
    ):
        CoupledArm(ARM, PhysicsParams(friction=FrictionParams(smoothing_velocity=1e-4), load=heavy))
    CoupledArm(ARM, PhysicsParams(friction=FrictionParams(smoothing_velocity=1e-3), load=heavy))  # 0.96


@pytest.mark.parametrize("v", [-0.5, math.inf, math.nan])
def test_a_joints_supply_must_be_finite_and_not_negative(v: float) -> None:
    plant = CoupledArm(ARM, PhysicsParams())
    with pytest.raises(ValueError, match="use a finite value >= 0"):
        plant.set_supply_voltage(1, v)
    plant.set_supply_voltage(1, 0.0)
    assert plant.state(1).voltage == 0.0 and plant.state(0).voltage == 12.0


def test_the_refusals_are_these_messages_exactly() -> None:
    with pytest.raises(ValueError) as info:
        CoupledArm(ARM, PhysicsParams(friction=FrictionParams(backlash=0.005)))
    assert str(info.value) == "plant: backlash is not modelled in the coupled arm; set friction.backlash = 0"
    with pytest.raises(ValueError) as info:
        CoupledArm(ARM, PhysicsParams(friction=FrictionParams(load_motor=0.01)))
    assert str(info.value) == (
        "plant: the coupled arm's friction is Coulomb-viscous (coulomb, stiction, viscous); set the "
        "load_*, quadratic_* terms to 0 and stribeck_exponent to 2, or use an M1 preset"
    )


def test_set_state_puts_that_joint_there_and_the_default_start_is_t_0() -> None:
    plant = CoupledArm(ARM, _params())
    assert plant.state(0).t == 0.0 and plant.state(1).theta == 0.0
    plant.set_state(1, 0.9, -0.2)
    plant.set_state(0, -0.3, 0.4)
    assert (plant.state(0).theta, plant.state(0).omega) == (-0.3, 0.4)
    assert (plant.state(1).theta, plant.state(1).omega) == (0.9, -0.2)


def test_a_split_step_heats_each_winding_over_each_part_with_that_parts_current() -> None:
    """A duty written at 1.5 steps: the rest of the step [1.5, 2] H at the new current, decay exp(-0.5 H /
    tau_th), as sim_backend.physics does for one joint."""
    h = 1e-4
    plant = CoupledArm(ARM, _params(), 0.0, (0.5, -0.4))
    plant.set_state(0, 0.5, 1.0)
    plant.set_state(1, -0.4, -1.0)
    for j in (0, 1):
        plant.advance_to(1.0 * h, j, 0.8)
    plant.advance_to(1.5 * h, 0, 0.8)
    a = [plant.state(0), plant.state(1)]
    plant.advance_to(1.5 * h, 0, -0.6)  # joint 1's write: nothing integrated yet
    plant.advance_to(1.5 * h, 1, -0.6)
    plant.advance_to(2.0 * h, 0, -0.6)
    for j in (0, 1):
        b = plant.state(j)
        i = (-0.6 * MOTOR.supply_voltage - MOTOR.k_e * a[j].omega) / MOTOR.resistance
        t_ss = T_AMB + R_TH * i * i * MOTOR.resistance
        want = t_ss + (a[j].temperature - t_ss) * math.exp(-0.5 * h / TAU_TH)
        assert b.temperature == pytest.approx(want, rel=1e-12), j
        assert abs(b.temperature - a[j].temperature) > 1e-4
