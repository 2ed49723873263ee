"""What the live viewer shows: the entity layout of the cycle columns and the Rerun blueprint.

One entity per plot, each a multi-series `Scalars` (so one `send_columns` call covers several columns),
on the `sim_time` timeline. The blueprint is sent once, when the sink opens; every time series view
scrolls with the time cursor over the last `window` seconds.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import rerun as rr
import rerun.blueprint as rrb

TIMELINE = "sim_time"
PENDULUM = "pendulum"
EVENTS = "events"
TARGET = "plots/theta/target"  # theta_d, drawn beside theta (not a cycle column; see RerunSink.set_target)
SATURATION_MARKS = "plots/duty/saturated_marks"  # duty at the cycles where the torque clamp acted


@dataclass(frozen=True)
class SeriesGroup:
    """Cycle columns plotted together as one entity (one `Scalars` of width len(columns))."""

    entity: str
    columns: tuple[str, ...]
    names: tuple[str, ...]
    title: str


_CYCLE_GROUPS: tuple[SeriesGroup, ...] = (
    SeriesGroup("plots/theta", ("theta", "theta_ref"), ("θ", "θ_ref"), "angle θ (rad)"),
    SeriesGroup("plots/dtheta", ("dtheta", "dtheta_ref"), ("θ̇", "θ̇_ref"), "velocity θ̇ (rad/s)"),
    SeriesGroup("plots/error", ("e1", "e2"), ("e1 = θ - θ_d (rad)", "e2 = θ̇ (rad/s)"), "tracking error e"),
    SeriesGroup("plots/v", ("v",), ("v",), "virtual control v (rad/s²)"),
    SeriesGroup("plots/tau", ("tau",), ("τ",), "torque τ (N m)"),
    SeriesGroup("plots/duty", ("duty", "saturated"), ("duty", "saturated (0/1)"), "PWM duty"),
    SeriesGroup("plots/goal_pwm", ("goal_pwm",), ("Goal PWM",), "Goal PWM (counts)"),
    SeriesGroup("plots/voltage", ("voltage",), ("voltage",), "supply (V)"),
    SeriesGroup("plots/current", ("current",), ("Present Current",), "Present Current (A)"),
    SeriesGroup(
        "plots/timing",
        ("period", "t_read", "t_compute", "t_write", "t_log"),
        ("period", "read", "compute", "write", "log"),
        "loop period and phase times (s)",
    ),
    SeriesGroup("plots/state", ("state",), ("phase",), "lifecycle phase (Phase code)"),
)


def entity_groups(columns: Sequence[str]) -> tuple[SeriesGroup, ...]:
    """Groups for the given columns: the known layout for cycle columns, one plot per unknown column.

    `t` is the time index, never a series. A known group keeps only the columns present.
    """
    present = set(columns)
    groups: list[SeriesGroup] = []
    used = {"t"}
    for g in _CYCLE_GROUPS:
        keep = [(c, n) for c, n in zip(g.columns, g.names, strict=True) if c in present]
        if keep:
            groups.append(
                SeriesGroup(g.entity, tuple(c for c, _ in keep), tuple(n for _, n in keep), g.title)
            )
            used.update(c for c, _ in keep)
    for c in columns:
        if c not in used:
            groups.append(SeriesGroup(f"plots/{c}", (c,), (c,), c))
            used.add(c)
    return tuple(groups)


def _scrolling(window: float) -> rrb.VisibleTimeRange:
    return rrb.VisibleTimeRange(
        TIMELINE,
        start=rrb.TimeRangeBoundary.cursor_relative(seconds=-window),
        end=rrb.TimeRangeBoundary.cursor_relative(),
    )


def build_blueprint(groups: Sequence[SeriesGroup], window: float = 10.0) -> rrb.Blueprint:
    """Three columns: the motion (θ, θ̇, e), the effort (v, τ, PWM), the rig (3D pendulum, timing, events)."""
    views = {
        g.entity: rrb.TimeSeriesView(origin=g.entity, name=g.title, time_ranges=[_scrolling(window)])
        for g in groups
    }
    motion = [views.pop(e) for e in ("plots/theta", "plots/dtheta", "plots/error") if e in views]
    effort = [views.pop(e) for e in ("plots/v", "plots/tau") if e in views]
    tabs = ("plots/duty", "plots/goal_pwm", "plots/current", "plots/voltage", "plots/state")
    effort_tabs = [views.pop(e) for e in tabs if e in views]
    timing = [views.pop("plots/timing")] if "plots/timing" in views else []
    rest = list(views.values())
    if effort_tabs:
        effort.append(rrb.Tabs(*effort_tabs))
    rig: list[rrb.Container | rrb.View] = [rrb.Spatial3DView(origin=PENDULUM, name="pendulum")]
    rig += timing
    rig.append(rrb.TextLogView(origin=EVENTS, name="lifecycle events and faults"))
    columns: list[rrb.Container | rrb.View] = [rrb.Vertical(*col) for col in (motion, effort) if col]
    if rest:
        columns.append(rrb.Vertical(*rest))
    columns.append(rrb.Vertical(*rig))
    return rrb.Blueprint(rrb.Horizontal(*columns), collapse_panels=True)


def static_styles(groups: Sequence[SeriesGroup]) -> list[tuple[str, rr.AsComponents]]:
    """Series names (and markers for saturation), logged once as static data."""
    out: list[tuple[str, rr.AsComponents]] = [(g.entity, rr.SeriesLines(names=list(g.names))) for g in groups]
    out.append((TARGET, rr.SeriesLines(names=["θ_d"], colors=[[160, 160, 160]])))
    out.append(
        (
            SATURATION_MARKS,
            rr.SeriesPoints(names=["clamp active"], colors=[[230, 40, 40]], marker_sizes=[3.0]),
        )
    )
    out.append((PENDULUM, rr.ViewCoordinates.RIGHT_HAND_Z_UP))
    out.append((f"{PENDULUM}/pivot", rr.Points3D([[0.0, 0.0, 0.0]], radii=[0.008], colors=[[90, 90, 90]])))
    return out
