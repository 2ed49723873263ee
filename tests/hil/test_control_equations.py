"""hil.laws.control against the paper's equations, computed independently in this file (the fast selection
that tools/mutate.py runs against hil/laws/control.py; tests/hil/test_control.py keeps the long simulations).

The reference is the two-point Hermite closed form of Prop. 3.4 written out here with numpy's
Polynomial (not hil.laws.tbg's tables): h_k(t) = tau^(k-1) s^(k-1)/(k-1)! (1-s)^(n+1) sum_{m=0}^{n+1-k}
C(n+m, m) s^m, s = (t - t_i)/tau_s, held at its t_i values before t_i and 0 from t_f on (19). Closed
loops are integrated by scipy's solve_ivp (continuous law) or by the exact zero-order-hold / forward-Euler
discretization built here from scipy.linalg.expm.
"""

from __future__ import annotations

import re
from math import comb, factorial

import numpy as np
import pytest
import scipy.linalg
from numpy.polynomial import Polynomial
from scipy.integrate import solve_ivp

from hil.laws.control import (
    Sampling,
    TBGLemma,
    TBGLinear,
    TBGSuperTwisting,
    chain_matrices,
    check_hurwitz,
    closed_loop_poles,
    gains_from_poles,
)
from hil.laws.tbg import tbg_optimal, tbg_poly


class Hermite:
    """Prop. 3.4's h_1..h_n in closed form; `table(t)[j, k-1]` = h_k^(j)(t), j = 0..n."""

    def __init__(self, n: int, tau: float, t_i: float = 0.0) -> None:
        self.n, self.tau, self.t_i = n, tau, t_i
        s, one_minus = Polynomial([0.0, 1.0]), Polynomial([1.0, -1.0])
        self.h = []
        for k in range(1, n + 1):
            q = sum((comb(n + m, m) * s**m for m in range(n + 2 - k)), Polynomial([0.0]))
            self.h.append(tau ** (k - 1) / factorial(k - 1) * s ** (k - 1) * one_minus ** (n + 1) * q)

    def table(self, t: float) -> np.ndarray:
        s = (t - self.t_i) / self.tau
        if s >= 1.0:
            return np.zeros((self.n + 1, self.n))
        s = max(s, 0.0)
        return np.array([[hk.deriv(j)(s) / self.tau**j for hk in self.h] for j in range(self.n + 1)])

    def H(self, t: float) -> np.ndarray:
        return self.table(t)[: self.n]

    def K_t(self, t: float) -> np.ndarray:
        return self.table(t)[self.n]


def _chain_rhs(law, n: int):  # type: ignore[no-untyped-def]
    def f(t: float, x: np.ndarray) -> np.ndarray:
        return np.append(x[1:], float(law.step(t, x)))

    return f


# -- the chain and its gains ---------------------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 2, 4])
def test_the_chain_matrices_are_the_integrator_chain_of_equation_1(n: int) -> None:
    A, B = chain_matrices(n)
    e = np.arange(1.0, n + 1)
    np.testing.assert_array_equal(A @ e, np.append(e[1:], 0.0))  # e_j' = e_{j+1}, e_n' = u
    np.testing.assert_array_equal(B[:, 0], np.eye(n)[-1])
    assert A.shape == (n, n) and B.shape == (n, 1)


def test_closed_loop_poles_are_the_roots_of_the_characteristic_polynomial() -> None:
    """A - B K is a companion matrix: det(sI - A + BK) = s^n + K_{n-1} s^(n-1) + ... + K_0."""
    rng = np.random.default_rng(7)
    for n in (1, 2, 3, 5):
        K = rng.uniform(-3.0, 5.0, n)
        roots = np.roots(np.concatenate([[1.0], K[::-1]]))
        np.testing.assert_allclose(np.sort_complex(closed_loop_poles(K)), np.sort_complex(roots), atol=1e-9)


@pytest.mark.parametrize(
    ("K", "why"),
    [([0.0, 1.0], "a pole at 0"), ([1.0, 0.0], "poles at +-i"), ([0.0], "a pole at 0, n = 1")],
)
def test_gains_with_poles_on_the_imaginary_axis_are_refused(K: list[float], why: str) -> None:
    """Theorem 3.2 needs eigenvalues with negative real parts: the boundary is not stabilizing."""
    with pytest.raises(ValueError, match="is not stabilizing"):
        check_hurwitz(K)


