"""The finite-time and fixed-time controllers the paper compares against in Sec. IV.A.1 (Fig. 1).

All are laws for the double integrator x1' = x2, x2' = u with the `hil.laws.control.StatefulLaw` interface
(`step(t, e)` on batches e of shape (..., 2), `reset()`); gains may be arrays over the batch. Each also
has `time_scaled(w)` (the same law w times faster, used by `hil.offline.tuning`) and `gains()`.
"""

from __future__ import annotations

from hil.laws.baselines.bhat_bernstein import BhatBernstein
from hil.laws.baselines.continuous_twisting import ContinuousTwisting
from hil.laws.baselines.polyakov import PolyakovExplicit, PolyakovILF
from hil.laws.baselines.twisting import Twisting
from hil.laws.baselines.zuo import Zuo

Baseline = Twisting | ContinuousTwisting | BhatBernstein | PolyakovILF | PolyakovExplicit | Zuo

__all__ = [
    "Baseline",
    "BhatBernstein",
    "ContinuousTwisting",
    "PolyakovExplicit",
    "PolyakovILF",
    "Twisting",
    "Zuo",
]
