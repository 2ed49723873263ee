"""The arm's feasibility check (hil.controllers.arm.check_coupled) against the coupled demand written out
with the emulator's closed form (sim_backend.coupled, itself checked against pinocchio) and the motor
equation d = (tau R / k_t + k_e omega) / V, along the Prop. 3.4 reference of Lemma 3.1."""

from __future__ import annotations

import numpy as np

from drivers.motor_model import MotorModel
from hil.controllers.arm import check_coupled, coupled_demand
from hil.laws.tbg import tbg_poly
from hil.models.rigid_body import RigidBodyModel
from hil.models.robots import ARM2_URDF
from sim_backend.coupled import TwoLinkParams

ARMATURE = 3.24e-3


def test_peak_torque_and_duty_are_the_coupled_demand_through_each_motor() -> None:
    model = RigidBodyModel(ARM2_URDF, gravity=9.80665)
    model.model.armature = np.full(2, ARMATURE)
    motor = MotorModel()
    q_d = np.array([1.0, 0.8])
    e_i = np.array([[-1.0, 0.0], [-0.8, 0.0]])
    tau_s = 0.8
    [sh, el] = check_coupled(
        model, lambda ts: tbg_poly(2, ts), tau_s, e_i, q_d, [motor] * 2, np.full(2, 12.0), 0.8
    )
    # the demand, written out: the Prop. 3.4 closed form for n = 2 gives q = q_d + e_i1 h(s), s = t / tau_s
    s = np.linspace(0.0, 1.0, 3001)
    h = (1 - s) ** 3 * (1 + 3 * s + 6 * s**2)
    dh = -30 * s**2 * (1 - s) ** 2 / tau_s
    ddh = -60 * s * (1 - s) * (1 - 2 * s) / tau_s**2
    arm = TwoLinkParams()
    taus, duties = [], []
    for k in range(s.size):
        q, w, a = q_d + e_i[:, 0] * h[k], e_i[:, 0] * dh[k], e_i[:, 0] * ddh[k]
        b11, b12, b22, c1, c2, g1, g2 = arm.terms(q[0], q[1], w[0], w[1])
        tau = np.array([[b11 + ARMATURE, b12], [b12, b22 + ARMATURE]]) @ a + [c1 + g1, c2 + g2]
        taus.append(tau)
        duties.append((tau * motor.R / motor.k_t + motor.k_e * w) / 12.0)
    peak_tau, peak_duty = np.abs(taus).max(axis=0), np.abs(duties).max(axis=0)
    np.testing.assert_allclose([sh.peak_torque, el.peak_torque], peak_tau, rtol=2e-3)
    np.testing.assert_allclose([sh.peak_duty, el.peak_duty], peak_duty, rtol=2e-3)
    # the profile too, and the coupling in it: the elbow's demand without B12 q1'' and the Coriolis terms
    # is off by more than a tenth of its peak somewhere along the move
    tau_profile, _, t = coupled_demand(model, tbg_poly(2, tau_s), e_i, q_d)
    mine = np.array([np.interp(t / tau_s, s, np.array(taus)[:, j]) for j in (0, 1)]).T
    np.testing.assert_allclose(tau_profile, mine, atol=2e-4)
    sk = t / tau_s
    hk = (1 - sk) ** 3 * (1 + 3 * sk + 6 * sk**2)
    ddhk = -60 * sk * (1 - sk) * (1 - 2 * sk) / tau_s**2
    decoupled = [
        (arm.terms(*(q_d + e_i[:, 0] * hk[k]), 0, 0)[2] + ARMATURE) * e_i[1, 0] * ddhk[k]
        + arm.terms(*(q_d + e_i[:, 0] * hk[k]), 0, 0)[6]
        for k in range(t.size)
    ]
    assert np.abs(tau_profile[:, 1] - decoupled).max() > 0.1 * el.peak_torque
    assert sh.feasible == (peak_duty[0] <= 0.8) and el.feasible == (peak_duty[1] <= 0.8)


def test_the_smallest_feasible_tau_s_is_feasible_and_10_ms_less_is_not() -> None:
    model = RigidBodyModel(ARM2_URDF, gravity=9.80665)
    model.model.armature = np.full(2, ARMATURE)
    motor, v = MotorModel(), np.full(2, 12.0)
    q_d, e_i = np.array([1.5, 1.0]), np.array([[-1.5, 0.0], [-1.0, 0.0]])

    def check(ts: float) -> list:
        return check_coupled(model, lambda x: tbg_poly(2, x), ts, e_i, q_d, [motor] * 2, v, 0.5)

    first = check(0.2)
    assert not all(f.feasible for f in first)
    best = first[0].min_tau_s
    assert best is not None and best > 0.2
    assert all(f.feasible for f in check(best))
    assert not all(f.feasible for f in check(round(best - 0.01, 2)))  # the grid point below
    # a feasible plan reports the same smallest tau_s, not its own (as the pendulum's check does)
    slow = check(3.0)
    assert all(f.feasible for f in slow) and all(f.min_tau_s == best for f in slow)
