"""TBG synthesis: condition (5), Prop. 3.4's closed form, Prop. 3.5's optimality."""

import math
import re
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hil.laws.tbg import prop34_closed_form, prop34_normalized, tbg_optimal, tbg_poly


@pytest.mark.parametrize("n", range(1, 9))
@pytest.mark.parametrize("t_i", [0.0, 1e4])
def test_condition_5_prop34_and_prop35(n: int, t_i: float) -> None:
    for tbg in [tbg_poly(n, 3.0, t_i)] + [
        tbg_optimal(n, 3.0, 2 * n + 1 + extra, t_i=t_i) for extra in (1, 3, 6)
    ]:
        assert tbg.boundary_residual() <= 1e-9, (tbg.kind, tbg.degree)
        # both stored expansions are one polynomial (relative to its size)
        assert tbg.expansion_mismatch() <= 1e-7


@pytest.mark.parametrize("n", range(1, 9))
def test_prop34_matches_two_point_hermite_closed_form_exactly(n: int) -> None:
    exact = prop34_normalized(n)
    for k in range(1, n + 1):
        assert exact[k - 1] == prop34_closed_form(n, k)


def test_degree5_h1_for_n2() -> None:
    assert prop34_normalized(2)[0] == [Fraction(v) for v in (1, 0, 0, -10, 15, -6)]
    tbg = tbg_poly(2, 6.0)
    np.testing.assert_array_equal(tbg.coeffs[0], [1, 0, 0, -10, 15, -6])


def test_H_is_identity_at_t_i_and_zero_from_t_f_on() -> None:
    tbg = tbg_optimal(3, 2.5, 10, t_i=1e4)
    np.testing.assert_allclose(tbg.H(1e4), np.eye(3), atol=1e-12)
    assert np.all(tbg.H(1e4 + 2.5) == 0) and np.all(tbg.K_t(1e4 + 7.0) == 0)
    # continuity at t_f from the left
    assert np.abs(tbg.derivatives(1e4 + 2.5 - 1e-9)).max() < 1e-6


def test_derivative_rows_are_derivatives_of_each_other() -> None:
    """Row j+1 of derivatives() is d/dt of row j (checked by central differences)."""
    tbg = tbg_optimal(3, 4.0, 9)
    t = np.linspace(0.3, 3.7, 9)
    h = 1e-5
    num = (tbg.derivatives(t + h) - tbg.derivatives(t - h)) / (2 * h)
    np.testing.assert_allclose(num[:, :-1, :], tbg.derivatives(t)[:, 1:, :], rtol=1e-6, atol=1e-6)


def test_scalar_and_array_evaluation_agree() -> None:
    tbg = tbg_optimal(2, 3.0, 8)
    t = np.linspace(-1.0, 4.0, 23)
    arr = tbg.derivatives(t)
    for k, tk in enumerate(t):
        np.testing.assert_array_equal(arr[k], tbg.derivatives(float(tk)))
    e_i = np.array([0.7, -0.2])
    ref, ff = tbg.reference(t, e_i)
    np.testing.assert_allclose(ref, np.einsum("tjk,k->tj", tbg.H(t), e_i), atol=1e-14)
    np.testing.assert_allclose(ff, tbg.K_t(t) @ e_i, atol=1e-14)


@pytest.mark.parametrize("n", [1, 2, 3])
def test_prop35_cost_never_exceeds_prop34_and_equals_it_at_2n_plus_1(n: int) -> None:
    rng = np.random.default_rng(n)
    for _ in range(5):
        e_i = rng.normal(size=n)
        A = rng.normal(size=(n, n))
        Q = A @ A.T  # positive semi-definite
        R = float(rng.uniform(0.1, 3))
        j34 = tbg_poly(n, 2.0).cost(e_i, Q, R)
        assert tbg_optimal(n, 2.0, 2 * n + 1, Q, R).cost(e_i) == pytest.approx(j34, rel=1e-12)
        prev = j34
        for degree in range(2 * n + 2, 2 * n + 7):
            j = tbg_optimal(n, 2.0, degree, Q, R).cost(e_i)
            assert j <= prev * (1 + 1e-10)
            prev = j


