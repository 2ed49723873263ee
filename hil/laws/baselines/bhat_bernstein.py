"""Bhat and Bernstein's bounded continuous finite-time law, the paper's [1].

S. P. Bhat, D. S. Bernstein, "Continuous finite-time stabilization of the translational and rotational
double integrators", IEEE TAC 43(5), 1998.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from hil.laws.baselines._ops import Array, as_list, check_state, gain, sat, spow


@dataclass(frozen=True)
class BhatBernstein:
    """phi_a = x1 + ⌈x2⌋^(2-a) / (2-a),  u = -sat_c(⌈x2⌋^a) - sat_c(⌈phi_a⌋^(a/(2-a))),  0 < a < 1, c > 0.

    (check) The saturated form is reconstructed from secondary sources; the unbounded law of the paper is
    the same without sat_c. |u| <= 2c, so the state moves at bounded speed and the settling time grows
    about linearly in x1(0). The law is not homogeneous, so tuning uses the plain time scaling
    u_w(x) = w^2 u(x1, x2 / w) with w = `time_scale` (the path w times faster).
    """

    a: float = 0.5
    c: float = 1.0
    time_scale: ArrayLike = 1.0
    name = "bhat_bernstein"
    label = "Bhat-Bernstein (bounded)"

    def __post_init__(self) -> None:
        if not 0.0 < self.a < 1.0:
            raise ValueError(f"Bhat-Bernstein needs 0 < a < 1 (got a={self.a!r}); the usual choice is 0.5")
        gain(self.c, "c")
        object.__setattr__(self, "time_scale", gain(self.time_scale, "time_scale"))

    def step(self, t: float, e: Array) -> Array:
        check_state(e)
        w = self.time_scale
        x1, x2 = e[..., 0], e[..., 1] / w
        a = self.a
        x2a = spow(x2, a)
        phi = x1 + x2a * np.abs(x2) ** (2.0 - 2.0 * a) / (2.0 - a)  # ⌈x2⌋^(2-a) from ⌈x2⌋^a: one pow less
        return -(w * w) * (sat(x2a, self.c) + sat(spow(phi, a / (2.0 - a)), self.c))

    def reset(self) -> None:
        """Static law: nothing to clear."""

    def time_scaled(self, w: ArrayLike) -> BhatBernstein:
        return BhatBernstein(self.a, self.c, np.asarray(w, dtype=float) * self.time_scale)

    def gains(self) -> dict[str, float | list[float]]:
        return {"a": self.a, "c": self.c, "time_scale": as_list(self.time_scale)}
