"""Polyakov's fixed-time controllers, the paper's [2] (Fig. 1, Fig. 4(c)).

A. Polyakov, "Nonlinear feedback design for fixed-time stabilization of linear control systems",
IEEE TAC 57(8), 2012: the implicit-Lyapunov-function (ILF) law, `PolyakovILF`; and the explicit
second-order fixed-time law that public code calls "Polyakov's controller", `PolyakovExplicit` (check).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from hil.laws.baselines._ops import Array, as_list, check_state, gain, spow

_A = np.array([[0.0, 1.0], [0.0, 0.0]])
_B = np.array([[0.0], [1.0]])


@dataclass(frozen=True)
class ILFSolution:
    """V and ln V per system, with the branch exponent mu used and the Newton iterations taken."""

    V: Array
    lnv: Array
    mu: Array
    iterations: int


@dataclass
class PolyakovILF:
    """Fixed-time stabilization of x1' = x2, x2' = u through an implicit Lyapunov function (n = 2).

    With the dilation D_mu(l) = diag(l^(1+mu), l) and z = D_mu(1/V) x, V > 0 solves
        Q(V, x) = z' P z = p11 x1^2 V^(-2(1+mu)) + 2 p12 x1 x2 V^(-(2+mu)) + p22 x2^2 V^(-2) = 1,
    with mu = mu0 in (0, 1] when x'Px <= 1 (then V <= 1) and mu = mu_inf in (-1, 0) when x'Px > 1. The law
        u = V^(1-mu) k D_mu(1/V) x = k1 x1 V^(-2 mu) + k2 x2 V^(-mu),    u(0) = 0,
    is continuous (at V = 1 both branches give u = k x). With k = -K, A_cl = A - B K, the design makes
    P (A_cl + alpha/2 I) + (A_cl + alpha/2 I)' P = -I (so P A_cl + A_cl' P <= -alpha P, Polyakov's first
    LMI in P = X^-1 form) and checks H_mu P + P H_mu > 0 with H_mu = diag(1+mu, 1) for both branches; then
    V' <= -(alpha / gamma_mu) V^(1-mu) and T(x0) <= gamma0/(alpha mu0) + gamma_inf/(alpha |mu_inf|)
    (`settling_bound`), gamma_mu the largest generalized eigenvalue of (H_mu P + P H_mu, P).

    Solving V each step: in l = ln V, G(l) = ln Q is strictly decreasing with slope in [-gamma, -kappa]
    (the generalized eigenvalues above), so the root is unique and lies in l0 + [G(l0)/gamma, G(l0)/kappa]
    for any l0. Newton on G, warm-started from the previous step's ln V, keeps that bracket and falls
    back to bisection whenever a step leaves it. Time scaling by w = `time_scale`: u_w = w^2 u(x1, x2/w).
    """

    K: tuple[float, float] = (2.0, 3.0)
    mu0: float = 0.5
    mu_inf: float = -0.5
    alpha: float = 1.0
    time_scale: ArrayLike = 1.0
    tol: float = 1e-13
    step_tol: float = 1e-6
    max_iter: int = 60
    P: Array = field(init=False, repr=False)
    _kappa: dict[float, tuple[float, float]] = field(init=False, repr=False)
    _hist: list[tuple[float, Array]] = field(default_factory=list, init=False, repr=False)
    name = "polyakov"
    label = "Polyakov (implicit Lyapunov)"

    def __post_init__(self) -> None:
        if not 0.0 < self.mu0 <= 1.0:
            raise ValueError(f"Polyakov ILF needs 0 < mu0 <= 1 (got {self.mu0!r}); e.g. mu0 = 0.5")
        if not -1.0 < self.mu_inf < 0.0:
            raise ValueError(f"Polyakov ILF needs -1 < mu_inf < 0 (got {self.mu_inf!r}); e.g. mu_inf = -0.5")
        k1, k2 = (float(v) for v in self.K)
        a_cl = _A - _B @ np.array([[k1, k2]])
        eig = np.linalg.eigvals(a_cl).real
        if not np.all(eig < 0):
            raise ValueError(f"K = {self.K!r} does not make A - BK Hurwitz; use K1 > 0, K2 > 0, e.g. (2, 3)")
        if not 0.0 < self.alpha < -2.0 * eig.max():
            raise ValueError(
                f"alpha = {self.alpha!r} must lie in (0, {-2.0 * eig.max():g}) (twice the slowest closed-loop"
                " decay rate of A - BK); lower alpha"
            )
        self.time_scale = gain(self.time_scale, "time_scale")
        shifted = a_cl + 0.5 * self.alpha * np.eye(2)
        self.P = scipy.linalg.solve_continuous_lyapunov(shifted.T, -np.eye(2))
        self._kappa = {}
        for mu in (self.mu0, self.mu_inf):
            H = np.diag([1.0 + mu, 1.0])
            lam = scipy.linalg.eigh(H @ self.P + self.P @ H, self.P, eigvals_only=True)
            if lam.min() <= 0:
                raise ValueError(
                    f"H P + P H is not positive definite for mu = {mu}; choose mu closer to 0 or another K"
                )
            self._kappa[mu] = (float(lam.min()), float(lam.max()))
        self.K = (k1, k2)

    @property
    def settling_bound(self) -> float:
        """Polyakov's bound on the settling time to the origin at time scale 1 [s]."""
        g0, ginf = self._kappa[self.mu0][1], self._kappa[self.mu_inf][1]
        return g0 / (self.alpha * self.mu0) + ginf / (self.alpha * abs(self.mu_inf))

    def _coefficients(self, x1: Array, x2: Array) -> tuple[Array, Array, Array, Array, Array, Array]:
        """a, b, c of Q = a V^-r1 + b V^-r2 + c V^-2, the rates r1 = 2 + 2 mu, r2 = 2 + mu, and -mu,
        with the branch mu chosen by x'Px <= 1."""
        p = self.P
        a = p[0, 0] * x1 * x1
        b = (2.0 * p[0, 1]) * x1 * x2
        c = p[1, 1] * x2 * x2
        inner = a + b + c <= 1.0
        m0, mi = self.mu0, self.mu_inf
        r1 = np.where(inner, 2.0 + 2.0 * m0, 2.0 + 2.0 * mi)
        r2 = np.where(inner, 2.0 + m0, 2.0 + mi)
        neg_mu = np.where(inner, -m0, -mi)
        return a, b, c, r1, r2, neg_mu

    def _newton(
        self, a: Array, b: Array, c: Array, r1: Array, r2: Array, neg_mu: Array, l: Array
    ) -> tuple[Array, int]:
        """ln V by Newton on G(l) = ln Q from l, safeguarded by the slope bounds (class docstring).

        The Newton step from l is -G/G' = G / s with s = -G' measured; it lies in the guaranteed bracket
        l + [G/kmax, G/kmin] exactly when kmin <= s <= kmax, so that check is the safeguard. Where it
        fails (rounding, overflow, nan) the step is bisection of the bracket: the slope-bound bracket
        of l = 0 (into which the start is clipped), tightened by every point where G was evaluated.
        Stops when the largest correction is below `step_tol` (G is smooth, |G''| <= mu^2 here, so
        the error left is ~step_tol^2) or when |G| < `tol` everywhere."""
        kmin = min(v[0] for v in self._kappa.values()) * (1.0 - 1e-9)
        kmax = max(v[1] for v in self._kappa.values()) * (1.0 + 1e-9)
        # The bracket from l = 0, where G(0) = ln x'Px: the start is clipped into it, so no start
        # (however far off) can overflow the exponentials.
        g0 = np.log(a + b + c)
        lo, hi = np.fmin(g0 / kmin, g0 / kmax) - 1e-9, np.fmax(g0 / kmin, g0 / kmax) + 1e-9
        l = np.clip(l, lo, hi)
        it = 0
        for it in range(1, self.max_iter + 1):  # noqa: B007 (returned)
            e3 = np.exp(-2.0 * l)
            em = np.exp(neg_mu * l)
            e2 = e3 * em
            t1 = a * e2 * em
            t2 = b * e2
            t3 = c * e3
            f = t1 + t2 + t3
            g = np.log(f)
            slope = (r1 * t1 + r2 * t2 + 2.0 * t3) / f  # -G'
            ok = (slope >= kmin) & (slope <= kmax)
            if ok.all():
                dl = g / slope
            else:  # bisection where Newton would leave the bracket; tighten it with this point first
                lo = np.where(g > 0.0, np.fmax(lo, l), lo)
                hi = np.where(g < 0.0, np.fmin(hi, l), hi)
                dl = np.where(ok, g / slope, 0.5 * (lo + hi) - l)
            l = l + dl
            if np.max(np.abs(dl)) <= self.step_tol or np.max(np.abs(g)) < self.tol:
                break
        return l, it

    def solve_v(self, x1: ArrayLike, x2: ArrayLike, lnv0: Array | None = None) -> ILFSolution:
        """V(x) for arrays x1, x2 by the safeguarded Newton iteration on ln V, started at `lnv0` (else
        ln V = 0, i.e. V = 1); V = 0 exactly at x = 0."""
        x1, x2 = np.broadcast_arrays(np.asarray(x1, dtype=float), np.asarray(x2, dtype=float))
        a, b, c, r1, r2, neg_mu = self._coefficients(x1, x2)
        zero = (x1 == 0.0) & (x2 == 0.0)
        c = np.where(zero, 1.0, c)  # any positive Q: the root is discarded below
        l0 = np.zeros_like(a) if lnv0 is None else np.where(np.isfinite(lnv0), lnv0, 0.0)
        l, it = self._newton(a, b, c, r1, r2, neg_mu, l0)
        l = np.where(zero, -np.inf, l)
        return ILFSolution(V=np.exp(l), lnv=l, mu=-neg_mu, iterations=it)

    def step(self, t: float, e: Array) -> Array:
        check_state(e)
        w = self.time_scale
        x1, x2 = e[..., 0], e[..., 1] / w
        a, b, c, r1, r2, neg_mu = self._coefficients(x1, x2)
        # At x = 0 the root is V = 0 (ln V = -inf); a floor of 1e-100 on Q's x2 term keeps the iteration
        # finite there (V ~ 1e-50, and u = 0 since x = 0) and changes V only where |x| ~ 1e-50.
        c = c + 1e-100
        hist = self._hist
        if hist and hist[-1][1].shape == a.shape:
            t1, l1 = hist[-1]
            guess = l1
            if len(hist) == 2 and t1 > hist[0][0]:  # linear predictor from the last two steps
                t0, l0 = hist[0]
                guess = l1 + (l1 - l0) * ((t - t1) / (t1 - t0))
        else:
            guess = np.zeros_like(a)
        lnv, _ = self._newton(a, b, c, r1, r2, neg_mu, guess)
        self._hist = [*hist[-1:], (t, lnv)]
        vm = np.exp(neg_mu * lnv)  # V^-mu
        return (-(w * w)) * (self.K[0] * x1 * vm * vm + self.K[1] * x2 * vm)

    def reset(self) -> None:
        self._hist = []

    def time_scaled(self, w: ArrayLike) -> PolyakovILF:
        return PolyakovILF(
            self.K, self.mu0, self.mu_inf, self.alpha, np.asarray(w, dtype=float) * self.time_scale
        )

    def gains(self) -> dict[str, float | list[float]]:
        return {
            "K": list(self.K),
            "mu0": self.mu0,
            "mu_inf": self.mu_inf,
            "alpha": self.alpha,
            "P": self.P.tolist(),
            "time_scale": as_list(self.time_scale),
        }


