"""Fig. 1 of the paper: settling time (top) and max |u| (bottom, log scale) against x1(0)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hil.figures import pyplot

if TYPE_CHECKING:
    from hil.offline.compare import Comparison

_STYLE = {
    "tbg": ("k", "-", 2.2),
    "twisting": ("tab:blue", "--", 1.3),
    "continuous_twisting": ("tab:cyan", "-.", 1.3),
    "bhat_bernstein": ("tab:green", ":", 1.6),
    "polyakov": ("tab:red", "-", 1.3),
    "polyakov_explicit": ("tab:pink", "--", 1.3),
    "zuo": ("tab:orange", "-.", 1.3),
}


def plot_fig1(comparison: Comparison, path: Path) -> Path:
    """Write the two-panel figure to `path` (PNG). Runs that never settle within t_end are drawn as
    open triangles on the t_end line, not as settling times."""
    plt = pyplot()
    sw = comparison.config.sweep
    x1 = comparison.x1
    fig, (ax_t, ax_u) = plt.subplots(2, 1, figsize=(7.5, 7.0), sharex=True, constrained_layout=True)
    for r in comparison.results:
        color, ls, lw = _STYLE.get(r.name, ("gray", "-", 1.0))
        ax_t.plot(x1, r.settling_time, color=color, ls=ls, lw=lw, label=r.label)
        never = ~np.isfinite(r.settling_time)
        if never.any():
            ax_t.plot(
                x1[never],
                np.full(never.sum(), sw.t_end),
                ls="none",
                marker="^",
                mfc="none",
                color=color,
                ms=4,
            )
        ax_u.plot(x1, r.max_abs_u, color=color, ls=ls, lw=lw, label=r.label)
    ax_t.axhline(sw.t_end, color="0.6", lw=0.8)
    ax_t.text(
        x1[0],
        sw.t_end,
        f"  not settled by t = {sw.t_end:g} s (triangles)",
        va="bottom",
        fontsize=8,
        color="0.4",
    )
    ax_t.set_ylabel(f"settling time [s]  (||e|| < {sw.eps:g})")
    ax_t.set_ylim(0, sw.t_end * 1.08)
    ax_t.legend(fontsize=8, ncol=2, loc="upper left", bbox_to_anchor=(0.0, 0.93))
    ax_t.set_title(
        f"Fig. 1: tuned to {comparison.config.tuning.target:g} s from (1, 0.5); x2(0) = {sw.x2:g}, "
        f"Euler dt = {sw.dt * 1e3:g} ms",
        fontsize=10,
    )
    ax_u.set_yscale("log")
    ax_u.set_ylabel("max |u|")
    ax_u.set_xlabel("x1(0)")
    for ax in (ax_t, ax_u):
        ax.grid(True, which="both", alpha=0.3)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