def test_a_refused_gain_names_itself_its_eigenvalues_and_the_fix() -> None:
    with pytest.raises(ValueError) as info:
        check_hurwitz([-2.0, 1.0], "K_fr")  # s^2 + s - 2 = (s + 2)(s - 1)
    msg = str(info.value)
    assert msg.startswith("K_fr = [-2.0, 1.0] is not stabilizing: A - B K_fr has eigenvalues ")
    assert "1.0" in msg and "-2.0" in msg
    assert "s^n + K_fr[n-1] s^(n-1) + ... + K_fr[0] Hurwitz" in msg
    assert "(use gains_from_poles, e.g. poles [-1, -2] give [2, 3])" in msg


@pytest.mark.parametrize("bad", [[np.inf, 3.0], [2.0, np.nan]])
def test_non_finite_gains_are_refused_by_name(bad: list[float]) -> None:
    with pytest.raises(ValueError, match=r"^K_f = \[.*\]: gains must be finite numbers$"):
        check_hurwitz(bad)


def test_hurwitz_gains_come_back_as_a_float_array_and_no_gains_are_accepted() -> None:
    K = check_hurwitz([2, 3])
    assert K.dtype == float and K.tolist() == [2.0, 3.0]
    assert check_hurwitz(5.0).tolist() == [5.0]
    assert check_hurwitz([]).size == 0  # Theorem 3.3's empty K_fr for n = 1


# -- Theorem 3.2, (10) ---------------------------------------------------------------------------------


def test_the_linear_law_is_equation_10_before_during_and_after_the_move() -> None:
    """u = K_t(t) e_i - K_f (e - H(t) e_i) with the closed-form H, K_t; before t_i H = I, K_t = 0, and
    from t_f on u = -K_f e. Times on both halves of [t_i, t_f] (the law switches expansions at s = 1/2)."""
    n, tau, t_i = 3, 2.0, 0.5
    ref = Hermite(n, tau, t_i)
    K_f = np.array([6.0, 11.0, 6.0])
    e_i = np.array([1.5, -0.4, 0.25])
    law = TBGLinear(tbg_poly(n, tau, t_i), K_f, e_i)
    rng = np.random.default_rng(3)
    for t in (-1.0, 0.5, 0.9, 1.5, 1.6, 2.3, 2.499, 2.5, 4.0):
        e = rng.normal(size=n)
        expected = ref.K_t(t) @ e_i - K_f @ (e - ref.H(t) @ e_i)
        assert float(law.step(t, e)) == pytest.approx(expected, rel=1e-9, abs=1e-9), t
        h, ff = law.reference(t)
        np.testing.assert_allclose(h, ref.H(t) @ e_i, atol=1e-10)
        assert float(ff) == pytest.approx(ref.K_t(t) @ e_i, abs=1e-9)
    assert law.t_f == 2.5


def test_the_linear_law_takes_a_batch_of_initial_errors() -> None:
    n, tau = 2, 3.0
    ref = Hermite(n, tau)
    e_i = np.array([[1.0, 0.0], [-2.0, 0.5], [0.3, -4.0]])
    e = np.array([[0.2, 0.1], [-1.0, 0.0], [0.0, -2.0]])
    law = TBGLinear(tbg_optimal(n, tau, 5), [2.0, 3.0], e_i)  # degree 2n+1: Prop. 3.4's polynomials
    for t in (0.4, 2.0):
        u = law.step(t, e)
        assert u.shape == (3,)
        for b in range(3):
            expected = ref.K_t(t) @ e_i[b] - np.array([2.0, 3.0]) @ (e[b] - ref.H(t) @ e_i[b])
            assert u[b] == pytest.approx(expected, rel=1e-9, abs=1e-9)
    h, ff = law.reference(5.0)  # past t_f: still one (zero) reference row per system
    assert h.shape == (3, 2) and ff.shape == (3,) and not h.any() and not ff.any()


