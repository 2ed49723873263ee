"""Super-twisting gains from a bound M on the slope of the matched disturbance (Theorem 3.3, (15)).

The closed loop (15) of Theorem 3.3 is the super-twisting algorithm s' = -k1 |s|^(1/2) sign(s) + varrho,
varrho' = -k2 sign(s) + rho'. The paper defers the choice of k1, k2 to its reference [19] (Levant); we use
Levant's sufficient condition for |rho'| <= M:

    k2 > M   and   k1^2 >= 4 M (k2 + M) / (k2 - M).

It is homogeneous of degree one in (k1^2, k2, M): gains that meet it for M meet it for sigma M with
(k1 sqrt(sigma), k2 sigma), which is what the law's demand schedule (hil.laws.control.TBGSuperTwisting)
relies on. `design_gains` sizes the gains for a design bound M_d = (1 + margin) M with k2 = ratio M_d and
the smallest k1 the condition allows; `covered_bound` is the largest M that given gains cover.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class STGains:
    """k1 [(rad/s)^0.5 / s], k2 [rad/s^3] and the bound M [rad/s^3] they were sized for (with margin)."""

    k1: float
    k2: float
    M: float
    margin: float
    ratio: float

    @property
    def design_bound(self) -> float:
        """M_d = (1 + margin) M, the bound the condition is met for."""
        return (1.0 + self.margin) * self.M


def levant_condition(k1: float, k2: float, M: float) -> bool:
    """Levant's sufficient condition for the super-twisting algorithm with |rho'| <= M."""
    if M <= 0:
        return k1 > 0 and k2 > 0
    return k2 > M and k1 * k1 >= 4.0 * M * (k2 + M) / (k2 - M)


def covered_bound(k1: float, k2: float) -> float:
    """The largest M for which (k1, k2) meet the condition: the positive root of
    4 M^2 + (4 k2 + k1^2) M - k1^2 k2 = 0 (k1^2 (k2 - M) = 4 M (k2 + M)); always below k2."""
    if not (k1 > 0 and k2 > 0):
        return 0.0
    b = 4.0 * k2 + k1 * k1
    return (-b + math.sqrt(b * b + 16.0 * k1 * k1 * k2)) / 8.0


def design_gains(M: float, margin: float = 0.2, ratio: float = 2.0) -> STGains:
    """k2 = ratio M_d and k1 = sqrt(4 M_d (k2 + M_d) / (k2 - M_d)), M_d = (1 + margin) M.

    ratio > 1 trades k2 against k1: k1^2 = 4 M_d (ratio + 1) / (ratio - 1), so ratio 2 gives
    k1 = sqrt(12 M_d), and ratio -> infinity approaches k1 = 2 sqrt(M_d) with an unbounded k2."""
    if not (math.isfinite(M) and M > 0):
        raise ValueError(f"M = {M!r}: the disturbance-slope bound must be a finite number > 0 [rad/s^3]")
    if not margin >= 0:
        raise ValueError(f"margin = {margin!r}: use a margin >= 0 (0.2 = design for 1.2 M)")
    if not ratio > 1:
        raise ValueError(f"ratio = {ratio!r}: k2 = ratio M_d needs ratio > 1 (k2 must exceed M)")
    Md = (1.0 + margin) * M
    k2 = ratio * Md
    k1 = math.sqrt(4.0 * Md * (k2 + Md) / (k2 - Md))
    return STGains(k1, k2, M, margin, ratio)
