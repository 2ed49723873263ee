"""The settling metric users read in every run summary."""

import math

import numpy as np

from hil.run_summary import final_error, settling
from hil.telemetry.schema import COLUMN_INDEX, CYCLE_COLUMNS


def _rows(t: np.ndarray, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    rows = np.zeros((t.size, len(CYCLE_COLUMNS)))
    rows[:, COLUMN_INDEX["t"]], rows[:, COLUMN_INDEX["theta"]], rows[:, COLUMN_INDEX["dtheta"]] = t, q, dq
    return rows


def test_settling_is_the_first_time_after_which_both_tolerances_hold() -> None:
    t = np.arange(0, 5, 1e-3)
    q = math.pi - np.maximum(0.0, 1 - t / 2)  # reaches pi at t = 2 s, then stays
    rows = _rows(t, q, np.where(t < 2, 0.5, 0.0))
    out = settling(rows, 0.0, math.pi, 3.0, 0.01, 0.05, 1e-3)
    assert out["settling_time"] == 2.0 and out["settled_within_tau_s"]


def test_a_missed_read_does_not_unsettle_but_a_late_excursion_does() -> None:
    t = np.arange(0, 5, 1e-3)
    q = np.full_like(t, math.pi)
    q[3500] = np.nan  # a missed read in the hold
    assert settling(_rows(t, q, 0 * t), 0.0, math.pi, 3.0, 0.01, 0.05, 1e-3)["settling_time"] == 0.0
    q[4000] = math.pi + 0.02  # a real excursion at 4 s
    out = settling(_rows(t, q, 0 * t), 0.0, math.pi, 3.0, 0.01, 0.05, 1e-3)
    assert out["settling_time"] == t[4001] and not out["settled_within_tau_s"]


def test_never_settled_and_final_error() -> None:
    t = np.arange(0, 1, 1e-3)
    rows = _rows(t, np.zeros_like(t), np.zeros_like(t))
    assert settling(rows, 0.0, math.pi, 3.0, 0.01, 0.05, 1e-3)["settling_time"] is None
    rows[-1, COLUMN_INDEX["theta"]] = np.nan  # the last valid read counts
    assert final_error(rows, math.pi) == {"angle": math.pi, "speed": 0.0}