@dataclass(frozen=True)
class PolyakovExplicit:
    """Explicit second-order fixed-time law (check: the form used in public code under Polyakov's name):
        s = x2 + ⌈ ⌈x2⌋^2 + a1 x1 + b1 ⌈x1⌋^3 ⌋^(1/2),
        u = -((a1 + 3 b1 x1^2) / 2 + delta) sign(s) - ⌈ a2 s + b2 ⌈s⌋^3 ⌋^(1/2),
    all gains > 0 (delta >= 0), with the bound T <= 2 sqrt(2) (a1^-1/2 + b1^-1/2) + 2 (a2^-1/2 + b2^-1/2).
    Time scaling by w maps (a1, b1, a2, b2, delta) -> (w^2 a1, w^2 b1, w^3 a2, w b2, w^2 delta).
    """

    a1: ArrayLike = 1.0
    b1: ArrayLike = 1.0
    a2: ArrayLike = 1.0
    b2: ArrayLike = 1.0
    delta: ArrayLike = 0.1
    name = "polyakov_explicit"
    label = "Polyakov (explicit)"

    def __post_init__(self) -> None:
        for k in ("a1", "b1", "a2", "b2"):
            object.__setattr__(self, k, gain(getattr(self, k), k))
        object.__setattr__(self, "delta", gain(self.delta, "delta", positive=False, nonneg=True))

    @property
    def settling_bound(self) -> Array | float:
        a1, b1, a2, b2 = (np.asarray(getattr(self, k)) for k in ("a1", "b1", "a2", "b2"))
        return 2.0 * np.sqrt(2.0) * (a1**-0.5 + b1**-0.5) + 2.0 * (a2**-0.5 + b2**-0.5)

    def step(self, t: float, e: Array) -> Array:
        check_state(e)
        x1, x2 = e[..., 0], e[..., 1]
        x1sq = x1 * x1
        s = x2 + spow(x2 * np.abs(x2) + x1 * (self.a1 + self.b1 * x1sq), 0.5)
        return -(0.5 * (self.a1 + 3.0 * self.b1 * x1sq) + self.delta) * np.sign(s) - spow(
            s * (self.a2 + self.b2 * s * s), 0.5
        )

    def reset(self) -> None:
        """Static law: nothing to clear."""

    def time_scaled(self, w: ArrayLike) -> PolyakovExplicit:
        w = np.asarray(w, dtype=float)
        return PolyakovExplicit(
            w**2 * self.a1, w**2 * self.b1, w**3 * self.a2, w * self.b2, w**2 * self.delta
        )

    def gains(self) -> dict[str, float | list[float]]:
        return {k: as_list(getattr(self, k)) for k in ("a1", "b1", "a2", "b2", "delta")}
