"""Super-twisting gains from a bound: Levant's condition (hil.laws.gains) and the bound M on rho' of the
planned pendulum move (hil.controllers.disturbance_bound), each against an independent computation."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from hil.controllers.disturbance_bound import MotorNominal, Uncertainty, slope_bound
from hil.laws.gains import covered_bound, design_gains, levant_condition
from hil.laws.tbg import tbg_optimal
from hil.models.pendulum import PendulumParams


def _levant(k1: float, k2: float, M: float) -> bool:
    return k2 > M and k1**2 >= 4 * M * (k2 + M) / (k2 - M)


@pytest.mark.parametrize("M", [0.5, 4.0, 31.6, 90.0])
@pytest.mark.parametrize(("margin", "ratio"), [(0.0, 1.5), (0.2, 2.0), (0.5, 4.0)])
def test_designed_gains_meet_the_condition_for_the_margined_bound_and_no_smaller_k1_does(
    M: float, margin: float, ratio: float
) -> None:
    g = design_gains(M, margin, ratio)
    Md = M * (1 + margin)
    assert g.k2 == pytest.approx(ratio * Md)
    assert _levant(g.k1 * (1 + 1e-12), g.k2, Md)
    assert not _levant(g.k1 * 0.999, g.k2, Md)  # k1 is the smallest the condition allows
    assert levant_condition(g.k1 * (1 + 1e-12), g.k2, Md) and not levant_condition(g.k1 * 0.999, g.k2, Md)


def test_covered_bound_is_where_the_condition_turns_false() -> None:
    # the audit's figure: the old shipped 15/150 cover M only up to 35 rad/s^3
    assert covered_bound(15.0, 150.0) == pytest.approx(34.977, abs=1e-3)
    for k1, k2 in [(15.0, 150.0), (5.0, 3.0), (21.4, 76.0), (2.0, 1000.0)]:
        Mc = covered_bound(k1, k2)
        assert _levant(k1, k2, Mc * (1 - 1e-9)) and not _levant(k1, k2, Mc * (1 + 1e-9))
    # k1 = 15 can never cover M = 90 (it would need k1 > 2 sqrt(M) = 19)
    assert not any(_levant(15.0, k2, 90.0) for k2 in np.geomspace(90.001, 1e7, 400))


def _rho_brute(model, motor, tbg, e_i, theta_d, true):  # type: ignore[no-untyped-def]
    """rho = ddq_ref - u along the reference, from the plant equations directly: the law's output u that
    makes the true plant follow the reference exactly, through computed torque and the driver's model."""
    t = np.linspace(tbg.t_i, tbg.t_f, 20001)
    ref, ddq = tbg.reference(t, e_i)
    q, dq = theta_d + ref[:, 0], ref[:, 1]
    kt, ke, R, m_t, k_t_drag, c_t, bf_t = true
    G_m = model.mass * model.gravity * model.length
    fm = motor.coulomb * np.sign(dq) + motor.viscous * dq
    ft = c_t * np.sign(dq) + bf_t * dq
    J_t = m_t * model.length**2 + model.rotor_inertia
    G_t = m_t * model.gravity * model.length
    need = J_t * ddq + k_t_drag * model.length**2 * dq + G_t * np.sin(q) + ft  # torque the true plant needs
    # true torque = kt/R (duty V - ke dq), duty V = tau R_m / k_t_m + k_e_m dq,
    # tau = J_m u + b_m dq + G_m sin q + fm
    # => solve need = kt/R ((J_m u + b_m dq + G_m sin q + fm) R_m/k_t_m + (k_e_m - ke) dq) for u
    rest = model.viscous * dq + G_m * np.sin(q) + fm
    u = ((need * R / kt - (motor.k_e - ke) * dq) * motor.k_t / motor.R - rest) / model.inertia
    return t, ddq - u


def test_M_matches_a_brute_force_over_the_parameter_box() -> None:
    model, motor, unc = PendulumParams(), MotorNominal(), Uncertainty()
    tbg = tbg_optimal(2, 3.0, 8)
    e_i, theta_d = np.array([-math.pi, 0.0]), math.pi
    bound = slope_bound(model, motor, unc, tbg, e_i, theta_d)

    def rho_slope(true: tuple[float, ...]) -> float:
        t, rho = _rho_brute(model, motor, tbg, e_i, theta_d, true)
        d = np.gradient(rho, t)[200:-200]  # off the ends, where the Coulomb mismatch steps rho
        return float(np.max(np.abs(d)))

    def truth(f: dict[str, float]) -> tuple[float, ...]:
        return (
            motor.k_t * f["k_t"], motor.k_e * f["k_e"], motor.R * f["R"], model.mass * f["mass"],
            model.damping * f["damping"], motor.coulomb * f["coulomb"], motor.viscous * f["viscous"],
        )  # fmt: skip

    names = ("k_t", "k_e", "R", "mass", "damping", "coulomb", "viscous")
    frac = {n: getattr(unc, n) for n in names}
    corners = [
        rho_slope(truth({n: 1 + s * frac[n] for n, s in zip(names, signs, strict=True)}))
        for signs in itertools.product((1, -1), repeat=len(names))
    ]
    rng = np.random.default_rng(7)
    inside = [rho_slope(truth({n: 1 + rng.uniform(-1, 1) * frac[n] for n in names})) for _ in range(40)]
    assert max(corners) == pytest.approx(bound.M, rel=2e-3)  # the worst corner is M
    assert max(inside) <= bound.M * (1 + 1e-3)  # nothing inside the box exceeds it
    # without any uncertainty the disturbance vanishes
    zero = Uncertainty(0, 0, 0, 0, 0, 0, 0, 0)
    assert abs(slope_bound(model, motor, zero, tbg, e_i, theta_d).M) < 1e-9


def test_shipped_config_gains_meet_the_condition_for_its_own_move() -> None:
    from hil.config.app import load_config

    cfg = load_config("configs/pendulum.toml", [])
    m = cfg.motor
    motor = MotorNominal(m["k_t"], m["k_e"], m["R"], m["friction_coulomb"], m["friction_viscous"])
    tbg = cfg.tbg.build(2, cfg.experiment.tau_s)
    theta_d = cfg.experiment.theta_d
    M = max(
        slope_bound(cfg.model, motor, Uncertainty(), tbg, np.array([s * math.pi, 0.0]), theta_d).M
        for s in (1, -1)
    )
    st = cfg.law_params["super_twisting"]
    assert _levant(st.k1, st.k2, 1.2 * M)  # with the stated 20 % margin
    g = design_gains(M, 0.2, 2.0)
    assert st.k1 == pytest.approx(g.k1, abs=0.1) and st.k2 == pytest.approx(g.k2, abs=0.5)  # rounded up
