"""Continuous twisting controller, the paper's [4].

V. Torres-González, L. Fridman, J. A. Moreno, "Continuous twisting algorithm", IEEE CDC 2015.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from hil.laws.baselines._ops import Array, as_list, check_state, gain, spow


@dataclass
class ContinuousTwisting:
    """u = -k1 ⌈x1⌋^(1/3) - k2 ⌈x2⌋^(1/2) + eta,   eta' = -k3 sign(x1) - k4 sign(x2),   eta(0) = 0.

    The integral state eta is integrated by explicit Euler with the step taken from successive t values
    (the first call has dt = 0), so stepping this law inside an Euler simulation is the Euler scheme of
    the augmented system (x1, x2, eta). Gain constraints: all positive and k3 > k4 (check: the often quoted
    set k1 = 7 L^(2/3), k2 = 5 L^(1/2), k3 = 2.3 L, k4 = 1.1 L comes from secondary sources). Time scaling
    by w maps (k1, k2, k3, k4) -> (w^2 k1, w^1.5 k2, w^3 k3, w^3 k4). Settling grows as x1(0)^(1/3).
    """

    k1: ArrayLike = 7.0
    k2: ArrayLike = 5.0
    k3: ArrayLike = 2.3
    k4: ArrayLike = 1.1
    _eta: Array | None = field(default=None, init=False, repr=False)
    _eta_dot: Array | None = field(default=None, init=False, repr=False)
    _t_prev: float | None = field(default=None, init=False, repr=False)
    name = "continuous_twisting"
    label = "Continuous twisting"

    def __post_init__(self) -> None:
        self.k1, self.k2 = gain(self.k1, "k1"), gain(self.k2, "k2")
        self.k3, self.k4 = gain(self.k3, "k3"), gain(self.k4, "k4")
        if not np.all(np.asarray(self.k3) > np.asarray(self.k4)):
            raise ValueError(f"continuous twisting needs k3 > k4 > 0 (got k3={self.k3!r}, k4={self.k4!r})")

    def step(self, t: float, e: Array) -> Array:
        check_state(e)
        x1, x2 = e[..., 0], e[..., 1]
        if self._eta is None or self._t_prev is None or self._eta_dot is None:
            self._eta = np.zeros(np.broadcast_shapes(x1.shape, np.shape(self.k3)))
        else:
            self._eta = self._eta + (t - self._t_prev) * self._eta_dot
        self._t_prev = t
        self._eta_dot = -self.k3 * np.sign(x1) - self.k4 * np.sign(x2)
        return -self.k1 * spow(x1, 1.0 / 3.0) - self.k2 * spow(x2, 0.5) + self._eta

    def reset(self) -> None:
        self._eta = self._eta_dot = None
        self._t_prev = None

    def time_scaled(self, w: ArrayLike) -> ContinuousTwisting:
        w = np.asarray(w, dtype=float)
        return ContinuousTwisting(w**2 * self.k1, w**1.5 * self.k2, w**3 * self.k3, w**3 * self.k4)

    def gains(self) -> dict[str, float | list[float]]:
        return {k: as_list(getattr(self, k)) for k in ("k1", "k2", "k3", "k4")}
