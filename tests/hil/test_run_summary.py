"""The settling metric users read in every run summary."""

import math

import numpy as np
import pytest

from hil.runtime.settling import (
    final_error,
    finite_or_none,
    main_segment,
    peak_torque,
    segment_reports,
    settling,
)
from hil.telemetry.schema import COLUMN_INDEX, CYCLE_COLUMNS, Phase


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


def test_a_nan_tail_is_never_settled() -> None:
    """Comms lost at 1.5 s with the pendulum in tolerance: no read says where it ended, so not settled."""
    t = np.arange(0, 5, 1e-3)
    q = np.full_like(t, math.pi)
    dq = np.zeros_like(t)
    q[1500:], dq[1500:] = np.nan, np.nan
    out = settling(_rows(t, q, dq), 0.0, math.pi, 3.0, 0.01, 0.05, 1e-3)
    assert out == {"settling_time": None, "settled_within_tau_s": False}
    q[-1], dq[-1] = math.pi, 0.0  # one read at the very end is evidence again
    out = settling(_rows(t, q, dq), 0.0, math.pi, 3.0, 0.01, 0.05, 1e-3)
    assert out == {"settling_time": 0.0, "settled_within_tau_s": True}


def test_a_nan_tail_of_a_live_link_is_judged_on_the_reads_before_it() -> None:
    """The last reads of a completed run timed out (a pty under load) but the link was alive (the run
    did not end on lost comms): the valid reads before the tail decide, as for a miss inside the hold."""
    t = np.arange(0, 5, 1e-3)
    q, dq = np.full_like(t, math.pi), np.zeros_like(t)
    q[:1000] = 0.0  # arrives at t = 1 s
    q[-4:], dq[-4:] = np.nan, np.nan
    out = settling(_rows(t, q, dq), 0.0, math.pi, 3.0, 0.01, 0.05, 1e-3, link_lost=False)
    assert out == {"settling_time": 1.0, "settled_within_tau_s": True}
    out = settling(_rows(t, q, dq), 0.0, math.pi, 3.0, 0.01, 0.05, 1e-3)  # the same rows, link lost
    assert out == {"settling_time": None, "settled_within_tau_s": False}
    q[-20] = 0.0  # an excursion before the tail still counts
    out = settling(_rows(t, q, dq), 0.0, math.pi, 3.0, 0.01, 0.05, 1e-3, link_lost=False)
    assert out["settling_time"] == pytest.approx(t[-19]) and not out["settled_within_tau_s"]
    nan = np.full_like(t, np.nan)  # and no read at all is never evidence
    out = settling(_rows(t, nan, nan), 0.0, math.pi, 3.0, 0.01, 0.05, 1e-3, link_lost=False)
    assert out == {"settling_time": None, "settled_within_tau_s": False}


def test_a_nan_speed_alone_is_a_missed_read() -> None:
    t = np.arange(0, 2, 1e-3)
    q, dq = np.full_like(t, math.pi), np.zeros_like(t)
    dq[-1] = np.nan
    assert settling(_rows(t, q, dq), 0.0, math.pi, 3.0, 0.01, 0.05, 1e-3)["settling_time"] is None


def test_an_all_nan_run_is_never_settled() -> None:
    t = np.arange(0, 1, 1e-3)
    nan = np.full_like(t, np.nan)
    out = settling(_rows(t, nan, nan), 0.0, math.pi, 3.0, 0.01, 0.05, 1e-3)
    assert out == {"settling_time": None, "settled_within_tau_s": False}
    assert final_error(_rows(t, nan, nan), math.pi) is None


def test_settling_starts_at_the_first_valid_read_after_the_last_excursion() -> None:
    t = np.arange(0, 3, 1e-3)
    q, dq = np.full_like(t, math.pi), np.zeros_like(t)
    q[:1000] = 0.0  # away until 1.0 s
    q[1000:1003] = np.nan  # then three missed reads
    out = settling(_rows(t, q, dq), 0.0, math.pi, 3.0, 0.01, 0.05, 1e-3)
    assert out["settling_time"] == t[1003]


def test_the_grace_is_one_and_a_half_periods() -> None:
    """tau_s = 1 s, period 0.1 s: settling at 1.1 s is within (1 + 0.15), at 1.2 s is not."""
    t = np.round(np.arange(0, 3, 0.1), 10)
    for t_settle, within in ((1.1, True), (1.2, False), (1.0, True)):
        q = np.where(t < t_settle - 1e-9, 0.0, math.pi)
        out = settling(_rows(t, q, 0 * t), 0.0, math.pi, 1.0, 0.01, 0.05, 0.1)
        assert out["settling_time"] == pytest.approx(t_settle) and out["settled_within_tau_s"] is within


