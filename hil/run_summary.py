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
) -> dict[str, Any]:
    """Settling time: from t_i until |q - target| < angle_tol and |dq| < speed_tol for the rest of `rows`.

    A cycle whose read failed (NaN state, a missed read within the tolerance) says nothing about the
    pendulum and does not count against settling; the cycles around it do. "Within tau_s" allows one
    and a half periods for the sample grid."""
    col = COLUMN_INDEX
    if rows.shape[0] == 0:
        return {"settling_time": None, "settled_within_tau_s": False}
    q, dq = rows[:, col["theta"]], rows[:, col["dtheta"]]
    unknown = np.isnan(q) | np.isnan(dq)
    ok = unknown | ((np.abs(q - target) < angle_tol) & (np.abs(dq) < speed_tol))
    bad = np.flatnonzero(~ok)
    first_ok = 0 if bad.size == 0 else int(bad[-1]) + 1
    if first_ok >= rows.shape[0]:
        return {"settling_time": None, "settled_within_tau_s": False}
    ts = float(rows[first_ok, col["t"]] - t_i)
    return {"settling_time": ts, "settled_within_tau_s": ts <= tau_s + period * 1.5}


def segment_reports(
    rows: np.ndarray, segment_log: Sequence[dict[str, Any]], angle_tol: float, speed_tol: float, period: float
) -> list[dict[str, Any]]:
    """Each logged segment with its settling, over the rows from its start to the next one's."""
    out = []
    for k, info in enumerate(segment_log):
        end = segment_log[k + 1]["row_start"] if k + 1 < len(segment_log) else rows.shape[0]
        seg_rows = rows[info["row_start"] : end]
        out.append(
            {
                **info,
                **settling(
                    seg_rows, info["t_i"], info["target"], info["tau_s"], angle_tol, speed_tol, period
                ),
            }
        )
    return out


def main_segment(segments: Sequence[dict[str, Any]]) -> dict[str, Any] | None:
    """The segment a summary reports on: the last MOVE (the experiment proper), else the last one."""
    return next(
        (s for s in reversed(segments) if s["phase"] == Phase.MOVE.name), segments[-1] if segments else None
    )


def final_error(rows: np.ndarray, target: float) -> dict[str, float] | None:
    """|q - target| and |dq| at the last cycle with a valid read."""
    col = COLUMN_INDEX
    valid = ~np.isnan(rows[:, col["theta"]]) if rows.shape[0] else np.zeros(0, dtype=bool)
    if not np.any(valid):
        return None
    last = rows[valid][-1]
    return {"angle": float(abs(last[col["theta"]] - target)), "speed": float(abs(last[col["dtheta"]]))}


def peak_torque(rows: np.ndarray) -> float:
    tau = rows[:, COLUMN_INDEX["tau"]] if rows.shape[0] else np.zeros(0)
    return float(np.nanmax(np.abs(tau))) if np.any(np.isfinite(tau)) else 0.0


def finite_or_none(x: float) -> float | None:
    return x if math.isfinite(x) else None
