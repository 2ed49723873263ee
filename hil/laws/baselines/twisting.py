"""Discontinuous twisting controller (Levant's second-order sliding mode), the paper's [3].

A. Levant, "Sliding order and sliding accuracy in sliding mode control", Int. J. Control 58(6), 1993.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from hil.laws.baselines._ops import Array, as_list, check_state, gain


@dataclass(frozen=True)
class Twisting:
    """u = -r1 sign(x1) - r2 sign(x2), with r1 > r2 > 0 (the nominal, undisturbed condition).

    Homogeneous of degree -1 in the dilation (x1, x2) -> (l^2 x1, l x2): the settling time grows as
    |x1(0)|^(1/2), and |u| <= r1 + r2. Time scaling by w (tuning.py) maps (r1, r2) -> (w^2 r1, w^2 r2).
    Gains may be arrays over the batch (one pair per system).
    """

    r1: ArrayLike = 1.0
    r2: ArrayLike = 0.5
    name = "twisting"
    label = "Twisting (Levant)"

    def __post_init__(self) -> None:
        r1 = gain(self.r1, "r1")
        r2 = gain(self.r2, "r2")
        if not np.all(np.asarray(r1) > np.asarray(r2)):
            raise ValueError(f"twisting needs r1 > r2 > 0 (got r1={self.r1!r}, r2={self.r2!r}); raise r1")
        object.__setattr__(self, "r1", r1)
        object.__setattr__(self, "r2", r2)

    def step(self, t: float, e: Array) -> Array:
        check_state(e)
        return -self.r1 * np.sign(e[..., 0]) - self.r2 * np.sign(e[..., 1])

    def reset(self) -> None:
        """Static law: nothing to clear."""

    def time_scaled(self, w: ArrayLike) -> Twisting:
        """The same law w times faster: u_w(x) = w^2 u(x1, x2 / w)."""
        w2 = np.asarray(w, dtype=float) ** 2
        return Twisting(r1=w2 * self.r1, r2=w2 * self.r2)

    def gains(self) -> dict[str, float | list[float]]:
        return {"r1": as_list(self.r1), "r2": as_list(self.r2)}
