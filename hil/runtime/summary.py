"""The summary of a finished run (the JSON `--json` prints and `--record` writes), per joint and overall.

For one joint the keys are those of v1 (settling_time, settled_within_tau_s, final_error, ...); with
several, each joint has its entry under `joints` and the top level reports the worst joint.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from hil.runtime import settling as reports
from hil.runtime.outcome import ExitReason

if TYPE_CHECKING:
    from hil.runtime.run import Run


def _joint_report(run: Run, rows: Any, j: int) -> dict[str, Any]:
    lay, spec = run.layout, run.spec
    i_t = lay.index["t"]
    i_q, i_dq = int(lay.joint_index["theta"][j]), int(lay.joint_index["dtheta"][j])
    i_tau, i_pwm = int(lay.joint_index["tau"][j]), int(lay.joint_index["goal_pwm"][j])
    segments = reports.segment_reports(
        rows,
        run.controller.segment_log,
        spec.settle_angle_tol,
        spec.settle_speed_tol,
        run.period,
        cols=(i_t, i_q, i_dq),
        joint=j,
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


def _worst(joints: list[dict[str, Any]]) -> dict[str, Any]:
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


def run_summary(run: Run, reason: ExitReason, detail: str) -> dict[str, Any]:
    rows = run.cycles.rows()
    joints = [_joint_report(run, rows, j) for j in range(run.layout.m)]
    top = _worst(joints)
    sup = run.supervisor
    stop = run.outcome.stop if run.outcome is not None else None
    tau_max = [reports.finite_or_none(float(x)) for x in sup.tau_max]
    out: dict[str, Any] = {
        "exit_reason": reason.value,
        "detail": detail,
        "exit_code": reason.exit_code,
        **top,
        "torque_clamp": tau_max[0] if len(tau_max) == 1 else tau_max,
        "t_arm": reports.finite_or_none(sup.t_arm),
        "cycles": run.cycles.n,
        "missed_reads": sup.missed_reads,
        "safe_stop": None if stop is None else {"confirmed": stop.confirmed, "failures": list(stop.failures)},
        "loop": run._stats().as_dict(),
        "feasibility": run.feasibility,
        "notes": run.notes,
        "events": [{"t": t, "text": text, "level": level} for t, text, level in run.events],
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