def test_prop35_matches_an_independent_kkt_solve() -> None:
    """Minimize (22) subject to (23) by its KKT system in the monomial basis of s (scipy-free, direct)."""
    n, tau, S, R = 2, 3.0, 8, 0.5
    Q = np.diag([2.0, 0.3])
    e_i = np.array([1.0, 0.4])
    x, w = np.polynomial.legendre.leggauss(40)
    s, w = (x + 1) / 2, w / 2
    m = np.arange(S + 1)

    def dpow(j: int) -> np.ndarray:  # d^j/dt^j of s^m at the nodes, (S+1, nodes)
        from math import perm

        return np.array([perm(mm, j) * s ** max(mm - j, 0) * (mm >= j) for mm in m]) * tau**-j

    G = [dpow(j) for j in range(n + 1)]
    T = tau * (
        sum(Q[a, b] * (G[a] * w) @ G[b].T for a in range(n) for b in range(n)) + R * (G[n] * w) @ G[n].T
    )
    # constraints on p = sum e_ik h_k: derivative j at s=0 is e_i[j] (j < n), 0 for j = n; all zero at s=1
    from math import perm

    rows, rhs = [], []
    for j in range(n + 1):
        rows.append([perm(mm, j) * (mm == j) * tau**-j for mm in m])
        rhs.append(e_i[j] if j < n else 0.0)
        rows.append([perm(mm, j) * (mm >= j) * tau**-j for mm in m])
        rhs.append(0.0)
    C = np.array(rows, dtype=float)
    kkt = np.block([[2 * T, C.T], [C, np.zeros((len(rows), len(rows)))]])
    p = np.linalg.solve(kkt, np.concatenate([np.zeros(S + 1), rhs]))[: S + 1]
    j_kkt = p @ T @ p
    assert tbg_optimal(n, tau, S, Q, R).cost(e_i) == pytest.approx(j_kkt, rel=1e-8)


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(1, 6),
    tau=st.floats(0.2, 50.0),
    t_i=st.floats(-1e4, 1e5),
    extra=st.integers(0, 4),
    e=st.lists(st.floats(-1e3, 1e3), min_size=6, max_size=6),
)
def test_property_reference_starts_at_e_i_and_ends_at_zero(n, tau, t_i, extra, e) -> None:
    tbg = tbg_optimal(n, tau, 2 * n + 1 + extra, t_i=t_i)
    e_i = np.array(e[:n])
    assert tbg.boundary_residual() <= 1e-9
    ref0, _ff0 = tbg.reference(t_i, e_i)
    scale = max(1.0, np.abs(e_i).max())
    np.testing.assert_allclose(ref0, e_i, atol=1e-9 * scale)
    ref_f, ff_f = tbg.reference(t_i + tau, e_i)
    assert np.all(ref_f == 0) and ff_f == 0


@pytest.mark.parametrize(
    "call",
    [
        lambda: tbg_poly(0, 1.0),
        lambda: tbg_poly(2, 0.0),
        lambda: tbg_poly(2, -1.0),
        lambda: tbg_optimal(2, 1.0, 4),
        lambda: tbg_optimal(2, 1.0, 8, R=0.0),
        lambda: tbg_optimal(2, 1.0, 8, Q=np.diag([1.0, -1.0])),
    ],
)
def test_bad_parameters_are_refused(call) -> None:
    with pytest.raises(ValueError):
        call()


