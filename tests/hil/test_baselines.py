"""The comparison laws of Sec. IV.A.1: constraints, the implicit Lyapunov function, Zuo's patch, the
time-scaling identities the tuner relies on, batch gains, and the tuning itself."""

from __future__ import annotations

import numpy as np
import pytest

from hil.laws.baselines import BhatBernstein, ContinuousTwisting, PolyakovExplicit, PolyakovILF, Twisting, Zuo
from hil.laws.baselines.zuo import patched_power
from hil.offline.chains import simulate_chain
from hil.offline.tuning import tune

RNG = np.random.default_rng(7)


@pytest.mark.parametrize(
    ("factory", "match"),
    [
        (lambda: Twisting(r1=0.5, r2=1.0), "r1 > r2"),
        (lambda: Twisting(r1=1.0, r2=-0.1), "r2"),
        (lambda: ContinuousTwisting(k3=1.0, k4=2.0), "k3 > k4"),
        (lambda: BhatBernstein(a=1.2), "0 < a < 1"),
        (lambda: PolyakovILF(mu0=1.5), "mu0"),
        (lambda: PolyakovILF(mu_inf=0.2), "mu_inf"),
        (lambda: PolyakovILF(K=(-1.0, 3.0)), "Hurwitz"),
        (lambda: PolyakovILF(alpha=5.0), "alpha"),
        (lambda: PolyakovExplicit(a1=0.0), "a1"),
        (lambda: Zuo(r2=0.4), "1/2 < r2 < 1"),
        (lambda: Zuo(phi=0.0), "phi"),
    ],
)
def test_bad_parameters_are_refused_with_the_fix(factory, match):
    with pytest.raises(ValueError, match=match):
        factory()


def _q(law: PolyakovILF, x1, x2, V, mu):
    p = law.P
    return (
        p[0, 0] * x1**2 * V ** (-2 * (1 + mu))
        + 2 * p[0, 1] * x1 * x2 * V ** (-(2 + mu))
        + p[1, 1] * x2**2 / V**2
    )


def test_ilf_matches_closed_forms_on_the_axes():
    law = PolyakovILF()
    x1 = np.array([0.1, 0.3, 2.0, 50.0, -7.0])
    sol = law.solve_v(x1, np.zeros_like(x1))
    mu = np.where(law.P[0, 0] * x1**2 <= 1, law.mu0, law.mu_inf)
    np.testing.assert_allclose(sol.V, (law.P[0, 0] * x1**2) ** (1 / (2 * (1 + mu))), rtol=1e-10)
    x2 = np.array([0.05, -0.8, 3.0, 400.0])
    sol = law.solve_v(np.zeros_like(x2), x2)
    np.testing.assert_allclose(sol.V, np.abs(x2) * np.sqrt(law.P[1, 1]), rtol=1e-10)
    assert law.solve_v(np.array([0.0]), np.array([0.0])).V[0] == 0.0


def test_ilf_solves_the_implicit_equation_from_any_start():
    law = PolyakovILF()
    x = RNG.normal(size=(2, 500)) * np.exp(RNG.uniform(-6, 6, size=500))
    ref = law.solve_v(x[0], x[1])
    assert np.all((ref.V <= 1) == (_q(law, x[0], x[1], 1.0, 0.0) <= 1))  # the branch follows x'Px <= 1
    np.testing.assert_allclose(_q(law, x[0], x[1], ref.V, ref.mu), 1.0, rtol=1e-9)
    # Far-off starts (exp overflow: the safeguarded path) and warm starts reach the same root.
    for start in (np.full(500, 400.0), np.full(500, -400.0), ref.lnv + 0.3):
        sol = law.solve_v(x[0], x[1], start)
        np.testing.assert_allclose(sol.lnv, ref.lnv, rtol=0, atol=1e-9)


