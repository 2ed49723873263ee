"""Several laws simulated as one batch: one `simulate_chain` call, one Python step loop for all.

The per-step cost of a vectorized simulation is dominated by the number of numpy calls, not by the
batch size, so running every controller (or every tuning candidate) in a single batch is what keeps
the Fig. 1 comparison within its time budget.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence

import numpy as np

from hil.laws.baselines._ops import Array
from hil.laws.control import Law, StatefulLaw


class Stacked:
    """A law on a batch of shape (sum(sizes), n): rows [o_j, o_j + sizes[j]) go to laws[j]."""

    def __init__(self, laws: Sequence[Law], sizes: Sequence[int]) -> None:
        if len(laws) != len(sizes) or not laws:
            raise ValueError("Stacked needs one batch size per law (and at least one law)")
        if any(int(s) < 1 for s in sizes):
            raise ValueError(f"batch sizes {list(sizes)} must all be >= 1")
        self.laws = list(laws)
        bounds = np.concatenate([[0], np.cumsum([int(s) for s in sizes])])
        self.slices = [slice(int(a), int(b)) for a, b in itertools.pairwise(bounds)]
        self.size = int(bounds[-1])

    def step(self, t: float, e: Array) -> Array:
        if e.shape[0] != self.size:
            raise ValueError(f"Stacked expects a batch of {self.size} systems, got {e.shape[0]}")
        out = np.empty(self.size)
        for law, sl in zip(self.laws, self.slices, strict=True):
            out[sl] = law.step(t, e[sl])
        return out

    def reset(self) -> None:
        """Reset every law that has state (a registered law need not: hil.offline.chains does the same)."""
        for law in self.laws:
            reset = getattr(law, "reset", None)
            if reset is not None:
                reset()

    def split(self, values: Array) -> list[Array]:
        """Per-law pieces of a (size, ...) result array, in the order of `laws`."""
        return [values[sl] for sl in self.slices]


class Monitored:
    """A `StatefulLaw` that calls `callback(t)` before each step of `law` (progress bars)."""

    def __init__(self, law: StatefulLaw, callback: Callable[[float], None]) -> None:
        self.law = law
        self.callback = callback

    def step(self, t: float, e: Array) -> Array:
        self.callback(t)
        return self.law.step(t, e)

    def reset(self) -> None:
        self.law.reset()
