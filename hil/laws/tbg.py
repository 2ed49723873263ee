"""Time base generators (TBGs): the functions h_1..h_n of the paper's Sec. III.

All polynomials live in normalized time ``s = (t - t_i) / tau_s`` on [0, 1]; a derivative in t is
``tau_s**-j`` times the derivative in s. Raw powers of t (the paper's g(t) of (17)) are
ill-conditioned once t_i is large; in s nothing depends on t_i.

- Prop. 3.4: degree 2n+1, the unique polynomials meeting the boundary conditions (18) (equivalently
  condition (5) at t_i and t_f). Solved here in exact rational arithmetic, then rounded once.
- Prop. 3.5: degree S > 2n+1 minimizing the cost (21). Every admissible h_k is the Prop. 3.4 one plus
  ``s^(n+1) (1-s)^(n+1) r(s)`` with r of degree S-2n-2 (those are exactly the polynomials whose
  derivatives 0..n vanish at both ends), so the equality-constrained QP (22)-(23) becomes an
  unconstrained least-squares problem in r: a null-space method, with the constraints met exactly.
  The cost matrix T of (24) is integrated exactly by Gauss-Legendre quadrature of sufficient order.

Because J depends on the coefficients only through ``p = [c_1..c_n] e_i`` (proof of Prop. 3.5) and the
optimum p* is linear in e_i, choosing each h_k optimal for e_i = I_k makes ``H(t) e_i`` optimal for
every e_i at once; `tbg_optimal` builds that family, and `cost(e_i)` reports J for any e_i.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction
from math import comb, factorial

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def _validate(n: int, tau_s: float) -> None:
    """n a whole number >= 1; tau_s finite, > 0 and with tau_s^n, tau_s^-n within 1e+-300."""
    if int(n) != n or n < 1:
        raise ValueError(f"order n = {n!r}: the chain order must be a whole number >= 1")
    if not (np.isfinite(tau_s) and tau_s > 0):
        raise ValueError(f"tau_s = {tau_s!r}: the settling time must be a finite number > 0 [s]")
    if abs(n * np.log10(tau_s)) > 300:  # coefficients and derivatives scale as tau_s**+-j, j <= n
        raise ValueError(
            f"tau_s = {tau_s!r}: out of floating-point range for order {n} (tau_s**{n} or tau_s**-{n} "
            "overflows); use a settling time of ordinary size, e.g. 0.1 s to a few hours"
        )


def _poly_derivative(c: FloatArray, j: int) -> FloatArray:
    """Coefficients (ascending) of the j-th derivative, same length (zero-padded)."""
    out = np.zeros_like(c)
    deg = c.shape[-1] - 1
    for m in range(j, deg + 1):
        out[..., m - j] = c[..., m] * (factorial(m) / factorial(m - j))
    return out


def prop34_normalized(n: int) -> list[list[Fraction]]:
    """Prop. 3.4 in normalized time, exactly: coefficients (ascending powers of s) of hhat_k, k = 1..n,
    with hhat_k^(j)(0) = delta_{j,k-1} and hhat_k^(j)(1) = 0 for j = 0..n (conditions (18)/(20)).

    Solves the (2n+2) x (2n+2) boundary-condition system (18) by Gauss-Jordan elimination over the
    rationals, so the result carries no rounding at all."""
    size = 2 * n + 2
    rows: list[list[Fraction]] = []
    for j in range(n + 1):  # derivatives at s = 0: only the s^j term survives
        rows.append([Fraction(factorial(j)) if m == j else Fraction(0) for m in range(size)])
    for j in range(n + 1):  # derivatives at s = 1
        rows.append(
            [Fraction(factorial(m), factorial(m - j)) if m >= j else Fraction(0) for m in range(size)]
        )
    result = []
    for k in range(1, n + 1):
        rhs = [Fraction(1) if i == k - 1 else Fraction(0) for i in range(size)]
        result.append(_solve_exact(rows, rhs))
    return result


def _solve_exact(a: list[list[Fraction]], b: list[Fraction]) -> list[Fraction]:
    size = len(a)
    m = [[*a[r], b[r]] for r in range(size)]  # the augmented matrix [a | b], copied
    for col in range(size):
        pivot = next(r for r in range(col, size) if m[r][col] != 0)
        m[col], m[pivot] = m[pivot], m[col]
        inv = 1 / m[col][col]
        m[col] = [v * inv for v in m[col]]
        for r in range(size):
            if r != col and m[r][col] != 0:
                f = m[r][col]
                m[r] = [m[r][c] - f * m[col][c] for c in range(size + 1)]
    return [m[r][size] for r in range(size)]


def taylor_shift_exact(c: list[Fraction]) -> list[Fraction]:
    """Coefficients of the same polynomial in powers of u = s - 1 (exact)."""
    deg = len(c) - 1
    return [sum((c[m] * comb(m, j) for m in range(j, deg + 1)), Fraction(0)) for j in range(deg + 1)]


def prop34_closed_form(n: int, k: int) -> list[Fraction]:
    """The two-point Hermite closed form of the same polynomial, used as an independent check:
    hhat_k(s) = s^(k-1)/(k-1)! (1-s)^(n+1) sum_{m=0}^{n+1-k} C(n+m, m) s^m."""
    q = [Fraction(comb(n + m, m)) for m in range(n + 2 - k)]
    one_minus = [Fraction(comb(n + 1, i) * (-1) ** i) for i in range(n + 2)]
    prod = [Fraction(0)] * (len(q) + len(one_minus) - 1)
    for i, qi in enumerate(q):
        for j, oj in enumerate(one_minus):
            prod[i + j] += qi * oj
    out = [Fraction(0)] * (2 * n + 2)
    for i, v in enumerate(prod):
        out[i + k - 1] = v / factorial(k - 1)
    return out


@dataclass(frozen=True)
class TBG:
    """A set of TBG functions h_1..h_n on [t_i, t_i + tau_s].

    ``coeffs[k-1]`` holds h_k as a polynomial in s = (t - t_i)/tau_s (ascending powers), in t-units,
    i.e. ``h_k(t) = sum_m coeffs[k-1, m] s^m`` (so coeffs[k-1] = tau_s^(k-1) hhat_k). ``coeffs_end`` is
    the same polynomial in powers of (s - 1): evaluating near t_f from it keeps the zeros of (5) at t_f
    exact (its first n+1 entries are exactly 0), where the monomial sum would cancel large terms.
    ``kind`` is "prop3.4" or "prop3.5"; ``Q``, ``R`` are the weights of (21) (used by `cost`).
    """

    n: int
    tau_s: float
    t_i: float
    coeffs: FloatArray
    coeffs_end: FloatArray
    kind: str = "prop3.4"
    Q: FloatArray | None = None
    R: float | None = None
    # derivative tables, (n+1, n, S+1): row j gives d^j/dt^j of each h_k in powers of s (resp. s-1)
    _D: FloatArray = field(init=False, repr=False, compare=False)
    _D_end: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        _validate(self.n, self.tau_s)
        for name in ("coeffs", "coeffs_end"):
            c = np.asarray(getattr(self, name), dtype=float)
            if c.ndim != 2 or c.shape[0] != self.n:
                raise ValueError(f"{name} must have shape (n, degree+1) = ({self.n}, ...), got {c.shape}")
            object.__setattr__(self, name, c)
        scale = [self.tau_s**-j for j in range(self.n + 1)]
        D = np.stack([_poly_derivative(self.coeffs, j) * scale[j] for j in range(self.n + 1)])
        D_end = np.stack([_poly_derivative(self.coeffs_end, j) * scale[j] for j in range(self.n + 1)])
        object.__setattr__(self, "_D", D)
        object.__setattr__(self, "_D_end", D_end)

    @property
    def degree(self) -> int:
        return self.coeffs.shape[1] - 1

    @property
    def t_f(self) -> float:
        return self.t_i + self.tau_s

    def shifted(self, t_i: float) -> TBG:
        """The same TBG starting at another t_i (the loop starts it at arm time)."""
        return TBG(self.n, self.tau_s, float(t_i), self.coeffs, self.coeffs_end, self.kind, self.Q, self.R)

    def normalized_time(self, t: ArrayLike) -> FloatArray:
        """s = (t - t_i)/tau_s clipped to [0, 1]: before t_i the TBG holds its initial value."""
        return np.clip((np.asarray(t, dtype=float) - self.t_i) / self.tau_s, 0.0, 1.0)

    def derivatives(self, t: ArrayLike) -> FloatArray:
        """All derivatives 0..n of h_1..h_n at t: shape (..., n+1, n), entry [j, k-1] = h_k^(j)(t).
        Zero for t >= t_f, as (19) demands."""
        t_arr = np.asarray(t, dtype=float)
        s = self.normalized_time(t_arr)
        m = np.arange(self.degree + 1)
        near_end = (s > 0.5)[..., None, None]
        v0 = np.einsum("jkm,...m->...jk", self._D, s[..., None] ** m)
        v1 = np.einsum("jkm,...m->...jk", self._D_end, (s - 1.0)[..., None] ** m)
        vals = np.where(near_end, v1, v0)
        return np.where((t_arr >= self.t_f)[..., None, None], 0.0, vals)

    def H(self, t: ArrayLike) -> FloatArray:
        """The matrix H(t) of (6): rows are derivatives 0..n-1, columns h_1..h_n. Shape (..., n, n)."""
        return self.derivatives(t)[..., : self.n, :]

    def K_t(self, t: ArrayLike) -> FloatArray:
        """K_t(t) = [h_1^(n), ..., h_n^(n)] of (10). Shape (..., n)."""
        return self.derivatives(t)[..., self.n, :]

    def reference(self, t: ArrayLike, e_i: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """The reference H(t) e_i of (8) and the feed-forward K_t(t) e_i of (9)/(10).

        t of shape (T...) and e_i of shape (..., n) broadcast: returns ((T..., ..., n), (T..., ...)),
        for a scalar t simply ((..., n), (...))."""
        d = self.derivatives(t)  # (T..., n+1, n)
        e_i = np.asarray(e_i, dtype=float)
        r = np.einsum("...jk,...k->...j", d[..., None, :, :] if e_i.ndim > 1 else d, e_i)
        return r[..., : self.n], r[..., self.n]

    def profile(self, e_i: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Coefficient tables of p = sum_k e_ik h_k and its t-derivatives 0..n, about s = 0 and about
        s = 1: two arrays of shape (..., n+1, S+1). Controllers precompute these once so that one control
        step costs one small matrix-vector product."""
        e = np.asarray(e_i, dtype=float)
        return np.einsum("jkm,...k->...jm", self._D, e), np.einsum("jkm,...k->...jm", self._D_end, e)

    def cost(self, e_i: ArrayLike | None = None, Q: ArrayLike | None = None, R: float | None = None) -> float:
        """J of (21) along the nominal trajectory e = H e_i, u = K_t e_i, integrated exactly."""
        Qm, Rv = _weights(self.n, Q if Q is not None else self.Q, R if R is not None else self.R)
        e = np.eye(1, self.n)[0] if e_i is None else np.asarray(e_i, dtype=float)
        p = e @ self.coeffs
        return float(p @ _cost_matrix(self.n, self.tau_s, self.degree, Qm, Rv) @ p)

    def boundary_residual(self) -> float:
        """Condition (5) in normalized units: max over j = 0..n, k = 1..n of |hhat_k^(j)(0) - delta_{j,k-1}|
        and |hhat_k^(j)(1^-)|, with hhat_k^(j) = tau^(j-k+1) h_k^(j). The values at s = 0 and s = 1 are the
        constant terms of the two expansions' derivative tables (the left limit at t_f; (19) sets the value
        at t_f itself to 0)."""
        j = np.arange(self.n + 1)[:, None]
        k = np.arange(1, self.n + 1)[None, :]
        scale = self.tau_s ** (j - k + 1.0)
        at_i, at_f = self._D[..., 0] * scale, self._D_end[..., 0] * scale
        return float(max(np.abs(at_i - np.eye(self.n + 1, self.n)).max(), np.abs(at_f).max()))

    def expansion_mismatch(self, samples: int = 65) -> float:
        """max |p_0(s) - p_1(s)| / max |p_0| over s in [0, 1] and all derivative tables (normalized):
        the two stored expansions must be the same polynomials."""
        s = np.linspace(0.0, 1.0, samples)
        m = np.arange(self.degree + 1)
        v0 = self.coeffs @ (s[None, :] ** m[:, None])
        v1 = self.coeffs_end @ ((s - 1.0)[None, :] ** m[:, None])
        return float(np.abs(v0 - v1).max() / max(np.abs(v0).max(), 1e-300))

    def peak_u(self, e_i: ArrayLike) -> float:
        """max |K_t(t) e_i| over [t_i, t_f], the peak of the nominal input (9), exactly (not on a grid):
        u is the polynomial row n of `profile`, 0 at both ends by (20), so its peak lies where du/ds = 0.
        Each half of [0, 1] takes those points from the expansion used there (about s = 0 up to 1/2, about
        s = 1 beyond): the real parts of all roots, clipped to the half, include them, and any other point
        of the half cannot raise the maximum."""
        P = np.polynomial.polynomial
        about_0, about_1 = self.profile(e_i)
        peak = 0.0
        for u, lo, hi in ((about_0[self.n], 0.0, 0.5), (about_1[self.n], -0.5, 0.0)):
            x = np.clip(P.polyroots(P.polyder(u)).real, lo, hi)
            peak = max(peak, float(np.abs(P.polyval(x, u)).max(initial=0.0)))
        return peak