def test_the_tracking_error_obeys_equation_11() -> None:
    """Continuous closed loop (solve_ivp) from e(t_i) = e_i + eps_0: e(t) = H(t) e_i + exp((A - B K_f) t)
    eps_0, before and after t_f (11); and from eps_0 = 0, e_1 = e_i (1 - 3 s^2 + 2 s^3) for n = 1."""
    n, tau = 2, 1.5
    ref = Hermite(n, tau)
    K_f = np.array([2.0, 3.0])
    e_i, eps0 = np.array([1.0, -0.5]), np.array([0.3, -0.2])
    law = TBGLinear(tbg_poly(n, tau), K_f, e_i)
    A, B = chain_matrices(n)
    t_eval = np.array([0.2, 0.7, 1.1, 1.5, 2.5])
    sol = solve_ivp(_chain_rhs(law, n), (0.0, 2.5), e_i + eps0, t_eval=t_eval, rtol=1e-10, atol=1e-12)
    for t, x in zip(sol.t, sol.y.T, strict=True):
        expected = ref.H(t) @ e_i + scipy.linalg.expm((A - B @ K_f[None, :]) * t) @ eps0
        np.testing.assert_allclose(x, expected, atol=1e-7)

    one = TBGLinear(tbg_poly(1, tau), [4.0], [2.0])
    sol = solve_ivp(_chain_rhs(one, 1), (0.0, tau), [2.0], t_eval=t_eval[:3], rtol=1e-10, atol=1e-12)
    s = t_eval[:3] / tau
    np.testing.assert_allclose(sol.y[0], 2.0 * (1 - 3 * s**2 + 2 * s**3), atol=1e-8)