@pytest.mark.parametrize("make", [lambda: tbg_poly(2, 3.0, t_i=1.0), lambda: tbg_optimal(2, 3.0, 7, t_i=1.0)])
def test_before_t_i_the_reference_holds_e_i_with_no_feed_forward(make) -> None:  # type: ignore[no-untyped-def]
    """Issue 17 survivor (the TBG extrapolating before t_i): condition (5) at t_i is H(t_i) = I, and
    before the move starts nothing moves: e = e_i, de/dt = 0, K_t e_i = 0 (the polynomial extrapolated
    to s < 0 gives neither)."""
    tbg = make()
    e_i = np.array([-np.pi, 0.4])
    e, v = tbg.reference(np.array([-5.0, 0.0, 0.5, 0.999, 1.0]), e_i)
    np.testing.assert_allclose(e, np.tile(e_i, (5, 1)), atol=1e-12)
    np.testing.assert_allclose(v, tbg.reference(1.0, e_i)[1], atol=1e-12)
    e_in, _ = tbg.reference(1.5, e_i)
    assert np.abs(e_in - e_i).max() > 1e-3  # after t_i it does move


def test_the_profile_tables_are_the_reference_polynomial_and_its_derivatives() -> None:
    """profile(e_i): row j is the j-th t-derivative of p = sum_k e_ik h_k in powers of s (about t_i) and
    of s - 1 (about t_f). Checked against polynomial calculus (d/dt = d/ds / tau_s), H(t_i) = I, (19) at
    t_f, and reference()."""
    from numpy.polynomial import polynomial as P

    tbg = tbg_optimal(2, 3.0, 8, t_i=0.5)
    e_i = np.array([-math.pi, 0.3])
    about_0, about_1 = tbg.profile(e_i)
    S = tbg.degree
    for table in (about_0, about_1):
        for j in range(tbg.n):
            np.testing.assert_allclose(P.polyder(table[j]) / tbg.tau_s, table[j + 1][:S], atol=1e-9)
            assert table[j + 1][S] == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(about_0[: tbg.n, 0], e_i, atol=1e-12)  # p(t_i) = e_i1, p'(t_i) = e_i2
    np.testing.assert_allclose(about_1[: tbg.n, 0], 0.0, atol=1e-9)  # p and p' vanish at t_f
    s = np.linspace(0.0, 1.0, 7)
    e_ref, u_ff = tbg.reference(tbg.t_i + s * tbg.tau_s - 1e-12, e_i)
    for j in range(tbg.n + 1):
        np.testing.assert_allclose(P.polyval(s, about_0[j]), P.polyval(s - 1.0, about_1[j]), atol=1e-9)
    np.testing.assert_allclose(P.polyval(s[:-1], about_0[0]), np.asarray(e_ref)[:-1, 0], atol=1e-9)
    np.testing.assert_allclose(P.polyval(s[:-1], about_0[tbg.n]), np.asarray(u_ff)[:-1], atol=1e-8)


def test_peak_u_is_the_largest_nominal_input_on_a_dense_grid() -> None:
    tbg = tbg_optimal(2, 3.0, 8)
    e_i = np.array([-math.pi, 0.0])
    t = np.linspace(tbg.t_i, tbg.t_f - 1e-9, 40001)
    dense = float(np.max(np.abs(np.asarray(tbg.reference(t, e_i)[1]))))
    assert tbg.peak_u(e_i) == pytest.approx(dense, rel=1e-4)
    assert tbg.peak_u(2 * e_i) == pytest.approx(2 * tbg.peak_u(e_i), rel=1e-12)  # linear in e_i
    assert tbg_poly(2, 1.5).peak_u(e_i) == pytest.approx(
        4 * tbg_poly(2, 3.0).peak_u(e_i), rel=1e-9
    )  # 1/tau^2


def test_a_shifted_tbg_is_the_same_tbg_later() -> None:
    tbg = tbg_optimal(2, 3.0, 8, t_i=0.25)
    later = tbg.shifted(5.0)
    assert (later.t_i, later.t_f, later.tau_s) == (5.0, 8.0, 3.0)
    assert (later.kind, later.degree, later.n) == (tbg.kind, tbg.degree, tbg.n)
    t = np.linspace(0.0, 4.0, 33)
    e_i = np.array([1.0, -0.5])
    for a, b in zip(tbg.reference(0.25 + t, e_i), later.reference(5.0 + t, e_i), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-12)
    assert later.cost(e_i) == pytest.approx(tbg.cost(e_i), rel=1e-12)


