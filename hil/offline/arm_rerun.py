"""The arm run in Rerun: the arm moving in 3D (a line strip through the joint origins, per stored
sample, on `sim_time`) beside the time series of Fig. 2 (b)-(e). Whole arrays, one `send_columns`
per entity; rerun is imported only when a sink exists."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from hil.models.rigid_body import RigidBodyModel
    from hil.offline.arm import ArmRun

ROOT = "arm"
SERIES = (
    ("e", "joint errors q - q_d [rad]"),
    ("qd", "joint velocities [rad/s]"),
    ("v", "auxiliary control v [rad/s^2]"),
    ("u", "torques u [N m]"),
)


def arm_positions(run: ArmRun, model: RigidBodyModel, every: int) -> tuple[np.ndarray, np.ndarray]:
    """(t (T,), joint-origin polylines (T, k, 3)) for every `every`-th output sample and the last."""
    idx = np.unique(np.append(np.arange(0, run.t.size, every), run.t.size - 1))
    return run.t[idx], np.array([model.positions(run.q[k]) for k in idx])


def log_arm(sink: Any, run: ArmRun, model: RigidBodyModel, summary_md: str, every: int = 10) -> None:
    """Send everything: `arm/world/arm` (moving), `arm/world/initial`, `arm/world/desired` (static),
    `arm/<e|qd|v|u>` (one series per joint), `arm/g_qd` (static markdown in the summary)."""
    import rerun as rr

    from hil.telemetry.blueprint import TIMELINE
    from hil.telemetry.offline import send_blueprint, send_markdown
    from hil.telemetry.rerun_sink import log_series

    names = list(run.joint_names)
    for key, _ in SERIES:
        log_series(sink, f"{ROOT}/{key}", run.t, getattr(run, key), names)
    t, pts = arm_positions(run, model, every)
    T, k = pts.shape[:2]
    rec = sink.rec
    rec.log(f"{ROOT}/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)  # URDF world: z up
    rec.log(f"{ROOT}/world/initial", rr.LineStrips3D([pts[0]], colors=[(40, 170, 60)]), static=True)
    rec.log(
        f"{ROOT}/world/desired",
        rr.LineStrips3D([model.positions(run.q_d)], colors=[(210, 40, 40)]),
        static=True,
    )
    rec.send_columns(
        f"{ROOT}/world/arm",
        indexes=[rr.TimeColumn(TIMELINE, duration=t)],
        columns=[
            *rr.LineStrips3D.columns(strips=list(pts)).partition([1] * T),
            *rr.Points3D.columns(positions=pts.reshape(-1, 3)).partition([k] * T),
        ],
    )
    send_markdown(sink, f"{ROOT}/summary", summary_md)
    send_blueprint(sink, arm_blueprint())


def arm_blueprint() -> Any:
    """The 3D view on the left, the four time series and the summary on the right."""
    import rerun.blueprint as rrb

    from hil.telemetry.blueprint import TIMELINE

    plots = [rrb.TimeSeriesView(origin=f"{ROOT}/{key}", name=title) for key, title in SERIES]
    right = rrb.Vertical(
        rrb.Grid(*plots), rrb.TextDocumentView(origin=f"{ROOT}/summary", name="summary"), row_shares=[3, 1]
    )
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Spatial3DView(origin=f"{ROOT}/world", name="arm (joint origins)"), right),
        rrb.TimePanel(timeline=TIMELINE, state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )
