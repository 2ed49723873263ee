"""Every way a run can end goes through safe stop: the emulated servo is left at Goal PWM 0 with torque
off, the recording holds every cycle up to the stop, and the summary names the reason."""

from __future__ import annotations

import json
import math
import os
import signal
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hil import laws
from hil.config.app import AppConfig, with_overrides
from hil.runtime.outcome import ExitReason
from hil.runtime.run import RunResult
from hil.telemetry import COLUMN_INDEX, Phase, load_recording
from hil.wiring.experiment import Experiment, TBGCache

from .conftest import CycleHook, virtual_experiment

MID = 1500  # cycle at which faults strike: 1.5 s into the 3 s move


def assert_safe_stop(exp: Experiment, res: RunResult, record: Path, reason: ExitReason) -> None:
    servo = exp.emulator.servo(1)
    assert servo.register("Torque Enable") == 0
    assert servo.register("Goal PWM") == 0
    exp.clock.advance(0.01)  # type: ignore[attr-defined]  # let the emulated bridge act on it
    true = servo.true_state()
    assert true.bridge_open and not true.torque_enable
    cols = load_recording(record)
    assert cols["t"].size == res.rows.shape[0] == res.summary["cycles"]
    np.testing.assert_array_equal(cols["t"], res.rows[:, COLUMN_INDEX["t"]])
    summary = json.loads(record.with_suffix(".json").read_text())
    assert summary["exit_reason"] == reason.value
    assert res.reason is reason
    assert (res.exit_code != 0) == reason.is_fault


def run_with(
    cfg: AppConfig, tmp_path: Path, action: Callable[[Experiment], Any] | None = None, **options: Any
) -> tuple[Experiment, RunResult, Path]:
    record = tmp_path / "run.parquet"
    hook = CycleHook(MID, action) if action is not None else None
    exp = virtual_experiment(cfg, record=record, hook=hook, **options)
    return exp, exp.execute(), record


def test_normal_end(base_cfg: AppConfig, tmp_path: Path) -> None:
    exp, res, record = run_with(base_cfg, tmp_path)
    assert_safe_stop(exp, res, record, ExitReason.COMPLETED)
    assert res.exit_code == 0


def test_duration_ends_normally_and_early(base_cfg: AppConfig, tmp_path: Path) -> None:
    exp, res, record = run_with(base_cfg, tmp_path, duration=0.5)
    assert_safe_stop(exp, res, record, ExitReason.DURATION)
    assert res.rows[-1, COLUMN_INDEX["t"]] < 0.6


@pytest.mark.parametrize(
    ("sig", "reason", "code"),
    [(signal.SIGINT, ExitReason.INTERRUPTED, 130), (signal.SIGTERM, ExitReason.TERMINATED, 143)],
)
def test_signals(base_cfg: AppConfig, tmp_path: Path, sig: int, reason: ExitReason, code: int) -> None:
    exp, res, record = run_with(base_cfg, tmp_path, lambda e: os.kill(os.getpid(), sig))
    assert_safe_stop(exp, res, record, reason)
    assert res.exit_code == code
    assert res.rows.shape[0] in (MID, MID + 1)  # stopped within one cycle of the signal


@pytest.mark.parametrize("fault", ["close_port", "mute"])
def test_a_signal_during_the_read_that_loses_the_link_is_the_reason(
    base_cfg: AppConfig, tmp_path: Path, fault: str
) -> None:
    """Ctrl-C in a shell that runs `tbg-hil emulate` and `tbg-hil run --port` together reaches both: the
    emulator goes, and the run's read in flight fails (the pty closed, or no reply). The signal arrived
    first and the exit code is the signal's, so the reason is the signal's too, not comm_lost."""
    reads = {"n": 0}
    # closed port: the read in flight fails at once; muted: the signal comes during the read that makes
    # max_missed_reads in a row (the first four only counted)
    at = 1 if fault == "close_port" else base_cfg.limits.max_missed_reads

    def arm(e: Experiment) -> None:
        receive = e.emulator.receive
        if fault == "mute":
            e.emulator.faults.mute(1)

        def signalled(data: bytes, baud: int, t: float | None = None) -> None:
            if len(data) > 7 and data[7] in (0x02, 0x82, 0x8A):  # READ, SYNC READ, FAST SYNC READ
                reads["n"] += 1
                if reads["n"] == at:
                    os.kill(os.getpid(), signal.SIGTERM)
                    if fault == "close_port":
                        e.emulator.faults.close_port()
            receive(data, baud, t)

        e.emulator.receive = signalled  # type: ignore[method-assign]

    _exp, res, record = run_with(base_cfg, tmp_path, arm)
    assert res.reason is ExitReason.TERMINATED and res.detail == "received SIGTERM"
    # the link is gone, so the servo's torque off cannot be read back: exit 4 (README), not 143
    assert not res.stop_confirmed and res.exit_code == 4
    summary = json.loads(record.with_suffix(".json").read_text())
    assert summary["exit_reason"] == "terminated"


