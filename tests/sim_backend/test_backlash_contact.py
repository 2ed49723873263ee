"""A backlash contact never pulls (sim_backend.physics with backlash, sim_backend.stepper.contact_torque).

The contact torque the gear train passes to the output across the play is zero in the gap and, in contact,
a damped spring clipped so that it only pushes: it has the sign of the penetration. Checked two ways,
each against what is written here:

- contact_torque over a grid of gaps and relative speeds against the piecewise law written out in the
  test (zero for |delta| <= backlash / 2; else k (delta -+ b/2) + c rel_speed, kept only if it has the
  sign of delta);
- in a whole ServoPhysics run: a bare inertia load (no gravity, no damping) is moved only by the contact,
  so over every 0.1 ms step its speed change has the sign of the penetration at the start or the end of
  the step, and is exactly zero for a step spent in the gap. The gear is driven forward, then the bridge
  opens: the gear brakes on its friction, the load runs ahead and separates at speed (where a damped
  spring without the clip would pull it back), crosses the play and meets the other flank.

Bites (checked by hand, issue 28): with the clip removed from contact_torque's positive branch
(`return c.kg * (delta - c.hb) + c.cg * rel_speed`), both tests fail: the grid at delta = 0.0101, rel = -50
(-2.49 N m, a pull), the run at step 271 while still driven (the contact spring rebounding: the load
decelerated with the gear 0.0104 rad ahead of it, beyond the 0.01 half-play); reverted.
"""

from __future__ import annotations

import itertools

from sim_backend.physics import ServoPhysics
from sim_backend.plant import FrictionParams, InertiaLoad, PhysicsParams
from sim_backend.stepper import Coefficients, contact_torque

BACKLASH = 0.02  # [rad] the whole play, larger than the MX-28's 5.8e-3 rad so the run crosses it slowly
K_G, C_G = 100.0, 0.05  # gear_stiffness [N m/rad], gear_damping [N m s/rad]


def _params() -> PhysicsParams:
    fr = FrictionParams(coulomb=0.03, viscous=0.005, backlash=BACKLASH, gear_stiffness=K_G, gear_damping=C_G)
    return PhysicsParams(friction=fr, load=InertiaLoad(inertia=3e-3))


def _law(delta: float, rel: float) -> float:
    hb = BACKLASH / 2
    if abs(delta) <= hb:
        return 0.0
    pen = delta - hb if delta > 0 else delta + hb
    tau = K_G * pen + C_G * rel
    return tau if tau * delta > 0 else 0.0


def test_the_contact_torque_has_the_sign_of_the_penetration_and_is_zero_in_the_gap() -> None:
    c = Coefficients(_params())
    deltas = [-0.03, -0.0101, -0.01, -0.004, 0.0, 0.004, 0.01, 0.0101, 0.0105, 0.03]
    rels = [-50.0, -5.0, -0.1, 0.0, 0.1, 5.0, 50.0]
    for delta, rel in itertools.product(deltas, rels):
        tc = contact_torque(c, delta, rel)
        assert tc * delta >= 0.0, (delta, rel, tc)  # pushes, never pulls
        assert abs(tc - _law(delta, rel)) <= 1e-12, (delta, rel, tc)


def test_the_load_is_never_pulled_over_a_run_through_the_play() -> None:
    p = ServoPhysics(_params())
    hb, h = BACKLASH / 2, _params().step
    pushed = {+1: 0, -1: 0}
    for k in range(1, 4001):  # 0.4 s: 0.2 s driven forward at duty 0.3, then the bridge open
        d0 = p.gear_angle - p.state.theta
        om0 = p.state.omega
        p.advance_to(k * h, 0.3 if k <= 2000 else None)
        d1, dom = p.gear_angle - p.state.theta, p.state.omega - om0
        if dom > 1e-12:
            assert d0 > hb or d1 > hb, (k, d0, d1, dom)
            pushed[+1] += 1
        elif dom < -1e-12:
            assert d0 < -hb or d1 < -hb, (k, d0, d1, dom)  # decelerated only by the other flank
            pushed[-1] += 1
        elif max(abs(d0), abs(d1)) < hb:
            assert dom == 0.0, (k, d0, d1, dom)  # free in the gap
    assert pushed[+1] > 100 and pushed[-1] > 10, pushed  # both flanks were in contact