def _weights(n: int, Q: ArrayLike | None, R: float | None) -> tuple[FloatArray, float]:
    Qm = np.eye(n) if Q is None else np.atleast_2d(np.asarray(Q, dtype=float))
    if Qm.shape == (1, n) or Qm.shape == (n, 1):
        Qm = np.diag(Qm.ravel())
    if Qm.shape != (n, n):
        raise ValueError(f"Q must be {n}x{n} (or its diagonal of length {n}), got shape {Qm.shape}")
    if not np.allclose(Qm, Qm.T):
        raise ValueError("Q must be symmetric")
    if np.linalg.eigvalsh(Qm).min() < -1e-12 * max(1.0, np.abs(Qm).max()):
        raise ValueError(f"Q must be positive semi-definite; its eigenvalues are {np.linalg.eigvalsh(Qm)}")
    Rv = 1.0 if R is None else float(R)
    if not (np.isfinite(Rv) and Rv > 0):
        raise ValueError(f"R = {R!r}: the input weight must be > 0")
    return Qm, Rv


def _cost_matrix(n: int, tau_s: float, degree: int, Q: FloatArray, R: float) -> FloatArray:
    """T of (24) for polynomials in s of the given degree (monomial basis, t-units):
    T = tau_s * int_0^1 sum_ij Q_ij tau^-(i+j) D^i phi D^j phi^T + R tau^-2n D^n phi D^n phi^T ds.
    Gauss-Legendre with degree+1 nodes is exact for the integrand's degree 2*degree."""
    x, w = np.polynomial.legendre.leggauss(degree + 1)
    s, w = (x + 1) / 2, w / 2
    basis = np.eye(degree + 1)
    # rows: basis function m; D[j] (S+1, nodes): j-th t-derivative of s^m at the nodes
    D = np.stack(
        [np.polynomial.polynomial.polyval(s, _poly_derivative(basis, j).T) * tau_s**-j for j in range(n + 1)]
    )
    Gq = np.einsum("iam,ij,jbm,m->ab", D[:n], Q, D[:n], w)
    Gr = R * np.einsum("am,bm,m->ab", D[n], D[n], w)
    return tau_s * (Gq + Gr)