@pytest.mark.parametrize(
    ("n", "tau_s", "message"),
    [
        (0, 3.0, "order n = 0: the chain order must be a whole number >= 1"),
        (1.5, 3.0, "whole number"),
        (2, 0.0, "tau_s = 0.0: the settling time must be a finite number > 0 [s]"),
        (2, math.inf, "finite number > 0"),
        (2, 1e151, "out of floating-point range for order 2"),
        (2, 1e-151, "use a settling time of ordinary size"),
    ],
)
def test_bad_orders_and_settling_times_say_what_and_how_to_fix(n: float, tau_s: float, message: str) -> None:
    with pytest.raises(ValueError, match=re.escape(message)):
        tbg_poly(n, tau_s)  # type: ignore[arg-type]


def test_settling_times_just_inside_floating_point_range_build() -> None:
    assert tbg_poly(2, 1e149).tau_s == 1e149 and tbg_poly(2, 1e-149).tau_s == 1e-149


def test_the_default_cost_is_that_of_the_first_unit_initial_condition() -> None:
    """cost() with no e_i is J of (21) for e_i = (1, 0, ..., 0), i.e. of h_1 alone."""
    tbg = tbg_optimal(3, 2.0, 9)
    assert tbg.cost() == pytest.approx(tbg.cost(np.array([1.0, 0.0, 0.0])), rel=1e-12)
    assert tbg.cost() != pytest.approx(tbg.cost(np.array([0.0, 1.0, 0.0])), rel=1e-3)


# -- added in session num (issue 17): survivors of mutation testing, each against an independent value ---


def _prop34_n2_near_t_f(u: float, tau: float) -> np.ndarray:
    """H(t) of Prop. 3.4 for n = 2 written in u = (t_f - t)/tau_s, where no terms cancel:
    h_1 = u^3 (10 - 15 u + 6 u^2), h_2 = tau u^3 (1 - u)(4 - 3 u), and d/dt = -(1/tau) d/du."""
    return np.array(
        [
            [10 * u**3 - 15 * u**4 + 6 * u**5, tau * (4 * u**3 - 7 * u**4 + 3 * u**5)],
            [-(30 * u**2 - 60 * u**3 + 30 * u**4) / tau, -(12 * u**2 - 28 * u**3 + 15 * u**4)],
        ]
    )


def test_close_to_t_f_the_reference_keeps_its_relative_accuracy() -> None:
    """H(t_f - delta) ~ delta^3 is evaluated about s = 1 (the expansion in s - 1), so its relative error
    stays at rounding level; the monomial sum in s would cancel O(1) terms and lose ~1e-4 at u = 1e-4."""
    tau = 3.0
    tbg = tbg_poly(2, tau, t_i=2.0)
    for u in (0.3, 1e-2, 1e-4):
        t = tbg.t_f - u * tau
        np.testing.assert_allclose(tbg.H(t), _prop34_n2_near_t_f((tbg.t_f - t) / tau, tau), rtol=1e-9)
        np.testing.assert_allclose(tbg.H(np.array([t, t]))[1], tbg.H(t), rtol=0)


def test_the_normalized_time_is_clipped_to_the_unit_interval() -> None:
    tbg = tbg_poly(1, 4.0, t_i=1.0)
    np.testing.assert_array_equal(tbg.normalized_time([-3.0, 1.0, 2.0, 5.0, 9.0]), [0.0, 0.0, 0.25, 1.0, 1.0])
    assert tbg.normalized_time(3) == 0.5


