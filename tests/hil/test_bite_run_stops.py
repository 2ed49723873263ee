"""How a run (hil.runtime.run) ends when it does not end well, each against what is written here (issue 28,
round 6): a servo that never gives a first valid read, a safe stop the servo does not confirm, a completed
plan that missed its target, a sink that fails and a summary that cannot be written, and which events reach
the log line. Short virtual-time runs of the shipped pendulum through the emulator, whose faults
(sim_backend.faults) are switched on at the step named.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hil.clock import VirtualClock
from hil.config.app import load_config, with_overrides
from hil.runtime.outcome import ExitReason
from hil.runtime.run import Run
from hil.telemetry.schema import Phase
from hil.wiring.experiment import Experiment, RunOptions, build_experiment

ROOT = Path(__file__).resolve().parents[2]
TORQUE_ENABLE = 64  # e-manual MX-28(2.0) control table
NEVER_ARMED = "stop not read back (torque was never switched on by this run)"


def _exp(duration: float = 0.05) -> tuple[Experiment, list[str]]:
    cfg = load_config(ROOT / "configs" / "pendulum.toml")
    cfg = with_overrides(cfg, experiment={"realtime": False})
    exp = build_experiment(cfg, RunOptions(virtual_time=True, duration=duration), clock=VirtualClock())
    logged: list[str] = []
    exp.run.log_line = logged.append
    return exp, logged


def test_a_servo_that_never_reads_ends_comm_lost_unarmed_with_each_try_recorded() -> None:
    exp, logged = _exp()
    run = exp.run
    setup = run._setup

    def setup_then_mute(attempts: int = 3) -> None:
        setup(attempts)
        exp.emulator.faults.mute(1)  # configured, then silent: no first read ever comes back

    run._setup = setup_then_mute  # type: ignore[method-assign]
    res = run.execute()
    assert res.reason is ExitReason.COMM_LOST and res.exit_code == 1
    assert not res.torque_sent and res.stop_confirmed  # nothing was armed: not an unconfirmed stop
    # the supervisor's tolerance is 5 consecutive failed reads: the fifth ends it, the four before are rows
    c = res.columns
    assert res.rows.shape[0] == 4 and np.all(res.rows[:, c.index("state")] == float(Phase.FIRST_READ))
    t_read = res.rows[:, c.index("t_read")]
    assert np.all((t_read > 0.0) & (t_read < 1.0))  # each try's read time, measured (not a clock time)
    assert run.ended_by is not None and run.end_reason is ExitReason.COMM_LOST
    assert np.all(res.rows[:, c.index("t_compute")] == 0.0) and np.all(res.rows[:, c.index("t_write")] == 0.0)
    assert np.all(np.diff(res.rows[:, c.index("t")]) > 0.4)  # each a 0.5 s reply timeout apart, in order
    assert np.all(np.isnan(res.rows[:, c.index("theta")]))  # no state: nothing in the joint's columns
    texts = [(text, level) for _t, text, level in run.events]
    assert (NEVER_ARMED, "info") in texts and not any("armed: torque on" in t for t, _l in texts)
    assert (
        texts[-1][0].startswith("safe stop: comm_lost: 5 consecutive reads failed")
        and texts[-1][1] == "error"
    )
    assert logged == [texts[-1][0]]  # info events stay off the log line
    assert res.summary["exit_code"] == 1 and res.summary["exit_reason"] == "comm_lost"


def test_a_stop_the_servo_does_not_confirm_is_critical_and_exits_4() -> None:
    exp, logged = _exp()
    run = exp.run
    enable = run.supervisor.enable

    def enable_then_lose_torque_off(group: Any) -> None:
        enable(group)  # armed; from here every Torque Enable write is lost
        exp.emulator.faults.drop_instructions(10**6, instruction="WRITE", address=TORQUE_ENABLE)

    run.supervisor.enable = enable_then_lose_torque_off  # type: ignore[method-assign]
    res = run.execute()
    assert res.reason is ExitReason.DURATION and res.torque_sent and not res.stop_confirmed
    assert res.exit_code == 4 and res.summary["exit_code"] == 4 and res.summary["exit_reason"] == "duration"
    texts = [(text, level) for _t, text, level in run.events]
    critical = [t for t, level in texts if level == "critical"]
    assert len(critical) == 1
    assert critical[0].startswith("safe stop NOT confirmed: servo ID 1: torque_enable read back 1, not 0")
    assert "; servo ID 1: torque off NOT confirmed" in critical[0]
    assert texts[-1] == ("stop (unconfirmed): duration: --duration 0.05 s reached", "info")
    assert NEVER_ARMED not in [t for t, _l in texts]
    assert logged == [critical[0]]
    assert exp.emulator.servo(1).true_state().torque_enable  # it really is still on: the report is true


def _unstarted() -> Run:
    return _exp()[0].run


def test_a_completed_plan_without_a_valid_final_state_is_a_missed_target() -> None:
    run = _unstarted()
    reason, detail, summary = run._stop(ExitReason.COMPLETED, "move and hold completed")
    miss = "ended off target (no valid final state; tolerance 0.01 rad, 0.05 rad/s)"  # the shipped tolerances
    assert (reason, detail) == (ExitReason.MISSED_TARGET, miss)
    assert run.events[-1][1:] == (f"safe stop: missed_target: {miss}", "error")
    assert summary["exit_reason"] == "missed_target" and summary["exit_code"] == 3
    assert summary["detail"] == miss
    assert summary["events"][-1]["text"] == f"safe stop: missed_target: {miss}"  # the summary has its events
    # only a completed plan is judged: a --duration stop is what the user asked for
    run = _unstarted()
    reason, detail, summary = run._stop(ExitReason.DURATION, "--duration 0.05 s reached")
    assert (reason, detail) == (ExitReason.DURATION, "--duration 0.05 s reached")
    assert run.events[-1][1:] == ("safe stop: duration: --duration 0.05 s reached", "info")
    assert summary["exit_code"] == 0


class _FailingSink:
    """A recording whose writer failed: every call raises, `failure` says why (as telemetry's sinks do)."""

    failure = "disk full: /data/run.parquet"

    def __init__(self) -> None:
        self.closed = 0

    def event(self, t: float, text: str, level: str) -> None:
        raise OSError("no space left on device")

    def close(self) -> None:
        self.closed += 1
        raise OSError("no space left on device")


class _Sink:
    def __init__(self) -> None:
        self.events: list[tuple[float, str, str]] = []
        self.closed = 0
        self.failure = None

    def event(self, t: float, text: str, level: str) -> None:
        self.events.append((t, text, level))

    def close(self) -> None:
        self.closed += 1


def test_a_failed_recording_and_an_unwritable_summary_lose_nothing_else() -> None:
    run = _unstarted()
    logged: list[str] = []
    run.log_line = logged.append
    run.sink = sink = _FailingSink()

    def write_summary(_summary: dict[str, Any]) -> None:
        raise PermissionError("read-only file system")

    run.write_summary = write_summary
    reason, detail, summary = run._stop(ExitReason.DURATION, "--duration 0.05 s reached")
    assert sink.closed == 1  # closed once, its error kept from ending the stop
    assert (reason, detail) == (ExitReason.RECORDING_ERROR, "disk full: /data/run.parquet")
    assert summary["exit_reason"] == "recording_error" and summary["detail"] == "disk full: /data/run.parquet"
    assert summary["exit_code"] == 1  # a confirmed stop: the fault's code, not the unconfirmed 4
    assert [e[1:] for e in run.events[-2:]] == [
        ("safe stop: duration: --duration 0.05 s reached", "info"),
        ("recording_error: disk full: /data/run.parquet", "error"),
    ]  # the sink's failing event() lost none of them
    assert logged == [
        "recording_error: disk full: /data/run.parquet",
        "could not write the summary: read-only file system",
    ]
    # a fault stays the fault: its recording's failure does not replace why it stopped
    run = _unstarted()
    run.sink = _FailingSink()
    reason, _detail, summary = run._stop(ExitReason.COMM_LOST, "lost")
    assert reason is ExitReason.COMM_LOST and summary["exit_reason"] == "comm_lost"


def test_the_sink_is_told_every_event_and_the_log_line_the_serious_ones() -> None:
    run = _unstarted()
    logged: list[str] = []
    run.log_line = logged.append
    run.sink = sink = _Sink()
    written: list[dict[str, Any]] = []
    run.write_summary = written.append
    run.clock.advance(0.25)  # type: ignore[attr-defined]
    for text, level in [("a", "info"), ("b", "warn"), ("c", "error"), ("d", "critical"), ("e", "debug")]:
        run._event(text, level)
    assert run.events[0][0] == 0.25  # each event at the run's clock
    run._event("f")
    assert [e[1:] for e in sink.events] == [
        ("a", "info"), ("b", "warn"), ("c", "error"), ("d", "critical"), ("e", "debug"), ("f", "info")
    ]  # fmt: skip
    assert sink.events == run.events and logged == ["b", "c", "d"]
    _reason, _detail, summary = run._stop(ExitReason.DURATION, "x")
    assert sink.closed == 1 and written == [summary]  # the summary written is the one returned


def test_the_record_of_a_short_run_is_what_the_run_did() -> None:
    exp, _logged = _exp()
    run = exp.run
    res = run.execute()
    assert res.detail == "--duration 0.05 s reached" and run.ended_by is None and run.end_reason is res.reason
    assert run.supervisor.signals.stopping is True  # from the stop on, every signal is deferred
    rec = run.record()
    assert rec.period == 1e-3 and rec.cycles == res.rows.shape[0] == run.cycles.n > 40
    assert rec.missed_reads == 0 and rec.torque_sent and not rec.link_lost  # a duration stop: link kept
    assert rec.stop is run.outcome.stop and rec.stop is not None and rec.stop.confirmed
    assert rec.events == tuple(run.events) and rec.notes == tuple(run.notes)
    assert rec.feasibility == tuple(run.feasibility) and len(rec.feasibility) > 0
    assert rec.loop.cycles == run.timing.n
    assert 0.05 <= run.timing.t_end <= 0.06  # the loop's end on the run's clock
    c = res.columns
    first = res.rows[0]
    assert 0.0 < first[c.index("t_read")] < 1.0  # the first valid read's cost, measured (not a clock time)
    assert first[c.index("t_compute")] == 0.0 and first[c.index("t_write")] == 0.0


def test_a_run_never_started_or_ended_comm_lost_counts_the_link_as_lost() -> None:
    run = _unstarted()
    assert run.record().link_lost and run.record().stop is None  # not yet stopped: nothing known
    run._stop(ExitReason.COMM_LOST, "lost")
    assert run.end_reason is ExitReason.COMM_LOST and run.record().link_lost
    run = _unstarted()
    run._stop(ExitReason.DURATION, "x")
    assert run.end_reason is ExitReason.DURATION and not run.record().link_lost


def test_the_stop_notes_are_asked_after_the_stop_and_kept_as_warnings() -> None:
    run = _unstarted()
    run.stop_notes = [lambda: "the hold drifted 0.02 rad", lambda: None, lambda: ""]
    _reason, _detail, summary = run._stop(ExitReason.DURATION, "--duration 0.05 s reached")
    assert run.notes == ["the hold drifted 0.02 rad"]
    assert ("the hold drifted 0.02 rad", "warn") in [e[1:] for e in run.events]
    assert "the hold drifted 0.02 rad" in summary["notes"]