def test_both_tolerances_are_strict_and_use_the_target() -> None:
    t = np.arange(0, 1, 1e-3)
    q = np.full_like(t, 1.0)
    rows = _rows(t, q, 0 * t)
    assert settling(rows, 0.0, 1.0 + 0.01, 3.0, 0.01, 0.05, 1e-3)["settling_time"] is None  # |e| = tol
    assert settling(rows, 0.0, 1.0 - 0.009, 3.0, 0.01, 0.05, 1e-3)["settling_time"] == 0.0
    assert settling(rows, 0.0, 1.0 - 0.011, 3.0, 0.01, 0.05, 1e-3)["settling_time"] is None
    rows = _rows(t, q, np.full_like(t, -0.05))
    assert settling(rows, 0.0, 1.0, 3.0, 0.01, 0.05, 1e-3)["settling_time"] is None  # |dq| = tol
    rows = _rows(t, q, np.full_like(t, -0.049))
    assert settling(rows, 0.5, 1.0, 3.0, 0.01, 0.05, 1e-3)["settling_time"] == -0.5  # measured from t_i


def _two_segments() -> tuple[np.ndarray, list[dict]]:
    """A REACH to 1.0 rad from t = 0 (there at 0.5 s), then a MOVE to pi from t = 2 s (there at 3.25 s)."""
    t = np.arange(0, 5, 1e-3)
    q = np.where(t < 0.5, 2 * t, 1.0)
    q = np.where(t >= 2.0, np.minimum(math.pi, 1.0 + (math.pi - 1.0) * (t - 2.0) / 1.25), q)
    q[(t >= 3.25)] = math.pi
    log = [
        {"phase": Phase.REACH.name, "t_i": 0.0, "target": 1.0, "tau_s": 0.5},
        {"phase": Phase.MOVE.name, "t_i": 2.0, "target": math.pi, "tau_s": 1.0},
    ]
    return _rows(t, q, 0 * t), log


def test_each_segment_is_settled_over_its_own_rows() -> None:
    rows, log = _two_segments()
    reach, move = segment_reports(rows, log, 0.01, 0.05, 1e-3)
    assert reach["row_start"] == 0 and move["row_start"] == 2000  # the first row at or after t_i
    # |q - 1| < 0.01 from 2 t > 0.99, the first grid point t = 0.496 s; its rows end before the MOVE's
    assert reach["settling_time"] == pytest.approx(0.496, abs=1e-9) and reach["settled_within_tau_s"]
    # |q - pi| < 0.01 once (t - 2) > 1.25 (1 - 0.01 / (pi - 1)): t = 3.245 s (the grid's next point after)
    expected = math.ceil(1.25 * (1 - 0.01 / (math.pi - 1.0)) * 1000 + 1e-9) / 1000
    assert move["settling_time"] == pytest.approx(expected, abs=1e-9)
    assert move["settled_within_tau_s"] is False  # 1.245 s > tau_s 1 s + 1.5 ms
    assert move["phase"] == Phase.MOVE.name and move["target"] == math.pi  # the log entry is kept


def test_a_logged_row_start_and_a_joints_target_are_used() -> None:
    rows, log = _two_segments()
    two = np.concatenate([rows, rows[:, [COLUMN_INDEX["theta"], COLUMN_INDEX["dtheta"]]]], axis=1)
    w = rows.shape[1]
    bare = [{k: v for k, v in info.items() if k != "target"} for info in log]  # only "targets"
    log2 = [
        {**bare[0], "targets": [9.0, 1.0], "row_start": 0},
        {**bare[1], "targets": [9.0, math.pi], "row_start": 2400},  # logged later than t_i: used as is
    ]
    reach, move = segment_reports(two, log2, 0.01, 0.05, 1e-3, cols=(COLUMN_INDEX["t"], w, w + 1), joint=1)
    assert move["row_start"] == 2400 and move["target"] == math.pi and reach["target"] == 1.0
    assert reach["settling_time"] is None  # its rows now run to row 2400, past the MOVE's start at 2 s
    assert move["settling_time"] == pytest.approx(1.245, abs=1e-9)  # still measured from t_i
    joint0 = segment_reports(two, log2, 0.01, 0.05, 1e-3, joint=0)  # target 9 never reached
    assert joint0[0]["settling_time"] is None and joint0[1]["settling_time"] is None