def test_a_batch_of_initial_errors_gives_one_reference_per_time_and_system() -> None:
    """reference(t (T,), e_i (B, n)) -> ((T, B, n), (T, B)), each entry the single evaluation."""
    tbg = tbg_optimal(2, 3.0, 8)
    t = np.array([0.0, 0.7, 1.6, 2.9])
    e_i = np.array([[1.0, 0.0], [-2.0, 0.5], [0.3, -4.0]])
    ref, ff = tbg.reference(t, e_i)
    assert ref.shape == (4, 3, 2) and ff.shape == (4, 3)
    for a, ta in enumerate(t):
        for b in range(3):
            r1, f1 = tbg.reference(float(ta), e_i[b])
            np.testing.assert_allclose(ref[a, b], r1, rtol=1e-14, atol=1e-14)
            assert ff[a, b] == pytest.approx(float(f1), rel=1e-14, abs=1e-14)
    ref_b, _ = tbg.reference(1.6, e_i)  # one time, a batch: (B, n)
    np.testing.assert_allclose(ref_b, ref[2], rtol=1e-14)


def test_the_default_cost_weights_are_Q_identity_and_R_one() -> None:
    """J of (21) for Prop. 3.4, n = 2, e_i = (1, 0) with Q = I, R = 1, by scipy's quad on the closed form
    h_1 = 1 - 10 s^3 + 15 s^4 - 6 s^5: J = int h_1^2 + h_1'^2 + h_1''^2 dt."""
    from numpy.polynomial import Polynomial
    from scipy.integrate import quad

    tau = 2.0
    h = Polynomial([1.0, 0, 0, -10, 15, -6])
    d1, d2 = h.deriv(1), h.deriv(2)
    j, _ = quad(lambda t: h(t / tau) ** 2 + (d1(t / tau) / tau) ** 2 + (d2(t / tau) / tau**2) ** 2, 0, tau)
    assert tbg_poly(2, tau).cost() == pytest.approx(j, rel=1e-10)
    assert tbg_poly(2, tau).cost([1.0, 0.0], R=3.0) == pytest.approx(
        j + 2 * quad(lambda t: (d2(t / tau) / tau**2) ** 2, 0, tau)[0], rel=1e-10
    )
    opt = tbg_optimal(2, tau, 8)
    assert opt.R == 1.0 and opt.Q is not None and np.array_equal(opt.Q, np.eye(2))
    np.testing.assert_array_equal(opt.coeffs, tbg_optimal(2, tau, 8, Q=np.eye(2), R=1.0).coeffs)


def test_a_diagonal_Q_may_be_given_as_its_diagonal() -> None:
    tau, diag = 2.0, [2.0, 0.3]
    full = tbg_optimal(2, tau, 8, Q=np.diag(diag), R=0.5)
    for q in (diag, [[2.0], [0.3]], [[2, 0], [0, 0.3]]):
        tbg = tbg_optimal(2, tau, 8, Q=q, R=0.5)
        np.testing.assert_allclose(tbg.coeffs, full.coeffs, rtol=1e-12, atol=1e-12)
        assert tbg.Q is not None and tbg.Q.dtype == np.float64
    ints = tbg_optimal(2, tau, 8, Q=[[1, 0], [0, 1]], R=1)
    assert ints.Q is not None and ints.Q.dtype == np.float64