class Exploding:
    """The real law, failing once t passes t_fail (a bug in the control code)."""

    def __init__(self, law: Any, t_fail: float) -> None:
        self.law, self.t_fail = law, t_fail

    def step(self, t: float, e: np.ndarray) -> Any:
        if t > self.t_fail:
            raise ZeroDivisionError("float division by zero")
        return self.law.step(t, e)

    def reference(self, t: float) -> Any:
        return self.law.reference(t)


def test_exception_in_control_code(base_cfg: AppConfig, tmp_path: Path) -> None:
    def build(params: laws.LinearParams, ctx: laws.LawContext) -> Exploding:
        assert ctx.tbg is not None
        return Exploding(laws.LAWS["linear"].build(params, ctx), ctx.tbg.t_i + 1.0)

    laws.register(laws.LawEntry("exploding", laws.LinearParams, build, reference=True))  # it has one
    try:
        record = tmp_path / "run.parquet"
        exp = virtual_experiment(with_overrides(base_cfg, controller={"law": "exploding"}), record=record)
        res = exp.execute()
    finally:
        laws.unregister("exploding")
    assert_safe_stop(exp, res, record, ExitReason.CONTROL_ERROR)
    assert "ZeroDivisionError" in res.detail


def test_lost_comms(base_cfg: AppConfig, tmp_path: Path) -> None:
    exp, res, record = run_with(base_cfg, tmp_path, lambda e: e.emulator.faults.mute(1))
    assert_safe_stop(exp, res, record, ExitReason.COMM_LOST)
    assert res.summary["missed_reads"] >= base_cfg.limits.max_missed_reads


def test_comms_lost_mid_move_is_not_settled(base_cfg: AppConfig, tmp_path: Path) -> None:
    """Issue 17: the servo muted 1.5 s into the move; the rows after it are missed reads (NaN), so the
    summary has no evidence of the end state and must not say settled (v1 said settling_time 1.499)."""
    exp, res, record = run_with(base_cfg, tmp_path, lambda e: e.emulator.faults.mute(1))
    assert_safe_stop(exp, res, record, ExitReason.COMM_LOST)
    assert np.isnan(res.rows[-1, COLUMN_INDEX["theta"]])  # the run ended on missed reads
    assert res.summary["settling_time"] is None
    assert res.summary["settled_within_tau_s"] is False
    summary = json.loads(record.with_suffix(".json").read_text())
    assert summary["settling_time"] is None and summary["settled_within_tau_s"] is False
    assert summary["final_error"]["angle"] > base_cfg.experiment.settle_angle_tol  # stopped mid-move


def test_a_few_lost_replies_are_survived(base_cfg: AppConfig, tmp_path: Path) -> None:
    exp, res, record = run_with(base_cfg, tmp_path, lambda e: e.emulator.faults.drop_next(2))
    assert_safe_stop(exp, res, record, ExitReason.COMPLETED)
    assert res.summary["missed_reads"] == 2


def test_a_lost_reply_during_the_hold_does_not_count_as_unsettled(
    base_cfg: AppConfig, tmp_path: Path
) -> None:
    """A missed read is no evidence of motion: the settling time stays the move's own."""
    clean = virtual_experiment(base_cfg).execute().summary["settling_time"]
    record = tmp_path / "run.parquet"
    hook = CycleHook(3600, lambda e: e.emulator.faults.drop_next(1))  # 0.6 s into the hold
    res = virtual_experiment(base_cfg, record=record, hook=hook).execute()
    assert res.summary["missed_reads"] == 1
    assert res.summary["settling_time"] == clean <= res.summary["tau_s"]


def test_hardware_error(base_cfg: AppConfig, tmp_path: Path) -> None:
    exp, res, record = run_with(base_cfg, tmp_path, lambda e: e.emulator.faults.raise_hardware_error(1, 0x20))
    assert_safe_stop(exp, res, record, ExitReason.HARDWARE_ERROR)
    assert "overload" in res.detail