def test_a_wrong_sized_gain_or_initial_error_is_refused() -> None:
    with pytest.raises(ValueError, match=r"^K_f has 3 gains, the TBG has order n = 2$"):
        TBGLinear(tbg_poly(2, 1.0), [6.0, 11.0, 6.0], [1.0, 0.0])
    with pytest.raises(ValueError, match=r"^e_i has 3 entries per system, the TBG has order n = 2$"):
        TBGLinear(tbg_poly(2, 1.0), [2.0, 3.0], [1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"^K_f has 1 gains, the TBG has order n = 2$"):
        TBGLemma(tbg_poly(2, 1.0), [2.0])


# -- Sampling ------------------------------------------------------------------------------------------


def test_zoh_sampling_takes_the_feed_forward_at_mid_step() -> None:
    n, tau, dt = 2, 1.0, 0.1
    ref = Hermite(n, tau)
    e_i = np.array([1.0, 0.5])
    law = TBGLinear(tbg_poly(n, tau), [2.0, 3.0], e_i, Sampling(dt, "zoh"))
    for t in (0.0, 0.3, 0.62, 0.96):  # 0.96 + dt/2 is past t_f: no feed-forward
        h, ff = law.reference(t)
        np.testing.assert_allclose(h, ref.H(t) @ e_i, atol=1e-10)
        assert float(ff) == pytest.approx(ref.K_t(t + dt / 2) @ e_i, abs=1e-9)


def test_euler_sampling_takes_row_j_at_j_half_steps() -> None:
    """Row j of the reference (derivative j, j = 0..n) at t + j dt/2; rows past t_f are 0."""
    n, tau, dt, t_i = 3, 1.0, 0.08, 0.25
    ref = Hermite(n, tau, t_i)
    e_i = np.array([1.0, -0.5, 2.0])
    law = TBGLinear(tbg_poly(n, tau, t_i), [6.0, 11.0, 6.0], e_i, Sampling(dt, "euler"))
    # 1.13: row 3 at t_f; 1.2: rows 2, 3 past it; 1.22: only row 0 (H e_i itself) still before t_f
    for t in (0.0, 0.22, 0.5, 1.0, 1.13, 1.2, 1.22, 1.25, 2.0):
        h, ff = law.reference(t)
        rows = [ref.table(t + j * dt / 2)[j] @ e_i for j in range(n + 1)]
        np.testing.assert_allclose(np.append(h, ff), rows, atol=1e-9, err_msg=str(t))


def _zoh_run(law, e_i: np.ndarray, dt: float, steps: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The exact chain under a zero-order hold: e_{k+1} = Ad e_k + Bd u_k, Ad, Bd from expm."""
    n = e_i.size
    A, B = chain_matrices(n)
    M = scipy.linalg.expm(np.block([[A, B], [np.zeros((1, n + 1))]]) * dt)
    Ad, Bd = M[:n, :n], M[:n, n]
    e = e_i.copy()
    for k in range(steps):
        e = Ad @ e + Bd * float(law.step(k * dt, e))
    return e


def _euler_run(law, e_i: np.ndarray, dt: float, steps: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    e = e_i.copy()
    for k in range(steps):
        e = e + dt * np.append(e[1:], float(law.step(k * dt, e)))
    return e


@pytest.mark.parametrize(("plant", "run"), [("zoh", _zoh_run), ("euler", _euler_run)])
def test_sampling_removes_the_first_order_miss_at_t_f(plant: str, run) -> None:  # type: ignore[no-untyped-def]
    """The naive law misses t_f by O(dt ||e_i||); sampled for its plant, by O(dt^2): halving dt halves
    the naive miss and quarters the sampled one (measured at dt = 0.02 and 0.01)."""
    n, tau = 2, 1.0
    e_i = np.array([1.0, 0.0])
    misses = {}
    for dt in (0.02, 0.01):
        steps = round(tau / dt)
        for sampled in (False, True):
            law = TBGLinear(tbg_poly(n, tau), [2.0, 3.0], e_i, Sampling(dt, plant) if sampled else None)
            misses[dt, sampled] = np.linalg.norm(run(law, e_i, dt, steps))
    assert 1.7 < misses[0.02, False] / misses[0.01, False] < 2.3
    assert 3.4 < misses[0.02, True] / misses[0.01, True] < 4.6
    assert misses[0.01, True] < misses[0.01, False] / 10


def test_sampling_refuses_bad_steps_and_plants_with_the_fix() -> None:
    for dt in (0.0, -1e-3, np.inf, np.nan):
        with pytest.raises(ValueError, match=r"^sampling dt = .*: the sample time must be > 0 \[s\]$"):
            Sampling(dt)
    with pytest.raises(ValueError, match=r"^sampling plant = 'tustin': use 'zoh' or 'euler'$"):
        Sampling(1e-3, "tustin")
    assert Sampling(1e-3).plant == "zoh"


# -- Theorem 3.3, (12) ---------------------------------------------------------------------------------


def _st_expected(ref: Hermite, e_i, K_fr, k1, k2, calls):  # type: ignore[no-untyped-def]
    """(12) written out: s = [K_fr, 1] eps, u = K_t e_i - K_fr eps_2:n - k1 |s|^1/2 sign s + v, with
    v' = -k2 sign(s) by explicit Euler on the previous step's s."""
    v, s_prev, t_prev, out = 0.0, 0.0, None, []
    for t, e in calls:
        if t_prev is not None:
            v += -k2 * np.sign(s_prev) * (t - t_prev)
        eps = e - ref.H(t) @ e_i
        s = np.append(K_fr, 1.0) @ eps
        out.append(ref.K_t(t) @ e_i - np.asarray(K_fr) @ eps[1:] - k1 * np.sqrt(abs(s)) * np.sign(s) + v)
        s_prev, t_prev = s, t
    return out


def test_the_super_twisting_law_is_equation_12_step_by_step() -> None:
    n, tau = 3, 2.0
    ref = Hermite(n, tau)
    e_i, K_fr, k1, k2 = np.array([5.0, -3.0, 3.0]), [6.0, 5.0], 5.0, 3.0
    rng = np.random.default_rng(11)
    times = [0.0, 0.01, 0.03, 0.5, 1.2, 1.9, 2.1, 2.4]
    calls = [(t, ref.H(t) @ e_i + rng.normal(scale=0.3, size=n)) for t in times]
    law = TBGSuperTwisting(tbg_poly(n, tau), k1, k2, K_fr, e_i)
    got = [float(law.step(t, e)) for t, e in calls]
    np.testing.assert_allclose(got, _st_expected(ref, e_i, K_fr, k1, k2, calls), rtol=1e-9, atol=1e-9)
    law.reset()  # v = 0 and no previous step: the same sequence again
    np.testing.assert_allclose([float(law.step(t, e)) for t, e in calls], got, rtol=0, atol=1e-12)
    assert law.t_f == 2.0


def test_the_super_twisting_integral_starts_at_zero_and_integrates_minus_k2_sign_s() -> None:
    tbg = tbg_poly(1, 1.0)
    law = TBGSuperTwisting(tbg, 4.0, 2.0, [], [1.0])
    law.step(0.0, np.array([1.5]))  # s = +0.5
    assert law.v == 0.0
    law.step(0.1, np.array([1.5]))
    assert law.v == pytest.approx(-2.0 * 0.1)
    law.step(0.25, np.array([0.0]))  # the previous s was > 0
    assert law.v == pytest.approx(-2.0 * 0.25)
    law.step(0.5, np.array([0.0]))  # now s < 0: v climbs back
    assert law.v == pytest.approx(-2.0 * 0.25 + 2.0 * 0.25)


def test_while_saturated_the_integral_only_moves_back() -> None:
    """Anti-windup: with windup = +1 (output saturated high) a rising v is held, a falling v is not."""
    law = TBGSuperTwisting(tbg_poly(1, 1.0), 4.0, 2.0, [], [0.0])
    law.step(0.0, np.array([-1.0]))  # s < 0: v would rise
    law.windup = 1.0
    law.step(0.1, np.array([1.0]))
    assert law.v == 0.0
    law.step(0.2, np.array([1.0]))  # s > 0 before: v falls, allowed
    assert law.v == pytest.approx(-0.2)
    law.windup = -1.0
    law.step(0.3, np.array([1.0]))
    assert law.v == pytest.approx(-0.2)
    law.reset()
    assert (law.v, law.windup) == (0.0, 0.0)


def test_the_super_twisting_integral_cancels_a_constant_disturbance() -> None:
    """(15): with rho constant, varrho = v + rho -> 0 and s -> 0 in finite time, so v -> -rho and the
    state is at the origin half a move after t_f (forward Euler, dt = 1 ms)."""
    n, tau, dt, rho = 2, 2.0, 1e-3, 1.5
    e_i = np.array([1.0, 0.0])
    law = TBGSuperTwisting(tbg_optimal(n, tau, 8), 5.0, 3.0, [2.0], e_i)
    e = e_i.copy()
    steps = round(1.5 * tau / dt)
    for k in range(steps):
        e = e + dt * np.append(e[1:], float(law.step(k * dt, e)) + rho)
    assert float(law.v) == pytest.approx(-rho, abs=0.02)
    assert np.linalg.norm(e) < 5e-3


def test_super_twisting_gains_and_surface_are_checked_with_their_values() -> None:
    with pytest.raises(
        ValueError, match=r"^k1 = 0\.0, k2 = 1\.0: the super-twisting gains must both be > 0$"
    ):
        TBGSuperTwisting(tbg_poly(2, 1.0), 0.0, 1.0, [2.0], [1.0, 0.0])
    with pytest.raises(ValueError, match=r"^K_fr = \[-1\.0\] is not stabilizing"):
        TBGSuperTwisting(tbg_poly(2, 1.0), 1.0, 1.0, [-1.0], [1.0, 0.0])
    with pytest.raises(ValueError, match=r"^K_fr has 0 gains; for order n = 2 it needs n - 1 = 1$"):
        TBGSuperTwisting(tbg_poly(2, 1.0), 1.0, 1.0, [], [1.0, 0.0])
    law = TBGSuperTwisting(tbg_poly(2, 1.0), 2, 3, [4], [1.0, 0.0])
    assert (law.k1, law.k2, law.K_fr.tolist()) == (2.0, 3.0, [4.0])


# -- Lemma 3.1, (7) ------------------------------------------------------------------------------------


def test_the_lemma_gain_is_K_t_times_H_inverse() -> None:
    n, tau = 2, 3.0
    ref = Hermite(n, tau)
    law = TBGLemma(tbg_poly(n, tau), [2.0, 3.0])
    for t in (0.0, 0.4, 1.3, 2.2):
        np.testing.assert_allclose(law.gain(t), ref.K_t(t) @ np.linalg.inv(ref.H(t)), rtol=1e-8)
        e = np.array([0.3, -1.2])
        assert float(law.step(t, e)) == pytest.approx(ref.K_t(t) @ np.linalg.solve(ref.H(t), e), rel=1e-8)
    assert law.t_f == 3.0


def test_the_lemma_switches_to_regulation_where_H_is_ill_conditioned_and_from_t_f() -> None:
    """cond(H(t)) (closed form) grows without bound toward t_f; past max_cond the law is -K_f e."""
    n, tau, max_cond = 2, 1.0, 50.0
    ref = Hermite(n, tau)
    law = TBGLemma(tbg_poly(n, tau), [2.0, 3.0], max_cond=max_cond)
    e = np.array([0.7, -0.1])
    switched = 0
    for t in [*np.linspace(0.0, 0.98, 50), 1.0, 1.2]:
        regulating = t >= tau or np.linalg.cond(ref.H(t)) > max_cond
        assert (law.gain(t) is None) == regulating, t
        if regulating:
            assert float(law.step(t, e)) == pytest.approx(-(2.0 * 0.7 + 3.0 * -0.1))
            switched += t < tau
    assert switched >= 3  # the condition number, not only t_f, switched it
    assert TBGLemma(tbg_poly(n, tau), [2.0, 3.0]).max_cond == 1e6


def test_the_lemma_law_drives_the_chain_along_h_1() -> None:
    """(8) for n = 1: under u = (h_1'/h_1) e the solution is e(t) = e_i h_1(t) (solve_ivp), until t_f."""
    tau = 2.0
    ref = Hermite(1, tau)
    law = TBGLemma(tbg_poly(1, tau), [1.0])
    t_eval = np.array([0.3, 1.0, 1.6, 1.9])
    sol = solve_ivp(_chain_rhs(law, 1), (0.0, 1.9), [-1.5], t_eval=t_eval, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(sol.y[0], [-1.5 * ref.H(t)[0, 0] for t in t_eval], atol=1e-8)


def _h_near_t_f(u: float, tau: float) -> np.ndarray:
    """Rows 0, 1 of Prop. 3.4's H for n = 2 in u = (t_f - t)/tau, where no terms cancel (see test_tbg)."""
    return np.array(
        [
            [10 * u**3 - 15 * u**4 + 6 * u**5, tau * (4 * u**3 - 7 * u**4 + 3 * u**5)],
            [-(30 * u**2 - 60 * u**3 + 30 * u**4) / tau, -(12 * u**2 - 28 * u**3 + 15 * u**4)],
        ]
    )


@pytest.mark.parametrize("sampling", [None, Sampling(1e-5, "euler")])
def test_close_to_t_f_the_laws_reference_keeps_its_relative_accuracy(sampling: Sampling | None) -> None:
    """H(t) e_i ~ (t_f - t)^3 near t_f: evaluated about s = 1, it stays accurate relative to its size
    (the sum in powers of s would cancel O(1) terms and lose ~1e-4 at 1e-4 tau_s before t_f)."""
    tau, t_i = 3.0, 1.0
    e_i = np.array([1.0, 0.0])
    law = TBGLinear(tbg_poly(2, tau, t_i), [2.0, 3.0], e_i, sampling)
    half = 0.0 if sampling is None else sampling.dt / 2
    for u in (0.2, 1e-3, 1e-4):
        t = t_i + tau * (1 - u) - 2 * half
        h, _ = law.reference(t)
        rows = [_h_near_t_f((t_i + tau - (t + j * half)) / tau, tau)[j] @ e_i for j in range(2)]
        np.testing.assert_allclose(h, rows, rtol=1e-9)


def test_a_refused_gains_eigenvalues_are_shown_to_4_decimals() -> None:
    """K = [-1, 1]: s^2 + s - 1 has the roots (-1 +- sqrt 5)/2 = 0.6180..., -1.6180..."""
    with pytest.raises(ValueError) as info:
        check_hurwitz([-1.0, 1.0])
    shown = sorted(float(v) for v in re.findall(r"-?\d+\.\d+", str(info.value).split("eigenvalues")[1])[:2])
    assert shown == [-1.618, 0.618]


def test_the_laws_name_K_f_when_they_refuse_it() -> None:
    for make in (
        lambda K: TBGLinear(tbg_poly(2, 1.0), K, [1.0, 0.0]),
        lambda K: TBGLemma(tbg_poly(2, 1.0), K),
    ):
        with pytest.raises(ValueError, match=r"^K_f = \[-1\.0, 3\.0\] is not stabilizing: A - B K_f has"):
            make([-1.0, 3.0])


def test_the_super_twisting_law_follows_its_sampling() -> None:
    """Theorem 3.3's law on a zero-order-hold plant takes the feed-forward at mid-step, as (10) does."""
    n, tau, dt = 2, 1.0, 0.1
    ref = Hermite(n, tau)
    e_i = np.array([1.0, 0.5])
    law = TBGSuperTwisting(tbg_poly(n, tau), 5.0, 3.0, [2.0], e_i, Sampling(dt, "zoh"))
    h, ff = law.reference(0.3)
    np.testing.assert_allclose(h, ref.H(0.3) @ e_i, atol=1e-10)
    assert float(ff) == pytest.approx(ref.K_t(0.3 + dt / 2) @ e_i, abs=1e-9)


def test_conjugate_poles_rounded_to_12_digits_are_still_conjugates() -> None:
    """The conjugate check is relative to the polynomial's size: (s + 30 -+ 40 j)(s + 50) has
    coefficients up to 1.25e5, and an imaginary part 1e-10 off leaves only ~1e-7 of imaginary residue."""
    K = gains_from_poles([-30 + 40j, -30 - 40.0000000001j, -50.0])
    np.testing.assert_allclose(K, [125000.0, 5500.0, 110.0], rtol=1e-9)  # (s^2 + 60 s + 2500)(s + 50)
