"""The run summary (`--json`, `--record`'s .json) of real runs: every figure agrees with the recorded rows,
the emulated servo and the run's own state, computed here apart from hil.runtime.summary.

Short virtual-time runs through the real driver and dynamixel_sdk on the in-process emulator (a 0.3 rad
move in 0.3 s, 0.1 s hold): one joint with two lost replies mid-move, two joints with different targets,
a plan refused before arming, and a run never started. The plant is the controller's model here, so
that such short moves settle: what is under test is the summary's account of the rows, not the law's
robustness (tests/e2e runs the plant off the model, TRUE_PLANT). `missed_target` is also checked on
summaries written out by hand.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from hil.clock import VirtualClock
from hil.config.app import AppConfig, load_config, with_overrides
from hil.runtime.outcome import ExitReason
from hil.runtime.run import RunResult
from hil.runtime.summary import missed_target, run_summary, worst_joint
from hil.wiring.experiment import Experiment, RunOptions, build_experiment
from tests.e2e.conftest import ROOT

TAU_S, HOLD_S, PERIOD = 0.3, 0.1, 1e-3
ANGLE_TOL, SPEED_TOL = 0.01, 0.05  # configs/pendulum.toml settle_*_tol
STALL_12V = 1.79 / 8.6 * 12.0  # k_t / R * V [N m]: the clamp at the emulated 12 V supply


def _cfg(**experiment: Any) -> AppConfig:
    cfg = load_config(ROOT / "configs" / "pendulum.toml")
    # The plant is the controller's model, which has no gear play: backlash 0, not the emulated MX-28's
    # datasheet 0.33 deg (with it the 0.3 s move settles in 0.331 s: the law's robustness, not under test).
    rigid = {"plant": {"friction": {"backlash": 0.0}}}
    return with_overrides(
        cfg,
        experiment={"hold_s": HOLD_S, "realtime": False, "tau_s": TAU_S, "theta_d": 0.3, **experiment},
        emulator=rigid,
    )


class DropAt:
    """A sink that makes the emulated servo drop `k` replies once cycle `at` is recorded."""

    def __init__(self, at: int, k: int) -> None:
        self.at, self.k, self.n = at, k, 0
        self.exp: Experiment | None = None

    def append(self, row: np.ndarray) -> None:
        self.n += 1
        if self.n == self.at and self.exp is not None:
            self.exp.emulator.faults.drop_next(self.k)

    def event(self, t: float, text: str, level: str = "info") -> None:
        pass

    def close(self) -> None:
        pass


def _experiment(cfg: AppConfig, hook: DropAt | None = None) -> Experiment:
    exp = build_experiment(
        cfg, RunOptions(virtual_time=True), clock=VirtualClock(), extra_sinks=[hook] if hook else ()
    )
    if hook is not None:
        hook.exp = exp
    return exp


@pytest.fixture(scope="module")
def one() -> tuple[Experiment, RunResult]:
    exp = _experiment(_cfg(), DropAt(100, 2))
    return exp, exp.execute()


@pytest.fixture(scope="module")
def two() -> tuple[Experiment, RunResult]:
    joints = [{"name": "left", "id": 1}, {"name": "right", "id": 2, "theta_d": 0.5}]
    exp = _experiment(with_overrides(_cfg(), joint=joints))
    return exp, exp.execute()


def _col(res: RunResult, name: str) -> np.ndarray:
    return res.rows[:, list(res.columns).index(name)]


def _settling(t: np.ndarray, q: np.ndarray, dq: np.ndarray, t_i: float, target: float) -> float | None:
    """Written out: the time from t_i after which every valid read is within both tolerances."""
    last_bad = -1
    for k in range(t.size):
        if math.isnan(q[k]) or math.isnan(dq[k]):
            continue
        if not (abs(q[k] - target) < ANGLE_TOL and abs(dq[k]) < SPEED_TOL):
            last_bad = k
    k = last_bad + 1
    while k < t.size and math.isnan(q[k]):
        k += 1
    return None if k >= t.size else float(t[k] - t_i)


def _final(q: np.ndarray, dq: np.ndarray, target: float) -> dict[str, float]:
    k = int(np.flatnonzero(~np.isnan(q))[-1])
    return {"angle": abs(float(q[k]) - target), "speed": abs(float(dq[k]))}


# ---------------------------------------------------------------- one joint


def test_a_completed_run_reports_its_reason_and_the_settling_of_its_rows(one) -> None:
    exp, res = one
    s = run_summary(exp.run.record(), ExitReason.COMPLETED, "move and hold completed")
    assert (s["exit_reason"], s["detail"], s["exit_code"]) == ("completed", "move and hold completed", 0)
    t, q, dq = _col(res, "t"), _col(res, "theta"), _col(res, "dtheta")
    seg = exp.run.controller.segment_log[0]
    start = int(np.searchsorted(t, seg["t_i"]))
    expected = _settling(t[start:], q[start:], dq[start:], seg["t_i"], 0.3)
    assert expected is not None and expected < TAU_S
    assert s["tau_s"] == TAU_S
    assert s["settling_time"] == pytest.approx(expected, abs=1e-12)
    assert s["settled_within_tau_s"] is True
    assert s["final_error"] == pytest.approx(_final(q, dq, 0.3), abs=1e-15)
    assert s["peak_torque"] == float(np.nanmax(np.abs(_col(res, "tau"))))
    assert [g["target"] for g in s["segments"]] == [0.3] and s["segments"][0]["phase"] == "MOVE"
    assert "joints" not in s and "name" not in s


def test_a_run_whose_last_replies_are_lost_is_judged_on_the_reads_before_them(one) -> None:
    """The final two replies are dropped (fewer than max_missed_reads = 5: the link is alive): the run
    still completed and settled, as the valid reads before the tail show (tests/e2e/test_exit_paths.py:
    a muted servo, the link lost, is never settled)."""
    _exp, res = one
    n = res.rows.shape[0]
    exp = _experiment(_cfg(), DropAt(n - 2, 2))
    res2 = exp.execute()
    q2 = _col(res2, "theta")
    assert np.isnan(q2[-1]) and np.isnan(q2[-2]) and not np.isnan(q2[-3])  # the tail is the dropped replies
    s = res2.summary  # what --json prints
    t, dq = _col(res2, "t"), _col(res2, "dtheta")
    seg = exp.run.controller.segment_log[0]
    start = int(np.searchsorted(t, seg["t_i"]))
    expected = _settling(t[start:], q2[start:], dq[start:], seg["t_i"], 0.3)
    assert expected is not None and s["settling_time"] == pytest.approx(expected, abs=1e-12)
    assert s["settled_within_tau_s"] is True and s["exit_reason"] == "completed"


def test_the_reason_given_is_the_reason_reported(one) -> None:
    exp, _res = one
    s = run_summary(exp.run.record(), ExitReason.INTERRUPTED, "received SIGINT")
    assert (s["exit_reason"], s["detail"], s["exit_code"]) == ("interrupted", "received SIGINT", 130)
    s = run_summary(exp.run.record(), ExitReason.LIMIT, "speed limit")
    assert (s["exit_reason"], s["exit_code"]) == ("limit", 1)


def test_the_run_state_is_reported_as_it_was(one) -> None:
    exp, res = one
    s = run_summary(exp.run.record(), ExitReason.COMPLETED, "")
    assert s["torque_clamp"] == pytest.approx(STALL_12V, rel=1e-3)  # one joint: a number, not a list
    t, q = _col(res, "t"), _col(res, "theta")
    assert s["cycles"] == res.rows.shape[0]
    armed_rows = np.flatnonzero(_col(res, "state") > 2)  # after FIRST_READ
    assert s["t_arm"] == t[armed_rows[0]]
    assert s["missed_reads"] == 2 == int(np.sum(np.isnan(q)))  # the two dropped replies
    assert s["safe_stop"] == {"confirmed": True, "failures": []}
    assert exp.emulator.servo(1).register("Torque Enable") == 0
    assert s["loop"] == exp.run._stats().as_dict()
    # every loop cycle is timed, the one that found the plan's end too (it has no row, issue 26: a stall
    # before it shows); the first read (a row) is not a loop cycle
    assert res.reason is ExitReason.COMPLETED
    assert s["loop"]["cycles"] == s["cycles"]
    assert s["feasibility"] == exp.run.feasibility and s["feasibility"][0]["feasible"] is True
    assert s["notes"] == exp.run.notes
    assert [(e["t"], e["text"], e["level"]) for e in s["events"]] == exp.run.events
    assert s["events"][0]["text"] == "connect" and s["events"][0]["level"] == "info"


def test_the_run_missed_no_target_and_a_tighter_tolerance_says_by_how_much(one) -> None:
    exp, res = one
    s = run_summary(exp.run.record(), ExitReason.COMPLETED, "")
    assert missed_target(s, ANGLE_TOL, SPEED_TOL) is None
    fe = _final(_col(res, "theta"), _col(res, "dtheta"), 0.3)
    assert fe["angle"] > 1e-6  # the true plant is off the model: not exactly on target
    text = missed_target(s, fe["angle"], SPEED_TOL)
    assert text == (
        f"ended off target ({fe['angle']:.4f} rad, {fe['speed']:.4f} rad/s; tolerance {fe['angle']:g} rad, "
        f"{SPEED_TOL:g} rad/s)"
    )


# ---------------------------------------------------------------- two joints


def test_each_joint_reports_its_own_rows_and_the_top_level_its_worst(two) -> None:
    exp, res = two
    s = run_summary(exp.run.record(), ExitReason.COMPLETED, "move and hold completed")
    assert [j["name"] for j in s["joints"]] == ["left", "right"]
    t = _col(res, "t")
    seg = exp.run.controller.segment_log[0]
    start = int(np.searchsorted(t, seg["t_i"]))
    settle, final, peak = [], [], []
    for j, (name, target) in enumerate((("left", 0.3), ("right", 0.5))):
        q, dq = _col(res, f"theta.{name}"), _col(res, f"dtheta.{name}")
        rep = s["joints"][j]
        settle.append(_settling(t[start:], q[start:], dq[start:], seg["t_i"], target))
        final.append(_final(q, dq, target))
        peak.append(float(np.nanmax(np.abs(_col(res, f"tau.{name}")))))
        assert rep["tau_s"] == TAU_S
        assert rep["settling_time"] == pytest.approx(settle[-1], abs=1e-12)
        assert rep["settled_within_tau_s"] is True
        assert rep["final_error"] == pytest.approx(final[-1], abs=1e-15)
        assert rep["peak_torque"] == peak[-1]
        assert [g["target"] for g in rep["segments"]] == [target]
    assert settle[0] != settle[1] and peak[0] != peak[1]  # the joints differ: the worst is one of them
    assert s["tau_s"] == TAU_S
    assert s["settling_time"] == pytest.approx(max(settle), abs=1e-12)  # type: ignore[type-var]
    assert s["settled_within_tau_s"] is True
    assert s["final_error"] == pytest.approx({k: max(f[k] for f in final) for k in ("angle", "speed")})
    assert s["peak_torque"] == max(peak)
    assert s["segments"] == s["joints"][0]["segments"]
    assert s["torque_clamp"] == pytest.approx([STALL_12V, STALL_12V], rel=1e-3)
    assert "name" not in s
    assert missed_target(s, ANGLE_TOL, SPEED_TOL) is None


def test_the_worst_of_several_joints_is_null_when_any_joint_has_no_figure() -> None:
    def joint(ts: float | None, ok: bool | None, fe: dict[str, float] | None, peak: float) -> dict[str, Any]:
        return {"tau_s": 1.0, "settling_time": ts, "settled_within_tau_s": ok, "final_error": fe,
                "peak_torque": peak, "segments": [{"index": 0}]}  # fmt: skip

    a = joint(0.9, True, {"angle": 0.002, "speed": 0.03}, 0.5)
    b = joint(0.7, False, {"angle": 0.004, "speed": 0.01}, 0.8)
    w = worst_joint([a, b])
    assert w == {
        "tau_s": 1.0,
        "settling_time": 0.9,
        "settled_within_tau_s": False,
        "final_error": {"angle": 0.004, "speed": 0.03},
        "peak_torque": 0.8,
        "segments": [{"index": 0}],
    }
    w = worst_joint([a, joint(None, None, None, 0.1)])
    assert (w["settling_time"], w["settled_within_tau_s"], w["final_error"]) == (None, None, None)
    assert w["peak_torque"] == 0.5
    assert worst_joint([joint(None, True, None, 0.1), a])["settled_within_tau_s"] is True


# ---------------------------------------------------------------- runs that never moved


def test_a_refused_plan_reports_no_move_and_no_arming() -> None:
    exp = _experiment(_cfg(tau_s=0.06))  # 0.3 rad in 0.06 s: beyond the servo (min_tau_s 0.13 s)
    res = exp.execute()
    assert res.reason is ExitReason.INFEASIBLE
    s = run_summary(exp.run.record(), res.reason, res.detail)
    assert (s["tau_s"], s["settling_time"], s["settled_within_tau_s"]) == (None, None, None)
    assert s["t_arm"] is None and s["segments"] == [] and s["exit_code"] == 2
    assert s["cycles"] == res.rows.shape[0] >= 1 and s["missed_reads"] == 0
    assert s["feasibility"][0]["feasible"] is False
    assert s["safe_stop"] == {"confirmed": True, "failures": []}


def test_a_run_never_started_reports_nulls() -> None:
    exp = _experiment(_cfg())
    s = run_summary(exp.run.record(), ExitReason.SETUP_ERROR, "no servo")
    assert s["safe_stop"] is None and s["t_arm"] is None and s["torque_clamp"] is None
    assert (s["cycles"], s["missed_reads"], s["final_error"], s["peak_torque"]) == (0, 0, None, 0.0)
    assert s["segments"] == [] and s["events"] == [] and s["exit_code"] == 2


# ---------------------------------------------------------------- missed_target on written summaries


def _seg(index: int, phase: str, ok: bool, ts: float | None, target: float = 3.14159, tau_s: float = 3.0):
    return {"index": index, "phase": phase, "settled_within_tau_s": ok, "settling_time": ts,
            "target": target, "tau_s": tau_s}  # fmt: skip


GOOD_FE = {"angle": 0.005, "speed": 0.01}


def test_only_an_unsettled_move_is_a_miss_and_each_is_named() -> None:
    summary = {
        "segments": [
            _seg(0, "REACH", False, None),  # reaching the start is not the experiment
            _seg(1, "MOVE", True, 2.9),
            _seg(2, "MOVE", False, 3.25, target=0.5, tau_s=2.5),
            _seg(3, "MOVE", False, None),
            _seg(4, "HOLD", False, None),
        ],
        "final_error": GOOD_FE,
    }
    assert missed_target(summary, 0.01, 0.05) == (
        "move 2 to 0.5000 rad settled at 3.250 s, tau_s 2.5 s; move 3 to 3.1416 rad never settled, tau_s 3 s"
    )


def test_the_end_state_must_be_within_both_tolerances() -> None:
    ok = [_seg(0, "MOVE", True, 1.0)]
    assert missed_target({"segments": ok, "final_error": GOOD_FE}, 0.01, 0.05) is None
    assert missed_target({"segments": ok, "final_error": {"angle": 0.01, "speed": 0.0}}, 0.01, 0.05) == (
        "ended off target (0.0100 rad, 0.0000 rad/s; tolerance 0.01 rad, 0.05 rad/s)"
    )
    assert missed_target({"segments": ok, "final_error": {"angle": 0.0, "speed": 0.05}}, 0.01, 0.05) == (
        "ended off target (0.0000 rad, 0.0500 rad/s; tolerance 0.01 rad, 0.05 rad/s)"
    )
    assert missed_target({"segments": ok, "final_error": None}, 0.01, 0.05) == (
        "ended off target (no valid final state; tolerance 0.01 rad, 0.05 rad/s)"
    )
    assert missed_target({"final_error": GOOD_FE}, 0.01, 0.05) is None  # no segments logged


def test_with_several_joints_each_miss_names_its_joint() -> None:
    summary = {
        "segments": [_seg(0, "MOVE", False, None)],  # the top level is not read when there are joints
        "final_error": None,
        "joints": [
            {"name": "shoulder", "segments": [_seg(0, "MOVE", True, 1.0)], "final_error": GOOD_FE},
            {"name": "elbow", "segments": [_seg(0, "MOVE", False, 1.5, 0.25, 1.0)], "final_error": None},
        ],
    }
    assert missed_target(summary, 0.01, 0.05) == (
        "joint elbow: move 0 to 0.2500 rad settled at 1.500 s, tau_s 1 s; "
        "joint elbow: ended off target (no valid final state; tolerance 0.01 rad, 0.05 rad/s)"
    )
