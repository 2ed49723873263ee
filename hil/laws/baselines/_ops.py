"""Small array helpers shared by the comparison laws (notation of /work/shared/facts/baselines.md)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


def spow(z: Array, p: float | Array) -> Array:
    """The signed power ⌈z⌋^p = |z|^p sign(z); 0 at z = 0 for p > 0."""
    return np.copysign(np.abs(z) ** p, z)


def sat(z: Array, c: float | Array) -> Array:
    """sat_c(z): z clipped to [-c, c]."""
    return np.clip(z, -c, c)


def gain(value: ArrayLike, name: str, *, positive: bool = True, nonneg: bool = False) -> Array | float:
    """A gain as a float, or as an array broadcast over a batch of systems (one gain per system, the way
    the tuner simulates many candidate gains at once). Raises ValueError naming the gain and the fix."""
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} = {value!r} must be finite")
    if positive and not np.all(arr > 0):
        raise ValueError(f"{name} = {value!r} must be > 0; use a positive gain")
    if nonneg and not np.all(arr >= 0):
        raise ValueError(f"{name} = {value!r} must be >= 0")
    return float(arr) if arr.ndim == 0 else arr


def check_state(e: Array) -> None:
    """All the comparison laws are for the double integrator (paper Sec. IV.A.1, n = 2)."""
    if e.shape[-1] != 2:
        raise ValueError(f"e has shape {e.shape}; these laws are for n = 2 (last axis of length 2)")


def as_list(value: float | Array) -> float | list[float]:
    """A gain for JSON output."""
    return float(value) if np.ndim(value) == 0 else np.asarray(value, dtype=float).tolist()
