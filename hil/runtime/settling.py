"""What a run reports: settling per segment and the summary of the recorded cycles (pure functions).

The run's rows are the recording's (hil.telemetry.schema.CYCLE_COLUMNS); angles are pendulum angles.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from hil.telemetry.schema import COLUMN_INDEX, Phase


def settling(
    rows: np.ndarray,
    t_i: float,
    target: float,
    tau_s: float,
    angle_tol: float,
    speed_tol: float,
    period: float,
    cols: tuple[int, int, int] | None = None,
    link_lost: bool = True,
) -> dict[str, Any]:
    """Settling time: from t_i until |q - target| < angle_tol and |dq| < speed_tol for the rest of `rows`.

    A cycle whose read failed (NaN state) inside the hold says nothing about the pendulum and does not
    count against settling; the valid reads around it do. But a run whose reads stop (a NaN tail with
    `link_lost`: the run ended because its reads failed, before the hold ended) or never start (all NaN)
    has no evidence of the end state and is never settled: settling_time None, settled_within_tau_s False.
    Without `link_lost` (the run ended for another reason, its link alive by the supervisor's count) a NaN
    tail is missed reads as inside the hold: on a pty under load the last of 500 reads sometimes timed
    out. "Within tau_s" allows one and a half periods for the sample grid."""
    i_t, i_q, i_dq = cols or (COLUMN_INDEX["t"], COLUMN_INDEX["theta"], COLUMN_INDEX["dtheta"])
    never = {"settling_time": None, "settled_within_tau_s": False}
    if rows.shape[0] == 0:
        return never
    q, dq = rows[:, i_q], rows[:, i_dq]
    valid = ~(np.isnan(q) | np.isnan(dq))
    if not valid.any() or (link_lost and not valid[-1]):
        return never  # the last cycles have no read: comms were lost (or never established)
    ok = ~valid | ((np.abs(q - target) < angle_tol) & (np.abs(dq) < speed_tol))
    bad = np.flatnonzero(~ok)
    after = 0 if bad.size == 0 else int(bad[-1]) + 1
    if after >= rows.shape[0]:
        return never
    # the settled interval starts at its first valid read, not at a missed one before it
    first_ok = after + int(np.argmax(valid[after:]))
    ts = float(rows[first_ok, i_t] - t_i)
    return {"settling_time": ts, "settled_within_tau_s": ts <= tau_s + period * 1.5}


def segment_reports(
    rows: np.ndarray,
    segment_log: Sequence[dict[str, Any]],
    angle_tol: float,
    speed_tol: float,
    period: float,
    cols: tuple[int, int, int] | None = None,
    joint: int = 0,
    link_lost: bool = True,
) -> list[dict[str, Any]]:
    """Each logged segment with its settling, over the rows from its start to the next one's; a segment
    starts at the first row at or after its t_i (or at its logged `row_start`). `cols` are the t, theta and
    dtheta columns of the joint reported on (default: the single-joint layout), `joint` its index into a
    segment's `targets`; `link_lost` as in `settling`."""
    i_t = cols[0] if cols else COLUMN_INDEX["t"]
    starts = [
        int(info["row_start"]) if "row_start" in info else int(np.searchsorted(rows[:, i_t], info["t_i"]))
        for info in segment_log
    ]
    out = []
    for k, info in enumerate(segment_log):
        end = starts[k + 1] if k + 1 < len(segment_log) else rows.shape[0]
        seg_rows = rows[starts[k] : end]
        target = info["targets"][joint] if "targets" in info else info["target"]
        report = settling(
            seg_rows, info["t_i"], target, info["tau_s"], angle_tol, speed_tol, period, cols, link_lost
        )
        out.append({**info, "row_start": starts[k], "target": target, **report})
    return out


def main_segment(segments: Sequence[dict[str, Any]]) -> dict[str, Any] | None:
    """The segment a summary reports on: the last MOVE (the experiment proper), else the last one."""
    return next(
        (s for s in reversed(segments) if s["phase"] == Phase.MOVE.name), segments[-1] if segments else None
    )


def final_error(
    rows: np.ndarray, target: float, cols: tuple[int, int] | None = None
) -> dict[str, float] | None:
    """|q - target| and |dq| at the last cycle with a valid read (`cols`: the theta and dtheta columns)."""
    i_q, i_dq = cols or (COLUMN_INDEX["theta"], COLUMN_INDEX["dtheta"])
    valid = ~np.isnan(rows[:, i_q])  # rows is (N, W), N >= 0: a run with no cycles gives no valid read
    if not np.any(valid):
        return None
    last = rows[valid][-1]
    return {"angle": float(abs(last[i_q] - target)), "speed": float(abs(last[i_dq]))}


def peak_torque(rows: np.ndarray, col: int | None = None) -> float:
    """The largest |tau| recorded (0 when no cycle has a torque, e.g. a run with no cycles)."""
    tau = rows[:, COLUMN_INDEX["tau"] if col is None else col]
    return float(np.nanmax(np.abs(tau))) if np.any(np.isfinite(tau)) else 0.0


def finite_or_none(x: float) -> float | None:
    return x if math.isfinite(x) else None


def hold_report(
    rows: np.ndarray, cols: tuple[int, int, int, int, int], window: float = 1.0
) -> dict[str, Any] | None:
    """How still the hold is over its last `window` seconds (cols: t, state, tau, goal_pwm, theta):
    peak to peak of tau [N m], Goal PWM [counts] and theta [rad], and the per-cycle torque step
    |tau_k - tau_(k-1)| (p99 and max) [N m], the chatter a geared servo makes audible. None without a
    HOLD phase (or without two valid cycles in it)."""
    i_t, i_state, i_tau, i_pwm, i_q = cols
    hold = rows[rows[:, i_state] == Phase.HOLD]
    hold = hold[np.isfinite(hold[:, i_tau]) & np.isfinite(hold[:, i_q])]
    if hold.shape[0] < 2:
        return None
    w = hold[hold[:, i_t] > hold[-1, i_t] - window]
    if w.shape[0] < 2:
        return None
    tau, pwm, q = w[:, i_tau], w[:, i_pwm], w[:, i_q]
    step = np.abs(np.diff(tau))
    return {
        "window_s": float(w[-1, i_t] - w[0, i_t]),
        "tau_pp": float(np.ptp(tau)),
        "pwm_pp": float(np.nanmax(pwm) - np.nanmin(pwm)) if np.any(np.isfinite(pwm)) else None,
        "theta_pp": float(np.ptp(q)),
        "tau_step_p99": float(np.percentile(step, 99)),
        "tau_step_max": float(step.max()),
    }
