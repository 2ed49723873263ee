"""In the coupled two-link emulator (sim_backend.coupled), each joint's back-EMF follows its own speed.

Independent model written here: the planar elbow manipulator's closed form (Spong, Hutchinson and
Vidyasagar, Sec. 7.4.2; angles from the downward vertical, q2 relative to link 1) with the parameters of
TwoLinkParams' fields, the reflected rotor inertia on each diagonal, and each joint's DC motor
tau_k = k_t (d_k V - k_e q_k') / R, integrated by scipy's adaptive RK45. Friction is set to zero so the
back-EMF is the only velocity damping at the motors.

Bites (checked by hand, issue 28): with joint 2's back-EMF computed from joint 1's speed in
CoupledArm._run (`r2 = u2 - b2 * w1 - f2 ...` for `- b2 * w2`), both cases fail, every state off (up to
2.9 and 7.7 rad/s after 20 ms); reverted. Not covered: the same swap in the thermal node's current (`i2`
in _run), which only moves the temperature (a few millikelvin over such a run, thermal time constant 200 s).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sim_backend.coupled import CoupledArm, TwoLinkParams
from sim_backend.plant import FrictionParams, MotorParams, PhysicsParams

ARM = TwoLinkParams()
MOTOR = MotorParams()
V = MOTOR.supply_voltage


def _rhs(duties: tuple[float, float]):  # type: ignore[no-untyped-def]
    a, jm = ARM, MOTOR.rotor_inertia * MOTOR.gear_ratio**2

    def f(_t: float, x: np.ndarray) -> np.ndarray:
        q1, q2, w1, w2 = x
        c2, s2 = math.cos(q2), math.sin(q2)
        d11 = a.mass1 * a.com1**2 + a.mass2 * (a.length1**2 + a.com2**2 + 2 * a.length1 * a.com2 * c2)
        d11 += a.inertia1 + a.inertia2 + jm
        d12 = a.mass2 * (a.com2**2 + a.length1 * a.com2 * c2) + a.inertia2
        d22 = a.mass2 * a.com2**2 + a.inertia2 + jm
        h = -a.mass2 * a.length1 * a.com2 * s2
        cdq = np.array([h * (2 * w1 * w2 + w2**2), -h * w1**2])
        s12 = math.sin(q1 + q2)
        g2 = a.mass2 * a.com2 * a.gravity * s12
        g = np.array([(a.mass1 * a.com1 + a.mass2 * a.length1) * a.gravity * math.sin(q1) + g2, g2])
        # each motor's back-EMF from ITS OWN joint speed
        tau = np.array(
            [MOTOR.k_t * (duties[k] * V - MOTOR.k_e * (w1, w2)[k]) / MOTOR.resistance for k in (0, 1)]
        )
        acc = np.linalg.solve([[d11, d12], [d12, d22]], tau - cdq - g)
        return np.array([w1, w2, acc[0], acc[1]])

    return f


@pytest.mark.parametrize(("w0", "duties"), [((3.0, -2.0), (0.3, 0.5)), ((-1.0, 4.0), (-0.2, 0.1))])
def test_each_joints_back_emf_follows_its_own_speed(
    w0: tuple[float, float], duties: tuple[float, float]
) -> None:
    params = PhysicsParams(motor=MOTOR, friction=FrictionParams(coulomb=0.0, viscous=0.0))
    plant = CoupledArm(ARM, params, 0.0, (0.4, -0.3))
    plant.set_state(0, 0.4, w0[0])
    plant.set_state(1, -0.3, w0[1])
    for j in (0, 1):
        plant.advance_to(0.0, j, duties[j])
    for k in range(1, 21):  # 20 ms, a ms at a time, alternately by either joint's servo
        plant.advance_to(k * 1e-3, k % 2, duties[k % 2])
    x0 = [0.4, -0.3, w0[0], w0[1]]
    ref = solve_ivp(_rhs(duties), (0.0, 0.02), x0, rtol=1e-11, atol=1e-12).y[:, -1]
    got = [plant.state(0).theta, plant.state(1).theta, plant.state(0).omega, plant.state(1).omega]
    np.testing.assert_allclose(got, ref, atol=1e-7)
    for j in (0, 1):  # the reported current: this joint's duty and this joint's speed
        s = plant.state(j)
        assert math.isclose(
            s.current, (duties[j] * V - MOTOR.k_e * s.omega) / MOTOR.resistance, rel_tol=1e-12
        )
    assert abs(got[2] - got[3]) > 0.5  # the joints still move at clearly different speeds
