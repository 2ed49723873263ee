"""Figures that reproduce the paper's plots (matplotlib, imported lazily: extra [plots])."""

from __future__ import annotations

from typing import Any

from hil.errors import UserError


def pyplot() -> Any:
    """matplotlib.pyplot on the file-only Agg backend, or a UserError saying how to install it."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise UserError("plotting needs matplotlib: pip install 'tbg-hil[plots]'") from None
    return plt
