"""The control laws and their registry: TBGs, Theorems 3.2/3.3, Lemma 3.1, Polyakov, the baselines.

Importing the package registers the built-in laws (hil.laws.builtins); the registry itself
(`hil.laws.registry`) imports none of them, so a law defined elsewhere registers itself the same way.
"""

from hil.laws import builtins  # noqa: F401  (registers the built-in laws on import)
from hil.laws.builtins import LinearParams, SuperTwistingParams, default_K_f
from hil.laws.control import Law
from hil.laws.registry import (
    LAWS,
    USES,
    LawContext,
    LawEntry,
    TuningPoint,
    default_params,
    get,
    law_sections,
    names,
    register,
    unregister,
)

__all__ = [
    "LAWS",
    "USES",
    "Law",
    "LawContext",
    "LawEntry",
    "LinearParams",
    "SuperTwistingParams",
    "TuningPoint",
    "default_K_f",
    "default_params",
    "get",
    "law_sections",
    "names",
    "register",
    "unregister",
]
