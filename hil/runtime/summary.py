"""The summary of a finished run (the JSON `--json` prints and `--record` writes), per joint and overall.

For one joint the keys are those of v1 (settling_time, settled_within_tau_s, final_error, ...); with
several, each joint has its entry under `joints` and the top level reports the worst joint. The summary
reads a `RunRecord`, the frozen account of the run that hil.runtime.run.Run hands over when it has
stopped, not the Run itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from hil.runtime import settling as reports
from hil.runtime.outcome import ExitReason
from hil.runtime.pacing import LoopStats
from hil.runtime.record import RowLayout


@dataclass(frozen=True)
class RunRecord:
    """What a run did, as the summary needs it: the rows (layout `layout`), the controller's segment log,
    the settling tolerances [rad, rad/s] and the period [s]; the supervisor's torque clamp (m,) [N m],
    arming time [s], cycle count and missed reads; the safe stop's report (None: no group to stop), the
    loop's timing figures, the feasibility checks, the notes and the events (t, text, level)."""

    rows: np.ndarray
    layout: RowLayout
    segment_log: tuple[dict[str, Any], ...]
    settle_angle_tol: float
    settle_speed_tol: float
    period: float
    tau_max: tuple[float, ...]
    t_arm: float
    cycles: int
    missed_reads: int
    torque_sent: bool  # the supervisor sent Torque Enable 1 (else an unconfirmed stop armed nothing)
    stop: Any  # drivers' StopReport: confirmed, failures
    loop: LoopStats
    feasibility: tuple[dict[str, Any], ...] = ()
    notes: tuple[str, ...] = ()
    events: tuple[tuple[float, str, str], ...] = ()
    link_lost: bool = True  # the run ended because its reads failed (a NaN tail is then no evidence)


def joint_reports(record: RunRecord) -> list[dict[str, Any]]:
    """Per joint: its MOVE/HOLD segments' settling, final error and peak torque (the summary's `joints`)."""
    return [_joint_report(record, j) for j in range(record.layout.m)]


def _joint_report(record: RunRecord, j: int) -> dict[str, Any]:
    lay, rows = record.layout, record.rows
    i_t = lay.index["t"]
    i_q, i_dq = int(lay.joint_index["theta"][j]), int(lay.joint_index["dtheta"][j])
    i_tau, i_pwm = int(lay.joint_index["tau"][j]), int(lay.joint_index["goal_pwm"][j])
    segments = reports.segment_reports(
        rows,
        list(record.segment_log),
        record.settle_angle_tol,
        record.settle_speed_tol,
        record.period,
        cols=(i_t, i_q, i_dq),
        joint=j,
        link_lost=record.link_lost,
    )
    main = reports.main_segment(segments)
    target = main["target"] if main else math.nan
    return {
        "name": lay.joint_names[j],
        "tau_s": main["tau_s"] if main else None,
        "settling_time": main["settling_time"] if main else None,
        "settled_within_tau_s": main["settled_within_tau_s"] if main else None,
        "final_error": reports.final_error(rows, target, (i_q, i_dq)),
        "peak_torque": reports.peak_torque(rows, int(lay.joint_index["tau"][j])),
        "segments": segments,
        "hold": reports.hold_report(rows, (i_t, lay.index["state"], i_tau, i_pwm, i_q)),
    }


def worst_joint(joints: list[dict[str, Any]]) -> dict[str, Any]:
    """The top-level figures: the latest settling, the largest errors (for one joint, its own figures:
    the keys and values of v1)."""
    times = [j["settling_time"] for j in joints]
    settled = [j["settled_within_tau_s"] for j in joints]
    errors = [j["final_error"] for j in joints]
    return {
        "tau_s": joints[0]["tau_s"],
        "settling_time": None if any(t is None for t in times) else max(times),
        "settled_within_tau_s": None if any(s is None for s in settled) else all(settled),
        "final_error": None
        if any(e is None for e in errors)
        else {k: max(e[k] for e in errors) for k in ("angle", "speed")},
        "peak_torque": max(j["peak_torque"] for j in joints),
        "segments": joints[0]["segments"],
    }


def _stop_entry(stop: Any, torque_sent: bool) -> dict[str, Any]:
    """The safe stop's result; with `torque_sent: false` when it was not confirmed but the run never
    switched torque on (not an "unconfirmed stop": nothing was armed, e.g. no servo answered)."""
    entry = {"confirmed": stop.confirmed, "failures": list(stop.failures)}
    return entry if torque_sent or stop.confirmed else {**entry, "torque_sent": False}


def target_view(joints: list[dict[str, Any]]) -> dict[str, Any]:
    """What `missed_target` reads of the joints' reports, as the summary has it: for one joint its
    figures at the top level (no name), for several each under `joints`."""
    return {"joints": joints} if len(joints) > 1 else worst_joint(joints)


def run_summary(
    record: RunRecord, reason: ExitReason, detail: str, joints: list[dict[str, Any]] | None = None
) -> dict[str, Any]:
    """The summary of `record` ended for `reason` (`joints`: its `joint_reports`, if computed already)."""
    joints = joints if joints is not None else joint_reports(record)
    top = worst_joint(joints)
    stop = record.stop
    tau_max = [reports.finite_or_none(float(x)) for x in record.tau_max]
    out: dict[str, Any] = {
        "exit_reason": reason.value,
        "detail": detail,
        "exit_code": reason.exit_code,
        **top,
        "torque_clamp": tau_max[0] if len(tau_max) == 1 else tau_max,
        "t_arm": reports.finite_or_none(record.t_arm),
        "cycles": record.cycles,
        "missed_reads": record.missed_reads,
        "safe_stop": None if stop is None else _stop_entry(stop, record.torque_sent),
        "loop": record.loop.as_dict(),
        "feasibility": list(record.feasibility),
        "notes": list(record.notes),
        "events": [{"t": t, "text": text, "level": level} for t, text, level in record.events],
    }
    if len(joints) > 1:
        out["joints"] = joints
    else:  # the hold's stillness (settling.hold_report); with several joints each has its own
        out["hold"] = joints[0]["hold"]
    return out


def missed_target(summary: dict[str, Any], angle_tol: float, speed_tol: float) -> str | None:
    """Why a run that completed its plan did not meet it, or None: every MOVE segment of every joint must
    have settled within tau_s (one and a half periods of grace for the sample grid), and every joint must
    end within the settling tolerances of its target."""
    joints = summary.get("joints") or [summary]  # one joint: the top level, which has no name
    misses = []
    for j in joints:
        who = f"joint {j['name']}: " if j.get("name") else ""
        for seg in j.get("segments", []):
            if seg.get("phase") != "MOVE" or seg.get("settled_within_tau_s"):
                continue
            ts = seg.get("settling_time")
            when = "never settled" if ts is None else f"settled at {ts:.3f} s"
            misses.append(
                f"{who}move {seg['index']} to {seg['target']:.4f} rad {when}, tau_s {seg['tau_s']:g} s"
            )
        fe = j.get("final_error")
        if fe is None or fe["angle"] >= angle_tol or fe["speed"] >= speed_tol:
            err = "no valid final state" if fe is None else f"{fe['angle']:.4f} rad, {fe['speed']:.4f} rad/s"
            misses.append(f"{who}ended off target ({err}; tolerance {angle_tol:g} rad, {speed_tol:g} rad/s)")
    return "; ".join(misses) if misses else None
