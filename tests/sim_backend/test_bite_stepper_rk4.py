"""sim_backend/stepper.py's sliding step against an independent high-accuracy solution of the same ODE.

One step of the rigid joint (J w' = u - (k_b + K_v + k l^2) w - m g l sin(theta - mount) - K_c sign w) and
of the two-inertia joint in contact (gear J_m w_g' = u - (k_b + K_v) w_g - tau_c - K_c sign w_g, load
J_l w' = tau_c - k l^2 w - m g l sin(theta - mount), tau_c = max(k_g (delta - play/2) + c_g (w_g - w), 0))
is classical RK4: its error over a step far from any stop is O(h^5), below 1e-9 here (the step is 1/15
of the time constant), where a wrong stage weight, a stage's sign or a gravity term taken at the wrong
angle leaves 1e-7 or more. The reference is scipy's DOP853 at rtol 1e-12 on the ODE written in this
file (issue 28, round 5: the RK4 stages survived the mutation run).
"""

from __future__ import annotations

import math

import pytest
from scipy.integrate import solve_ivp

from sim_backend.plant import FrictionParams, PendulumLoad, PhysicsParams
from sim_backend.stepper import Coefficients, backlash_stepper, rigid_stepper

FC, VISC, KB, U = 0.02, 0.004, 0.3, 0.35  # Coulomb, viscous [N m (s/rad)], back-EMF slope, drive [N m]
MOUNT = 0.4


def _plant(backlash: float = 0.0) -> PhysicsParams:
    fr = FrictionParams(coulomb=FC, viscous=VISC, backlash=backlash, gear_stiffness=8.0, gear_damping=0.01)
    return PhysicsParams(friction=fr, load=PendulumLoad(mount_angle=MOUNT, damping=0.3))


def _solve(f, y0: list[float], h: float) -> list[float]:
    sol = solve_ivp(f, (0.0, h), y0, method="DOP853", rtol=1e-12, atol=1e-14)
    return [float(v[-1]) for v in sol.y]


@pytest.mark.parametrize("th0,om0", [(1.2, 3.0), (-0.7, -2.5), (2.9, 0.8)])
def test_the_rigid_step_is_rk4_of_the_joint_equation(th0: float, om0: float) -> None:
    p = _plant()
    load = p.load
    j = p.total_inertia
    bl = load.damping * load.length**2  # k l^2: the drag k (l w) at the bob
    mgl = load.mass * load.gravity * load.length

    def f(_t: float, y: list[float]) -> list[float]:
        th, om = y
        return [om, (U - (KB + VISC + bl) * om - mgl * math.sin(th - MOUNT) - math.copysign(FC, om)) / j]

    h = 5e-4  # 1/15 of J / b: RK4's error 2e-12 in theta, 7e-11 in omega (it falls as h^5)
    th, om = rigid_stepper(Coefficients(p))(th0, om0, h, U, KB)
    want_th, want_om = _solve(f, [th0, om0], h)
    assert th == pytest.approx(want_th, abs=1e-11) and om == pytest.approx(want_om, abs=5e-10)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_the_backlash_step_in_contact_is_rk4_of_both_sides(sign: float) -> None:
    play = 0.02
    p = _plant(backlash=play)
    load, m = p.load, p.motor
    jl, jm = load.mass * load.length**2, m.reflected_inertia
    bl = load.damping * load.length**2
    mgl = load.mass * load.gravity * load.length
    hb, kg, cg = 0.5 * play, 8.0, 0.01

    def tc(delta: float, rel: float) -> float:
        if delta > hb:
            return max(kg * (delta - hb) + cg * rel, 0.0)
        if delta < -hb:
            return min(kg * (delta + hb) + cg * rel, 0.0)
        return 0.0

    def f(_t: float, y: list[float]) -> list[float]:
        th, om, tg, wg = y
        c = tc(tg - th, wg - om)
        load_acc = (c - bl * om - mgl * math.sin(th - MOUNT)) / jl
        gear_acc = (sign * U - (KB + VISC) * wg - c - math.copysign(FC, wg)) / jm
        return [om, load_acc, wg, gear_acc]

    y0 = [0.3 * sign, 1.5 * sign, 0.3 * sign + sign * (hb + 0.004), 1.6 * sign]  # pressed 4 mrad into contact
    h = 2e-4
    got = backlash_stepper(Coefficients(p))(*y0, h, sign * U, KB)
    want = _solve(f, y0, h)
    assert abs(want[2] - want[0]) > hb  # still in contact at the step's end: the smooth case
    for g, w, tol in zip(got, want, (1e-11, 1e-9, 1e-11, 1e-9), strict=True):
        assert g == pytest.approx(w, abs=tol)


@pytest.mark.parametrize("u", [U, -U])
def test_a_breakaway_from_rest_is_rk4_with_coulomb_against_the_drive(u: float) -> None:
    """At rest with a drive above gravity plus the Coulomb budget, the step slides from 0 (the stepper's
    `slide`, the whole step): RK4 of the same equation with the friction held against the drive."""
    p = _plant()
    load = p.load
    j = p.total_inertia
    bl = load.damping * load.length**2
    mgl = load.mass * load.gravity * load.length
    th0 = MOUNT + 0.3

    def f(_t: float, y: list[float]) -> list[float]:
        th, om = y
        return [om, (u - (KB + VISC + bl) * om - mgl * math.sin(th - MOUNT) - math.copysign(FC, u)) / j]

    assert abs(u) > mgl * abs(math.sin(th0 - MOUNT)) + FC  # it breaks away either way
    h = 5e-4
    th, om = rigid_stepper(Coefficients(p))(th0, 0.0, h, u, KB)
    want_th, want_om = _solve(f, [th0, 0.0], h)
    assert math.copysign(1.0, om) == math.copysign(1.0, u)
    assert th == pytest.approx(want_th, abs=1e-11) and om == pytest.approx(want_om, abs=5e-10)