def tbg_poly(n: int, tau_s: float, t_i: float = 0.0) -> TBG:
    """Prop. 3.4: the degree-2n+1 TBG from the boundary conditions (18); h_k as in (19)."""
    _validate(n, tau_s)
    exact = prop34_normalized(n)
    scale = (float(tau_s) ** np.arange(n))[:, None]
    coeffs = np.array([[float(v) for v in row] for row in exact]) * scale
    coeffs_end = np.array([[float(v) for v in taylor_shift_exact(row)] for row in exact]) * scale
    return TBG(n, float(tau_s), float(t_i), coeffs, coeffs_end, "prop3.4")


def tbg_optimal(
    n: int,
    tau_s: float,
    degree: int,
    Q: ArrayLike | None = None,
    R: float = 1.0,
    t_i: float = 0.0,
) -> TBG:
    """Prop. 3.5: the degree-S TBG minimizing (21) subject to (23), S >= 2n+1 (S = 2n+1 is Prop. 3.4).

    Null-space method: h_k = h_k^(3.4) + B z_k with B's columns s^(n+1)(1-s)^(n+1) L_m(2s-1)
    (L_m Legendre, m = 0..S-2n-2, for conditioning); z_k minimizes the reduced quadratic cost, whose
    Hessian B^T T B is positive definite whenever R > 0 (Q positive semi-definite suffices).
    Each h_k is optimal for e_i = I_k, hence p = sum e_ik h_k is the optimum of (22) for every e_i."""
    _validate(n, tau_s)
    if int(degree) != degree or degree < 2 * n + 1:
        raise ValueError(f"degree S = {degree!r}: Prop. 3.5 needs a whole number S >= 2n+1 = {2 * n + 1}")
    Qm, Rv = _weights(n, Q, R)
    poly = tbg_poly(n, tau_s)
    extra = degree - 2 * n - 1
    base = np.pad(poly.coeffs, ((0, 0), (0, extra)))
    base_end = np.pad(poly.coeffs_end, ((0, 0), (0, extra)))
    if extra == 0:
        return TBG(n, float(tau_s), float(t_i), base, base_end, "prop3.5", Qm, Rv)
    P = np.polynomial.polynomial
    # the null space: s^(n+1)(1-s)^(n+1) L_m(2s-1), built once in powers of s and once in powers of
    # u = s - 1 (where it is (-u)^(n+1) (1+u)^(n+1) L_m(2u+1)), so both expansions have exact zeros
    bubble = P.polymul(P.polypow([0.0, 1.0], n + 1), P.polypow([1.0, -1.0], n + 1))
    bubble_end = P.polymul(P.polypow([0.0, -1.0], n + 1), P.polypow([1.0, 1.0], n + 1))
    cols, cols_end = [], []
    for m in range(extra):
        leg = np.polynomial.Legendre.basis(m, domain=[0, 1]).convert(kind=np.polynomial.Polynomial)
        leg_end = np.polynomial.Legendre.basis(m, domain=[-1, 0]).convert(kind=np.polynomial.Polynomial)
        for out, bub, lg in ((cols, bubble, leg), (cols_end, bubble_end, leg_end)):
            col = P.polymul(bub, lg.coef)
            out.append(np.pad(col, (0, degree + 1 - col.size)))
    B, B_end = np.array(cols).T, np.array(cols_end).T  # (S+1, extra)
    T = _cost_matrix(n, tau_s, degree, Qm, Rv)
    z = -np.linalg.solve(B.T @ T @ B, B.T @ T @ base.T)  # (extra, n): one column per h_k
    return TBG(n, float(tau_s), float(t_i), base + (B @ z).T, base_end + (B_end @ z).T, "prop3.5", Qm, Rv)
