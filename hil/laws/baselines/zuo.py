"""Zuo's non-singular fixed-time terminal sliding mode controller, the paper's [8].

Z. Zuo, "Non-singular fixed-time terminal sliding mode control of non-linear systems",
IET Control Theory & Applications 9(4), 2015. (check: the form below is reconstructed from secondary
sources and public code, /work/shared/facts/baselines.md (e).)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from hil.laws.baselines._ops import Array, as_list, check_state, gain


def patched_power(x: Array, r: float, phi: float) -> tuple[Array, Array]:
    """⌈x⌋^r and its derivative, with ⌈x⌋^r replaced for |x| < phi by the C^1 patch l1 x + l2 ⌈x⌋^2,
    l1 = (2 - r) phi^(r-1), l2 = (r - 1) phi^(r-2): value and slope match at |x| = phi, and the slope
    stays finite (l1) at x = 0 where r |x|^(r-1) is singular for r < 1."""
    ax = np.abs(x)
    inside = ax < phi
    safe = np.where(inside, phi, ax)
    outer = safe**r
    l1 = (2.0 - r) * phi ** (r - 1.0)
    l2 = (r - 1.0) * phi ** (r - 2.0)
    value = np.where(inside, l1 * ax + l2 * ax * ax, outer)
    slope = np.where(inside, l1 + 2.0 * l2 * ax, r * outer / safe)
    return np.copysign(value, x), slope


@dataclass(frozen=True)
class Zuo:
    """Sliding variable and reaching law (r1 = m1/n1 > 1, 1/2 < r2 = p1/q1 < 1, rho1 = m2/n2 > 1,
    0 < rho2 = p2/q2 < 1):
        s  = x2 + alpha1 ⌈x1⌋^r1 + beta1 ⌈x1⌋^r2,
        s' = -alpha2 ⌈s⌋^rho1 - beta2 ⌈s⌋^rho2 - b sign(s),
        u  = -alpha1 r1 |x1|^(r1-1) x2 - beta1 r2 |x1|^(r2-1) x2
             - alpha2 ⌈s⌋^rho1 - beta2 ⌈s⌋^rho2 - b sign(s).
    The term |x1|^(r2-1) x2 is singular at x1 = 0 (r2 < 1): for |x1| < phi the law uses the C^1 patch of
    `patched_power` in s and in its derivative, which keeps u bounded near x1 = 0 and leaves the law
    unchanged elsewhere. Bound on reaching plus sliding (without the patch):
        T <= 1/(alpha1 (r1-1)) + 1/(beta1 (1-r2)) + 1/(alpha2 (rho1-1)) + 1/(beta2 (1-rho2)).
    Time scaling by w maps (alpha1, beta1, alpha2, beta2, b)
    -> (w alpha1, w beta1, w^(2-rho1) alpha2, w^(2-rho2) beta2, w^2 b).
    """

    alpha1: ArrayLike = 1.0
    beta1: ArrayLike = 1.0
    alpha2: ArrayLike = 1.0
    beta2: ArrayLike = 1.0
    r1: float = 5.0 / 3.0
    r2: float = 5.0 / 7.0
    rho1: float = 5.0 / 3.0
    rho2: float = 3.0 / 5.0
    b: ArrayLike = 0.0
    phi: float = 1e-3
    name = "zuo"
    label = "Zuo (fixed-time TSM)"

    def __post_init__(self) -> None:
        for k in ("alpha1", "beta1", "alpha2", "beta2"):
            object.__setattr__(self, k, gain(getattr(self, k), k))
        object.__setattr__(self, "b", gain(self.b, "b", positive=False, nonneg=True))
        if not self.r1 > 1.0:
            raise ValueError(f"Zuo needs r1 = m1/n1 > 1 (got {self.r1!r}); e.g. 5/3")
        if not 0.5 < self.r2 < 1.0:
            raise ValueError(f"Zuo needs p1 < q1 < 2 p1, i.e. 1/2 < r2 < 1 (got {self.r2!r}); e.g. 5/7")
        if not self.rho1 > 1.0 or not 0.0 < self.rho2 < 1.0:
            raise ValueError(f"Zuo needs rho1 > 1 and 0 < rho2 < 1 (got {self.rho1!r}, {self.rho2!r})")
        if not self.phi > 0.0:
            raise ValueError(f"Zuo's patch width phi must be > 0 (got {self.phi!r}); e.g. 1e-3")

    @property
    def settling_bound(self) -> Array | float:
        a1, b1, a2, b2 = (np.asarray(getattr(self, k)) for k in ("alpha1", "beta1", "alpha2", "beta2"))
        return (
            1.0 / (a1 * (self.r1 - 1.0))
            + 1.0 / (b1 * (1.0 - self.r2))
            + 1.0 / (a2 * (self.rho1 - 1.0))
            + 1.0 / (b2 * (1.0 - self.rho2))
        )

    def step(self, t: float, e: Array) -> Array:
        check_state(e)
        x1, x2 = e[..., 0], e[..., 1]
        ax1 = np.abs(x1)
        p1 = ax1 ** (self.r1 - 1.0)
        g, dg = patched_power(x1, self.r2, self.phi)
        s = x2 + self.alpha1 * p1 * x1 + self.beta1 * g
        abs_s = np.abs(s)
        reach = (self.alpha2 * abs_s**self.rho1 + self.beta2 * abs_s**self.rho2) * np.sign(s)
        u = -(self.alpha1 * self.r1 * p1 + self.beta1 * dg) * x2 - reach
        if np.any(np.asarray(self.b) > 0):
            u = u - self.b * np.sign(s)
        return u

    def reset(self) -> None:
        """Static law: nothing to clear."""

    def time_scaled(self, w: ArrayLike) -> Zuo:
        w = np.asarray(w, dtype=float)
        return Zuo(
            w * self.alpha1,
            w * self.beta1,
            w ** (2.0 - self.rho1) * self.alpha2,
            w ** (2.0 - self.rho2) * self.beta2,
            self.r1,
            self.r2,
            self.rho1,
            self.rho2,
            w**2 * self.b,
            self.phi,
        )

    def gains(self) -> dict[str, float | list[float]]:
        out = {k: as_list(getattr(self, k)) for k in ("alpha1", "beta1", "alpha2", "beta2", "b")}
        out.update(r1=self.r1, r2=self.r2, rho1=self.rho1, rho2=self.rho2, phi=self.phi)
        return out
