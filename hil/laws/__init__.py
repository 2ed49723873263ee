"""The control laws and their registry: TBGs, Theorems 3.2/3.3, Lemma 3.1, Polyakov, the baselines.

Importing the package registers the built-in laws; the registry itself (`hil.laws.registry`) imports none
of the plugins, so a law defined elsewhere registers itself the same way.
"""

from hil.laws import polyakov_law  # noqa: F401  (registers "polyakov" on import)
from hil.laws.registry import (
    LAWS,
    Law,
    LawContext,
    LawEntry,
    LinearParams,
    SuperTwistingParams,
    default_K_f,
    get,
    law_sections,
    register,
    unregister,
)

__all__ = [
    "LAWS",
    "Law",
    "LawContext",
    "LawEntry",
    "LinearParams",
    "SuperTwistingParams",
    "default_K_f",
    "get",
    "law_sections",
    "register",
    "unregister",
]
