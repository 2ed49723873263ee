"""sim_backend/stepper.py's two-inertia step (backlash_stepper) with the gear side in the play, where the
gear obeys J_m dw/dt = u - k_b w - K_v w + tau_f alone and the load coasts: the stuck gear, the breakaway,
and the stop inside a step, each against the closed-form solution of that linear ODE written here.
(Mutation run of issue 28: a locked gear given an acceleration, the back-EMF's sign, the stop's split and
the rest of the step after it survived the fast selection.)"""

from __future__ import annotations

import math

import pytest

from sim_backend.plant import FrictionParams, InertiaLoad, PhysicsParams
from sim_backend.stepper import Coefficients, backlash_stepper

FC, VISC, BACKLASH = 0.03, 0.005, 0.02  # Coulomb [N m], viscous [N m s/rad], the whole play [rad]
KB = 0.434  # k_t k_e / R of the driven bridge [N m s/rad]
OM_LOAD = 0.5  # the load coasts at this speed [rad/s]: no gravity, no damping, no contact in the play


def _setup() -> tuple[float, object]:
    fr = FrictionParams(coulomb=FC, viscous=VISC, backlash=BACKLASH, gear_stiffness=100.0, gear_damping=0.05)
    p = PhysicsParams(friction=fr, load=InertiaLoad(inertia=3e-3))
    return p.motor.reflected_inertia, backlash_stepper(Coefficients(p))


def test_a_gear_held_by_friction_stays_exactly_put_while_the_load_coasts_in_the_play() -> None:
    jm, step = _setup()
    h = 0.2 * jm / (KB + VISC)
    for u in (0.5 * FC, -0.9 * FC, FC):  # |drive| within the Coulomb budget, the last one on it
        th, om, tg, wg = step(0.0, OM_LOAD, 0.001, 0.0, h, u, KB)
        assert (tg, wg) == (0.001, 0.0), u  # not one bit of motion: stuck is exact
        assert th == pytest.approx(OM_LOAD * h, rel=1e-12) and om == pytest.approx(OM_LOAD, rel=1e-12)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_drive_above_the_budget_breaks_away_with_coulomb_held_against_it(sign: float) -> None:
    jm, step = _setup()
    bm = KB + VISC
    h = 0.05 * jm / bm  # RK4 on a 0.05 time-constant step (its truncation ~1e-6 relative here)
    u = sign * 2.0 * FC
    _, _, tg, wg = step(0.0, OM_LOAD, 0.0, 0.0, h, u, KB)
    w_inf = (u - sign * FC) / bm  # the gear's terminal speed with the friction opposing the drive
    want_w = w_inf * (1.0 - math.exp(-h * bm / jm))
    want_x = w_inf * (h - jm / bm * (1.0 - math.exp(-h * bm / jm)))
    assert wg == pytest.approx(want_w, rel=1e-5) and tg == pytest.approx(want_x, rel=1e-5)


def test_a_coasting_gear_stops_inside_the_step_and_friction_never_reverses_it() -> None:
    """Bridge driven at zero duty (u = 0, the back-EMF brakes): the gear decays towards -FC / bm, i.e. it
    stops at t* and would reverse if the step ran on. The step must end with the gear at rest, having moved
    forward no farther than the exact stop, and the load must have coasted the whole step, no more."""
    jm, step = _setup()
    bm = KB + VISC
    tau = jm / bm
    h = 2.0 * tau
    w0 = 2.0 * FC / (KB - VISC)  # fast enough that the back-EMF alone exceeds the Coulomb budget
    w_inf = -FC / bm
    t_stop = tau * math.log((w0 - w_inf) / -w_inf)
    assert t_stop < h  # the stop is inside this step
    x_stop = w_inf * t_stop + (w0 - w_inf) * tau * (1.0 - math.exp(-t_stop / tau))
    th, om, tg, wg = step(0.0, OM_LOAD, 0.0, w0, h, 0.0, KB)
    assert wg == 0.0  # at rest (stuck: no drive), not moving backwards
    assert 0.3 * x_stop < tg <= x_stop * (1.0 + 1e-9)  # forward, and not past the exact stop
    assert th == pytest.approx(OM_LOAD * h, rel=1e-12) and om == pytest.approx(OM_LOAD, rel=1e-12)