def test_ilf_law_is_continuous_across_v_equal_1_and_zero_at_origin():
    law = PolyakovILF()
    # Points just inside and just outside the unit level set x'Px = 1 along one ray.
    d = np.array([1.0, -0.4])
    r1 = 1.0 / np.sqrt(d @ law.P @ d)
    e = np.stack([d * r1 * (1 - 1e-7), d * r1 * (1 + 1e-7)])
    u = law.step(0.0, e)
    assert abs(u[0] - u[1]) < 1e-5
    np.testing.assert_allclose(u[0], -(np.array(law.K) @ e[0]), rtol=1e-5)  # u = k x on V = 1
    assert law.step(0.0, np.zeros((1, 2)))[0] == 0.0


def test_zuo_patch_is_c1_and_keeps_u_finite_at_x1_zero():
    r, phi = 5 / 7, 1e-3
    x = np.array([phi * (1 - 1e-9), phi * (1 + 1e-9)])
    val, slope = patched_power(x, r, phi)
    assert abs(val[0] - val[1]) < 1e-9 and abs(slope[0] - slope[1]) < 1e-5
    np.testing.assert_allclose(val[1], phi**r, rtol=1e-8)
    u = Zuo().step(0.0, np.array([[0.0, 0.5], [1e-12, -0.5]]))
    assert np.all(np.isfinite(u)) and np.all(np.abs(u) < 10)


STATIC = [Twisting(), BhatBernstein(), PolyakovILF(), PolyakovExplicit(), Zuo()]


@pytest.mark.parametrize("law", STATIC, ids=lambda law: law.name)
def test_time_scaled_gains_are_the_time_scaling(law):
    """time_scaled(w) must be u_w(x) = w^2 u(x1, x2 / w): the same path w times faster."""
    e = RNG.normal(size=(64, 2)) * 3
    for w in (0.3, 2.5):
        fast = law.time_scaled(w)
        fast.reset()
        law.reset()
        np.testing.assert_allclose(
            fast.step(0.0, e), w**2 * law.step(0.0, e * [1, 1 / w]), rtol=1e-9, atol=1e-12
        )


def test_continuous_twisting_scaling_gives_the_same_path_faster():
    law, w = ContinuousTwisting(), 2.0
    slow = simulate_chain(law, [[1.0, 0.5 / w]], t_end=4.0, dt=1e-4, store_every=1)
    fast = simulate_chain(law.time_scaled(w), [[1.0, 0.5]], t_end=2.0, dt=0.5e-4, store_every=1)
    # x1_w(t) = x1(w t): same x1 samples at matching times (same number of Euler steps).
    np.testing.assert_allclose(fast.e[:, 0, 0], slow.e[:, 0, 0], atol=1e-9)


def test_continuous_twisting_integral_state_and_reset():
    law = ContinuousTwisting(k1=1.0, k2=1.0, k3=2.0, k4=1.0)
    e = np.array([[1.0, 1.0]])
    assert law.step(0.0, e)[0] == pytest.approx(-2.0)  # eta(0) = 0
    assert law.step(0.5, e)[0] == pytest.approx(-2.0 - 0.5 * 3.0)  # eta = -0.5 (k3 + k4)
    law.reset()
    assert law.step(7.0, e)[0] == pytest.approx(-2.0)


@pytest.mark.parametrize("law", [*STATIC, ContinuousTwisting()], ids=lambda law: law.name)
def test_batch_gains_equal_one_law_per_system(law):
    w = np.array([0.5, 1.0, 3.0])
    e = RNG.normal(size=(3, 2))
    batch = law.time_scaled(w)
    one = [law.time_scaled(float(wi)) for wi in w]
    for t in (0.0, 1e-3):
        u = batch.step(t, e)
        np.testing.assert_allclose(u, [o.step(t, e[i : i + 1])[0] for i, o in enumerate(one)], rtol=1e-12)


def test_tuning_hits_the_target_settling_time():
    (res,) = tune([Twisting()], target=6.0, x0=(1.0, 0.5))
    check = simulate_chain(res.law, [[1.0, 0.5]], t_end=10.0)
    assert abs(check.settling_time[0] - 6.0) < 0.05
    assert res.gains["r1"] == pytest.approx(res.w**2 * 1.0)


def test_tuning_reports_an_unreachable_target():
    with pytest.raises(ValueError, match="no time scale"):
        tune([BhatBernstein()], target=6.0, w_range=(1e-4, 2e-4), candidates=4, max_widen=0)