def test_watchdog_trip(base_cfg: AppConfig, tmp_path: Path) -> None:
    # the host goes silent for 0.5 s (a stalled process): the servo's Bus Watchdog (0.3 s) trips
    exp, res, record = run_with(base_cfg, tmp_path, lambda e: e.clock.advance(0.5))
    # safe stop clears the trip first, so Goal PWM 0 is accepted and no PWM stays latched
    assert_safe_stop(exp, res, record, ExitReason.WATCHDOG)


@pytest.mark.parametrize(
    ("limits", "name"),
    [
        ({"angle_window": (-1.6, 2.0)}, "angle"),
        ({"speed_max": 0.5}, "speed"),
        ({"torque_max": 0.05, "torque_clamp_trip_s": 0.05}, "torque clamp duration"),
        ({"max_run_s": 0.5}, "max run time"),
    ],
)
def test_limit_violation(base_cfg: AppConfig, tmp_path: Path, limits: dict[str, Any], name: str) -> None:
    cfg = with_overrides(base_cfg, limits=limits)
    exp, res, record = run_with(cfg, tmp_path)
    assert_safe_stop(exp, res, record, ExitReason.LIMIT)
    assert res.detail.startswith(f"{name} limit")


def test_infeasible_plan_is_refused_before_torque_goes_on(base_cfg: AppConfig, tmp_path: Path) -> None:
    cfg = with_overrides(base_cfg, experiment={"tau_s": 0.2})
    exp, res, record = run_with(cfg, tmp_path)
    assert_safe_stop(exp, res, record, ExitReason.INFEASIBLE)
    assert res.exit_code == 2
    assert "smallest feasible tau_s" in res.detail
    phases = res.rows[:, COLUMN_INDEX["state"]].astype(int)
    assert set(phases.tolist()) == {Phase.FIRST_READ}  # nothing commanded
    feas = res.summary["feasibility"][0]
    assert feas["voltage"] == pytest.approx(12.0, abs=0.05)  # the emulated supply, as Present Input Voltage
    # The reported smallest feasible tau_s is where the demand, computed apart from
    # hil.controllers.feasibility, reaches the
    # margin: at min_tau_s the duty fits, one 0.01 s grid point sooner it does not.
    min_tau = feas["min_tau_s"]
    assert _independent_peak_duty(base_cfg, min_tau, feas["voltage"]) <= base_cfg.limits.feasibility_margin
    assert (
        _independent_peak_duty(base_cfg, round(min_tau - 0.01, 2), feas["voltage"])
        > base_cfg.limits.feasibility_margin
    )


def _independent_peak_duty(cfg: AppConfig, tau_s: float, voltage: float) -> float:
    """Peak |duty| of the move from hanging (e_i = [-pi, 0]) in tau_s, written out apart from
    hil.controllers.feasibility:
    the TBG reference (tests/hil/test_tbg.py checks it against the KKT solve), the computed torque
    J v + b dq + m g l sin q (paper (27)), the "reference" friction feed-forward c sign(dq) + b_v dq
    (at rest, before the move, c in the direction of v), and the motor equation
    d = (tau + k_t k_e / R dq) / (k_t / R V) with the config's [motor] constants."""
    tbg = TBGCache(cfg)(tau_s)
    t = np.linspace(tbg.t_i, tbg.t_f, 801)
    e, v = tbg.reference(t, np.array([-math.pi, 0.0]))
    e, v = np.asarray(e).reshape(t.size, 2), np.asarray(v).reshape(t.size)
    q, dq = math.pi + e[:, 0], e[:, 1]
    m, mot = cfg.model, cfg.motor
    inertia, drag = m.mass * m.length**2 + m.rotor_inertia, m.damping * m.length**2
    tau = inertia * v + drag * dq + m.mass * m.gravity * m.length * np.sin(q)
    push = (
        np.where(dq != 0.0, np.sign(dq), np.sign(v)) * mot["friction_coulomb"] + mot["friction_viscous"] * dq
    )
    tau = tau + push
    duty = (tau + mot["k_t"] * mot["k_e"] / mot["R"] * dq) / (mot["k_t"] / mot["R"] * voltage)
    return float(np.max(np.abs(duty)))


def test_force_runs_an_infeasible_plan_with_a_warning(base_cfg: AppConfig, tmp_path: Path) -> None:
    cfg = with_overrides(base_cfg, experiment={"tau_s": 0.6, "hold_s": 0.2})
    exp, res, _record = run_with(cfg, tmp_path, force=True)
    assert res.reason is not ExitReason.INFEASIBLE
    assert any("--force" in e["text"] and e["level"] == "warn" for e in res.summary["events"])
    assert exp.emulator.servo(1).register("Torque Enable") == 0