def test_the_summary_reports_the_last_move() -> None:
    reach, move = {"phase": Phase.REACH.name, "k": 0}, {"phase": Phase.MOVE.name, "k": 1}
    assert main_segment([reach, move, {"phase": Phase.REACH.name, "k": 2}]) == move
    assert main_segment([move, {**move, "k": 3}]) == {**move, "k": 3}
    assert main_segment([reach, {**reach, "k": 4}, {**reach, "k": 5}]) == {**reach, "k": 5}
    assert main_segment([]) is None


def test_peak_torque_is_the_largest_magnitude_ignoring_missed_cycles() -> None:
    rows = np.zeros((4, len(CYCLE_COLUMNS)))
    rows[:, COLUMN_INDEX["tau"]] = [0.1, -0.3, np.nan, 0.2]
    assert peak_torque(rows) == 0.3
    rows[:, 0] = [0.0, 0.5, -0.7, np.nan]
    assert peak_torque(rows, 0) == 0.7
    rows[:, COLUMN_INDEX["tau"]] = np.nan
    assert peak_torque(rows) == 0.0
    assert peak_torque(rows[:0]) == 0.0


def test_finite_or_none() -> None:
    assert finite_or_none(1.5) == 1.5 and finite_or_none(-0.0) == 0.0
    assert finite_or_none(math.inf) is None and finite_or_none(-math.inf) is None
    assert finite_or_none(math.nan) is None


def test_a_joints_columns_and_target_are_used_and_three_segments_end_at_the_next_start() -> None:
    """The t, theta, dtheta columns of another layout (here 2, 0, 1), the default joint 0 of "targets", and
    each segment's rows ending where the next one starts."""
    rows, log = _two_segments()
    t, q = rows[:, COLUMN_INDEX["t"]], rows[:, COLUMN_INDEX["theta"]]
    alt = np.column_stack([q, rows[:, COLUMN_INDEX["dtheta"]], t + 100.0])  # t shifted: only cols[0] is t
    third = {"phase": Phase.REACH.name, "t_i": 104.0, "targets": [math.pi, 0.0], "tau_s": 0.5}
    segs = [
        {"phase": log[0]["phase"], "t_i": 100.0, "targets": [1.0, 7.0], "tau_s": 0.5},
        {"phase": log[1]["phase"], "t_i": 102.0, "targets": [math.pi, 7.0], "tau_s": 1.0},
        third,
    ]
    a, b, c = segment_reports(alt, segs, 0.01, 0.05, 1e-3, cols=(2, 0, 1))
    assert (a["row_start"], b["row_start"], c["row_start"]) == (0, 2000, 4000)
    assert (a["target"], b["target"], c["target"]) == (1.0, math.pi, math.pi)
    assert a["settling_time"] == pytest.approx(0.496, abs=1e-9)
    assert b["settling_time"] == pytest.approx(1.245, abs=1e-9)
    assert c["settling_time"] == 0.0  # at pi from its first row


def test_settling_of_no_rows_and_of_one_row() -> None:
    empty = np.zeros((0, len(CYCLE_COLUMNS)))
    assert settling(empty, 0.0, 1.0, 1.0, 0.01, 0.05, 1e-3) == {
        "settling_time": None,
        "settled_within_tau_s": False,
    }
    one = _rows(np.array([0.25]), np.array([1.0]), np.array([0.0]))
    assert settling(one, 0.0, 1.0, 1.0, 0.01, 0.05, 1e-3) == {
        "settling_time": 0.25,
        "settled_within_tau_s": True,
    }


def test_the_angle_tolerance_is_strict_and_the_grace_inclusive_at_exact_values() -> None:
    """Binary-exact values: |q - target| = angle_tol is not settled; ts = tau_s + 1.5 periods is within."""
    t = np.arange(17) * 0.25  # 0 .. 4 s, period 0.25 s
    at_tol = _rows(t, np.full(17, 1.25), 0 * t)
    assert settling(at_tol, 0.0, 1.0, 5.0, 0.25, 0.5, 0.25)["settling_time"] is None
    q = np.where(t < 2.75, 3.0, 1.0)
    out = settling(_rows(t, q, 0 * t), 0.0, 1.0, 2.375, 0.25, 0.5, 0.25)  # 2.375 + 0.375 = 2.75
    assert out == {"settling_time": 2.75, "settled_within_tau_s": True}


def test_final_error_is_at_the_last_valid_read() -> None:
    rows = _rows(np.arange(4.0), np.array([1.0, 2.0, 3.0, np.nan]), np.array([0.1, 0.2, -0.3, np.nan]))
    assert final_error(rows, 2.5) == {"angle": 0.5, "speed": 0.3}
    assert final_error(np.zeros((0, len(CYCLE_COLUMNS))), 2.5) is None