def test_a_semi_definite_Q_is_accepted_up_to_rounding_relative_to_its_size() -> None:
    """Only the input weight must be > 0; a zero eigenvalue of Q, or a rounding-level negative one of a
    large Q (1e-8 against 1e6), is positive semi-definite."""
    for q in (np.diag([1.0, 0.0]), np.diag([1e6, -1e-8]), np.zeros((2, 2))):
        assert tbg_optimal(2, 2.0, 8, Q=q).boundary_residual() <= 1e-9


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(Q=np.eye(3)), "Q must be 2x2 (or its diagonal of length 2), got shape (3, 3)"),
        (dict(Q=[[1.0, 0.5], [0.0, 1.0]]), "Q must be symmetric"),
        (dict(Q=np.diag([1.0, -1.0])), "Q must be positive semi-definite; its eigenvalues are [-1.  1.]"),
        (dict(R=0.0), "R = 0.0: the input weight must be > 0"),
        (dict(R=np.nan), "R = nan: the input weight must be > 0"),
    ],
)
def test_bad_weights_are_refused_with_what_is_wrong(kwargs: dict, message: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(ValueError, match="^" + re.escape(message) + "$"):
        tbg_optimal(2, 1.0, 8, **kwargs)


@pytest.mark.parametrize(
    ("degree", "message"),
    [
        (4, "degree S = 4: Prop. 3.5 needs a whole number S >= 2n+1 = 5"),
        (3, "degree S = 3: Prop. 3.5 needs a whole number S >= 2n+1 = 5"),
        (7.5, "degree S = 7.5: Prop. 3.5 needs a whole number S >= 2n+1 = 5"),
    ],
)
def test_a_bad_degree_is_refused_with_the_smallest_allowed(degree: float, message: str) -> None:
    with pytest.raises(ValueError, match="^" + re.escape(message) + "$"):
        tbg_optimal(2, 1.0, degree)  # type: ignore[arg-type]


def test_the_tbg_says_which_proposition_built_it_and_starts_at_0_by_default() -> None:
    assert tbg_poly(2, 3.0).kind == "prop3.4" and tbg_poly(2, 3.0).t_i == 0.0
    assert tbg_optimal(2, 3.0, 5).kind == "prop3.5" and tbg_optimal(2, 3.0, 8).kind == "prop3.5"
    np.testing.assert_array_equal(tbg_poly(3, 3.0).H(0.0), np.eye(3))


def test_a_shifted_tbg_keeps_its_cost_weights() -> None:
    Q, R = np.diag([5.0, 0.1]), 0.02
    tbg = tbg_optimal(2, 3.0, 8, Q=Q, R=R)
    later = tbg.shifted(7.0)
    e_i = np.array([1.0, -0.5])
    assert later.cost(e_i) == pytest.approx(tbg.cost(e_i, Q, R), rel=1e-12)
    assert later.cost(e_i) != pytest.approx(tbg.cost(e_i, np.eye(2), 1.0), rel=1e-3)


@pytest.mark.parametrize(
    ("shape", "n"),
    [((4,), 4), ((2, 4), 1), ((1, 2, 4), 1)],
)
def test_coefficients_of_the_wrong_shape_are_refused(shape: tuple[int, ...], n: int) -> None:
    from hil.laws.tbg import TBG

    c = np.zeros(shape)
    with pytest.raises(
        ValueError, match=re.escape(f"coeffs must have shape (n, degree+1) = ({n}, ...), got {shape}")
    ):
        TBG(n, 1.0, 0.0, c, c)


def test_integer_coefficients_are_stored_as_floats() -> None:
    from hil.laws.tbg import TBG

    tbg = TBG(1, 2.0, 0.0, [[1, 0, -3, 2]], [[0, 0, 3, 2]])  # h_1 = 1 - 3 s^2 + 2 s^3 about 0 and 1
    assert tbg.coeffs.dtype == np.float64 and tbg.coeffs_end.dtype == np.float64
    assert tbg.boundary_residual() == 0.0 and tbg.expansion_mismatch() == 0.0


def test_the_boundary_residual_is_the_largest_normalized_miss_of_condition_5() -> None:
    """A Prop. 3.4 TBG with one coefficient moved: h_2 += d s^2 makes hhat_2''(0) = tau^(2-2+1) h_2''(t_i)
    = tau * 2 d / tau^2 = 2 d / tau; h_1 about s = 1 += d (s - 1) makes hhat_1'(1) = tau * d / tau = d."""
    from hil.laws.tbg import TBG

    tau, d = 4.0, 1e-3
    base = tbg_poly(2, tau)
    c = base.coeffs.copy()
    c[1, 2] += d
    assert TBG(2, tau, 0.0, c, base.coeffs_end).boundary_residual() == pytest.approx(2 * d / tau, rel=1e-9)
    c_end = base.coeffs_end.copy()
    c_end[0, 1] += d
    assert TBG(2, tau, 0.0, base.coeffs, c_end).boundary_residual() == pytest.approx(d, rel=1e-9)


def test_the_expansion_mismatch_is_relative_to_the_largest_value() -> None:
    """p(s) = 0.5 (1 - 3 s^2 + 2 s^3) (max 0.5 at s = 0) stored about s = 1 with d (s - 1)^3 added: the
    two differ by at most d (at s = 0), i.e. 2 d relative to the largest value 0.5."""
    from hil.laws.tbg import TBG

    d = 1e-4
    about_0 = [[0.5, 0.0, -1.5, 1.0]]
    about_1 = [[0.0, 0.0, 1.5, 1.0 + d]]  # 0.5 (3 u^2 + 2 u^3), u = s - 1
    assert TBG(1, 2.0, 0.0, about_0, about_1).expansion_mismatch() == pytest.approx(2 * d, rel=1e-9)


def test_the_peak_input_is_the_exact_maximum() -> None:
    """n = 1, Prop. 3.4: u = e_i h_1' = e_i (6 s^2 - 6 s)/tau, peak 1.5 |e_i| / tau at s = 1/2; n = 2: the
    extremes of h_1'' = (-60 s + 180 s^2 - 120 s^3)/tau^2 are at s = 1/2 +- 1/sqrt(12), where
    |h_1''| = 10 sqrt(3) / (3 tau^2)."""
    assert tbg_poly(1, 2.0, t_i=5.0).peak_u([-0.3]) == pytest.approx(1.5 * 0.3 / 2.0, rel=1e-13)
    assert tbg_poly(2, 3.0).peak_u([0.2, 0.0]) == pytest.approx(0.2 * 10 * math.sqrt(3) / 27, rel=1e-12)
    assert tbg_poly(2, 3.0).peak_u([0.0, 0.0]) == 0.0


def test_settling_times_up_to_tau_s_to_the_n_of_1e300_build() -> None:
    """The documented range: |n log10 tau_s| <= 300, i.e. tau_s^n and tau_s^-n within 1e+-300."""
    assert tbg_poly(2, 1e150).tau_s == 1e150 and tbg_poly(2, 1e-150).tau_s == 1e-150
    for tau in (10**150.5, 10**-150.5):
        with pytest.raises(
            ValueError, match=r"^tau_s = .*: out of floating-point range for order 2 .*hours$"
        ):
            tbg_poly(2, tau)


def test_the_peak_input_of_a_prop35_tbg_is_the_refined_maximum_of_the_feed_forward() -> None:
    """Prop. 3.5, n = 2, S = 8, e_i = (1, -1): the peak of |K_t(t) e_i| lies in the second half of the
    move. The maximum of the feed-forward on a dense grid, refined by scipy's bounded search around the
    best grid point, is the peak; nothing outside [t_i, t_f] counts (there the polynomial is larger)."""
    from scipy.optimize import minimize_scalar

    tbg = tbg_optimal(2, 1.0, 8)
    e_i = np.array([1.0, -1.0])
    t = np.linspace(0.0, 1.0 - 1e-12, 20001)
    ff = np.abs(np.asarray(tbg.reference(t, e_i)[1]))
    best = t[ff.argmax()]
    assert best > 0.5
    res = minimize_scalar(
        lambda x: -abs(float(tbg.reference(x, e_i)[1])),
        bounds=(best - 1e-4, min(best + 1e-4, 1.0 - 1e-12)),
        method="bounded",
        options={"xatol": 1e-12},
    )
    assert tbg.peak_u(e_i) == pytest.approx(-res.fun, rel=1e-10)
