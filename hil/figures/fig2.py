"""Fig. 2 of the paper: the PA10 under computed torque (27) with a TBG law (10) per joint.

(a) the initial (green) and desired (red) configurations and some in between, in 3D (joint origins
from the model's forward kinematics); (b) the joint errors q - q_d; (c) the joint velocities; (d) the
auxiliary control v; (e) the torques u, with g(q_d) marked at the end.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hil.figures import pyplot

if TYPE_CHECKING:
    from hil.models.rigid_body import RigidBodyModel
    from hil.offline.arm import ArmRun


def output_path(target: Path, name: str = "fig2.png") -> Path:
    """`--plot` takes a directory (the figure goes in as `name`) or a .png path."""
    target = Path(target)
    return target if target.suffix.lower() == ".png" else target / name


def _arm_3d(ax: Any, run: ArmRun, model: RigidBodyModel, snapshots: int) -> None:
    k_f = run.index_at(run.t_f)
    between = np.linspace(0, k_f, snapshots + 2).round().astype(int)[1:-1]
    for k in between:
        p = model.positions(run.q[k])
        ax.plot(p[:, 0], p[:, 1], p[:, 2], color="0.55", lw=1.0, alpha=0.7, marker="o", ms=2)
    for q, color, label in ((run.q[0], "tab:green", "initial q_i"), (run.q_d, "tab:red", "desired q_d")):
        p = model.positions(q)
        ax.plot(p[:, 0], p[:, 1], p[:, 2], color=color, lw=2.5, marker="o", ms=4, label=label)
    tip = np.array([model.positions(q)[-1] for q in run.q[: k_f + 1 : 10]])
    ax.plot(tip[:, 0], tip[:, 1], tip[:, 2], color="tab:blue", lw=1.0, ls="--", label="tip path")
    pts = np.concatenate([model.positions(run.q[0]), model.positions(run.q_d), tip])
    half = max(np.ptp(pts, axis=0).max() / 2, 0.1)
    mid = (pts.max(axis=0) + pts.min(axis=0)) / 2
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), mid, strict=True):
        setter(c - half, c + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(f"(a) configurations ({snapshots} between t = 0 and t_f)", fontsize=10)
    ax.legend(fontsize=8, loc="upper left")


def plot_fig2(path: Path, run: ArmRun, model: RigidBodyModel, snapshots: int = 6) -> Path:
    """Write the five-panel figure to `path` (PNG)."""
    plt = pyplot()
    fig = plt.figure(figsize=(14, 7.5), constrained_layout=True)
    grid = fig.add_gridspec(2, 3, width_ratios=[1.25, 1, 1])
    _arm_3d(fig.add_subplot(grid[:, 0], projection="3d"), run, model, snapshots)
    panels = (
        (grid[0, 1], run.e, "(b) joint errors q - q_d", "[rad]"),
        (grid[0, 2], run.qd, "(c) joint velocities", "[rad/s]"),
        (grid[1, 1], run.v, "(d) auxiliary control v", "[rad/s^2]"),
        (grid[1, 2], run.u, "(e) torques u (dots: g(q_d))", "[N m]"),
    )
    colors = plt.get_cmap("tab10").colors
    for cell, data, title, unit in panels:
        ax = fig.add_subplot(cell)
        for j, name in enumerate(run.joint_names):
            ax.plot(run.t, data[:, j], color=colors[j % 10], lw=1.3, label=name)
        ax.axvline(run.t_f, color="0.5", lw=0.8, ls=":")
        ax.set_title(title, fontsize=10)
        ax.set_ylabel(unit)
        ax.set_xlabel("t [s]")
        ax.grid(True, alpha=0.3)
    ax.plot(np.full(run.g_d.size, run.t[-1]), run.g_d, ls="none", marker="o", mfc="none", color="k", ms=5)
    fig.axes[1].legend(fontsize=8, ncol=2)
    fig.suptitle(
        f"Fig. 2: {len(run.joint_names)}-joint arm, computed torque (27) + TBG law (10), t_f = {run.t_f:g} s",
        fontsize=11,
    )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
