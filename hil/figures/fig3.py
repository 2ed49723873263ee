"""Fig. 3 of the paper (and any `tbg-hil simulate --plot`): the states against the TBG references
H(t) e_i (top) and the input u (bottom)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hil.figures import pyplot


def plot_fig3(
    path: Path, t: np.ndarray, e: np.ndarray, e_ref: np.ndarray, u: np.ndarray, summary: dict[str, Any]
) -> Path:
    """t (N,), e and e_ref (N, n), u (N,); `summary` gives law, tau_s and t_f for the titles."""
    plt = pyplot()
    n = e.shape[1]
    fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for j in range(n):
        line = axes[0].plot(t, e[:, j], label=f"$e_{j + 1}$")[0]
        axes[0].plot(t, e_ref[:, j], "--", color=line.get_color(), label=f"$(H e_i)_{j + 1}$")
    axes[0].axvline(summary["t_f"], color="k", lw=0.8, ls=":")
    axes[0].set_ylabel("state")
    axes[0].legend(ncol=2, fontsize=8)
    axes[0].set_title(f"TBG {summary['law']} law, $\\tau_s$ = {summary['tau_s']} s")
    axes[1].plot(t, u, color="C3")
    axes[1].axvline(summary["t_f"], color="k", lw=0.8, ls=":")
    axes[1].set_ylabel("u")
    axes[1].set_xlabel("t [s]")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
