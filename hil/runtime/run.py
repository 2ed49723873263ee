"""A run: connect -> configure -> first valid read -> plan -> arm -> loop -> safe stop -> summary.

The arm sequence is ROBOTIS dynamixel_hardware_interface's `start()`: read until the state is valid, let
the controller plan from it (torque still off), then the hold command (Goal PWM 0) and torque on. Every
exit, normal or not, goes through the supervisor's safe stop; `execute()` never raises for a fault: it
returns the RunResult. Exit codes: completed 0, Ctrl-C 130, SIGTERM/SIGHUP/SIGQUIT 143, a refused plan or
set-up 2, any other fault 1.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from drivers.errors import WatchdogTripped
from drivers.state import JointGroup, JointStates
from hil.clock import Clock
from hil.config.app import LimitsConfig
from hil.controllers.base import Controller
from hil.runtime.connect import open_group
from hil.runtime.loop import run_loop
from hil.runtime.outcome import PROCESS, STOP_UNCONFIRMED_EXIT, ExitReason, StopRun
from hil.runtime.pacing import LoopStats, Pacer, TimingLog, realtime_hardening
from hil.runtime.record import CycleLog, RowLayout
from hil.runtime.summary import RunRecord, joint_reports, missed_target, run_summary, target_view
from hil.runtime.supervisor import Outcome, Supervisor
from hil.telemetry.schema import Phase

SUPPLY_SAG = 0.15  # a fall of the measured supply past this fraction of its start value is warned
# A stall: no cycle began for this long on the clock (and at least STALL_PERIODS periods). One that ended
# within STALL_END_S of the loop's end explains a fault (a watchdog trip) found right after it.
STALL_S, STALL_PERIODS, STALL_END_S = 0.02, 10, 0.25

TorqueLimit = Callable[[JointStates], np.ndarray]  # the measured state -> torque clamp per joint [N m]


@dataclass(frozen=True, slots=True)
class RunSpec:
    """What the run needs besides its collaborators."""

    limits: LimitsConfig
    rate_hz: float = 1000.0
    duration: float | None = None  # stop (normally) this long after arming
    settle_angle_tol: float = 0.01
    settle_speed_tol: float = 0.05
    realtime: bool = True
    cpu: int = -1
    force: bool = False  # run an infeasible plan anyway (with a warning)
    arm_warnings: tuple[str, ...] = ()  # printed as warnings the moment torque goes on
    joint_limits: tuple[LimitsConfig, ...] = ()  # per joint (angle window, speed); () = `limits` for all


@dataclass(frozen=True, slots=True)
class RunResult:
    """What a run did: why it stopped, its recorded cycles (layout `columns`), the summary."""

    reason: ExitReason
    detail: str
    rows: np.ndarray
    stats: LoopStats
    summary: dict[str, Any] = field(default_factory=dict)
    columns: tuple[str, ...] = ()
    stop_confirmed: bool = True
    torque_sent: bool = False  # Torque Enable 1 was sent to the servo by this run

    @property
    def exit_code(self) -> int:
        """The reason's code; 4 whatever the reason when the safe stop was not confirmed by the servo."""
        return self.reason.exit_code if self.stop_confirmed else STOP_UNCONFIRMED_EXIT


class Run:
    """One run (module docstring). `connect()` opens the joint group; `torque_limit` gives the clamp."""

    def __init__(
        self,
        spec: RunSpec,
        connect: Callable[[], JointGroup],
        controller: Controller,
        clock: Clock,
        sink: Any,
        torque_limit: TorqueLimit,
        write_summary: Callable[[dict[str, Any]], Any] | None = None,
        log: Callable[[str], None] | None = None,
    ) -> None:
        self.spec = spec
        self.connect = connect
        self.controller = controller
        self.clock = clock
        self.sink = sink
        self.torque_limit = torque_limit
        self.write_summary = write_summary
        self.log_line = log or (lambda _msg: None)
        self.period = 1.0 / spec.rate_hz
        self.layout = RowLayout(controller.joint_names)
        m = self.layout.m
        self.supervisor = Supervisor(
            spec.limits, self.period, m, force=spec.force, duration=spec.duration, event=self._event,
            joint_limits=spec.joint_limits,
        )  # fmt: skip
        horizon = (
            spec.limits.max_run_s if spec.duration is None else min(spec.duration, spec.limits.max_run_s)
        )
        max_rows = math.ceil((horizon + 5.0) * spec.rate_hz) + 16
        self.cycles = CycleLog(self.layout, sink, max_rows)
        self.timing = TimingLog(max_rows)
        self.pacer = Pacer(clock, spec.rate_hz)
        self.group: JointGroup | None = None
        self.events: list[tuple[float, str, str]] = []
        self.notes: list[str] = []
        self.stop_notes: list[Callable[[], str | None]] = []  # asked after the stop: a warning, or None
        self.feasibility: list[dict[str, Any]] = []
        self.outcome: Outcome | None = None
        self.end_reason: ExitReason | None = None  # the reason the run stopped with (None: not yet)
        self.ended_by: BaseException | None = None  # the exception that ended it, if one did

    def _event(self, text: str, level: str = "info") -> None:
        t = self.clock.now()
        self.events.append((t, text, level))
        with contextlib.suppress(Exception):
            self.sink.event(t, text, level)
        if level in ("warn", "error", "critical"):
            self.log_line(text)

    # -- the sequence ---------------------------------------------------------------------------------
    def execute(self) -> RunResult:
        sup = self.supervisor
        reason, detail = ExitReason.COMPLETED, "move and hold completed"
        with sup.signals.installed():
            try:
                self._setup()
                reason, detail = self._arm_and_loop()
            except (StopRun, KeyboardInterrupt, Exception) as exc:  # every exit goes through the safe stop
                sup.signals.stopping = True  # first: a second Ctrl-C here must not skip the next line
                reason, detail = sup.classify(exc)
                self.ended_by = exc
            finally:
                sup.signals.stopping = True  # nor the stop (from here every signal is deferred)
                reason, detail, summary = self._stop(reason, detail)
        result = RunResult(
            reason, detail, self.cycles.rows(), self._stats(), summary, self.layout.columns,
            self._confirmed(), self.supervisor.torque_sent,
        )  # fmt: skip
        PROCESS.note_run(result.exit_code)
        return result

    def _confirmed(self) -> bool:
        """The stop confirmed, or not this run's concern (torque never sent: nothing was armed)."""
        stop = self.outcome.stop if self.outcome is not None else None
        return stop is None or stop.confirmed or not self.supervisor.stop_matters

    def _setup(self, attempts: int = 3) -> None:
        """connect + configure; a transient communication failure is retried (torque is still off)."""
        open_group(self.connect, self.supervisor.signals.check, self._keep, self._event, attempts)

    def _keep(self, group: JointGroup | None) -> None:
        self.group = group

    def _first_valid_read(self) -> JointStates:
        assert self.group is not None
        for _ in range(self.spec.limits.max_missed_reads + 1):
            p = time.perf_counter()
            states = self.supervisor.admit(self.group)
            t_read = time.perf_counter() - p
            t = self.clock.now()
            if states is not None:
                return states
            self.cycles.append(t, Phase.FIRST_READ, {}, (t_read, 0.0, 0.0))
            self.pacer.wait()
        raise StopRun(ExitReason.COMM_LOST, "no valid state read from the servo")

    def _arm_and_loop(self) -> tuple[ExitReason, str]:
        sup, group = self.supervisor, self.group
        assert group is not None
        self.pacer.start()
        p = time.perf_counter()
        states = self._first_valid_read()
        plan = self.controller.on_activate(states)
        q, dq = self.controller.joint_coordinates(states)
        first = {"theta": q, "dtheta": dq, "voltage": states.voltage}
        if states.current is not None:
            first["current"] = states.current
        self.cycles.append(self.clock.now(), Phase.FIRST_READ, first, (time.perf_counter() - p, 0.0, 0.0))
        tau_max = self.torque_limit(states)
        sup.set_clamp(tau_max)
        clamp = ", ".join(f"{x:.3f}" for x in tau_max)
        self._event(f"torque clamp {clamp} N m at {', '.join(f'{v:.1f}' for v in states.voltage)} V")
        self.feasibility = list(plan.checks)
        sup.approve(plan)
        sup.signals.check()
        # Hardened before torque goes on: its full garbage collection and CPU migration took 25-65 ms here
        # (more on a loaded host), which after arming is silence on the bus that the watchdog counts.
        with realtime_hardening(self.spec.realtime, self.spec.cpu) as notes:
            for note in notes:
                self._event(note, "info")
                self.notes.append(note)
            self.pacer.wait()
            sup.enable(group)
            self.pacer.start()  # the deadline grid starts after arming (enable's verified writes take ms)
            self._event("armed: torque on at Goal PWM 0")
            for warning in self.spec.arm_warnings:
                self._event(warning, "warn")
            try:
                return run_loop(group, self.controller, sup, self.pacer, self.clock, self.cycles, self.timing)
            finally:
                self.timing.t_end = self.clock.now()

    # -- the end --------------------------------------------------------------------------------------
    def _stop(self, reason: ExitReason, detail: str) -> tuple[ExitReason, str, dict[str, Any]]:
        self.end_reason = reason
        self.outcome = self.supervisor.stop(self.group, reason, detail)
        stop = self.outcome.stop
        if stop is not None and not stop.confirmed:
            if self.supervisor.stop_matters:
                self._event("safe stop NOT confirmed: " + "; ".join(stop.failures), "critical")
            else:
                self._event("stop not read back (torque was never switched on by this run)", "info")
        self._supply_sag()  # its note belongs to the record
        for ask in self.stop_notes:
            text = ask()
            if text:
                self._note(text)
        detail = self._stall(reason, detail)
        record = self.record()
        joints = joint_reports(record)  # the rows are final: their settling is computed once
        if reason is ExitReason.COMPLETED:  # the plan ran to its end: did it do what it promised?
            miss = missed_target(target_view(joints), self.spec.settle_angle_tol, self.spec.settle_speed_tol)
            if miss is not None:
                reason, detail = ExitReason.MISSED_TARGET, miss
        level = "error" if reason.is_fault and reason.exit_code != 2 else "info"
        confirmed = self._confirmed()
        self._event(f"{'safe stop' if confirmed else 'stop (unconfirmed)'}: {reason.value}: {detail}", level)
        summary = run_summary(replace(record, events=tuple(self.events)), reason, detail, joints)
        summary["exit_code"] = reason.exit_code if confirmed else STOP_UNCONFIRMED_EXIT
        with contextlib.suppress(Exception):
            self.sink.close()
        failure = getattr(self.sink, "failure", None)
        if failure and not reason.is_fault:  # the plan ran, but its recording did not all reach the disk
            reason, detail = self._recording_failed(summary, failure, confirmed)
        if self.write_summary is not None:
            try:
                self.write_summary(summary)
            except Exception as exc:  # the summary is still returned (and printed) by the caller
                self.log_line(f"could not write the summary: {exc}")
        return reason, detail, summary

    def _recording_failed(
        self, summary: dict[str, Any], failure: str, confirmed: bool
    ) -> tuple[ExitReason, str]:
        """A write error that surfaced only at the final flush (the run outran the writer): the run ends
        `recording_error` all the same, in its summary too."""
        reason = ExitReason.RECORDING_ERROR
        self._event(f"{reason.value}: {failure}", "error")
        summary.update(
            exit_reason=reason.value,
            detail=failure,
            exit_code=reason.exit_code if confirmed else STOP_UNCONFIRMED_EXIT,
            events=[
                *summary["events"],
                {"t": self.events[-1][0], "text": self.events[-1][1], "level": "error"},
            ],
        )
        return reason, failure

    def _supply_sag(self) -> None:
        """A warning note when a servo's measured supply fell more than SUPPLY_SAG of its value at arming:
        the torque clamp was sized at that voltage, so the run had less torque than it planned with."""
        rows = self.cycles.rows()
        for j, col in enumerate(self.layout.joint_index["voltage"]):
            v = rows[:, int(col)]
            v = v[np.isfinite(v) & (v > 0)]
            if v.size < 2:
                continue
            low = float(np.min(v))
            if low < (1.0 - SUPPLY_SAG) * float(v[0]):
                who = f"joint {self.layout.joint_names[j]}: " if self.layout.m > 1 else ""
                self._note(
                    f"{who}supply sagged to {low:.1f} V from {float(v[0]):.1f} V at the start (more than "
                    f"{SUPPLY_SAG:.0%}): the servo had less torque than the clamp and the plan assumed; "
                    "check the power supply and its leads"
                )

    def _stall(self, reason: ExitReason, detail: str) -> str:
        """A stall of the loop on the clock (no cycle began for STALL_PERIODS periods and at least STALL_S)
        is noted; one that ran into the end of a faulted run is named in its detail. Outside the bus's read
        and write (measured), the process was not running (SIGSTOP, a VM pause), which no bus fault
        explains; inside one, a blocked adapter and a stopped process look alike: both are said."""
        stall_s, at, io_s = self.timing.stall()
        if stall_s < max(STALL_S, STALL_PERIODS * self.period):
            return detail
        missed = max(round(stall_s / self.period) - 1, 0)
        head = (
            f"the loop did not run for {stall_s * 1e3:.0f} ms from t = {at:.3f} s (on the clock, {missed} "
            "deadlines missed)"
        )
        if stall_s - io_s >= STALL_S:
            why = (
                "the process was stalled (SIGSTOP, a VM pause, swapping, an overloaded machine), not the bus"
            )
        else:
            why = (
                f"{io_s * 1e3:.0f} ms of it inside one bus read or write: a stalled USB adapter (or the "
                "in-process emulator's catch-up), or the process was stalled during it"
            )
        text = f"{head}: {why}"
        self._note(text)
        t_end = self.timing.t_end if self.timing.t_end is not None else self.clock.now()
        if reason.is_fault and at + stall_s >= t_end - STALL_END_S:
            # the driver judged the trip by its last gap between packets, which a stall between two of
            # them (after a read, before the write) does not show: the clock's account replaces its guess
            guess = _driver_guess(self.ended_by)
            return f"{detail.replace(guess, '') if guess else detail}; {text}"
        return detail

    def _note(self, text: str) -> None:
        self._event(text, "warn")
        self.notes.append(text)

    def _stats(self) -> LoopStats:
        return self.timing.stats(self.period, self.pacer.overruns, self.pacer.t0)

    def record(self) -> RunRecord:
        """The run as it stands, frozen for hil.runtime.summary (rows, segments, supervisor, stop, events)."""
        sup = self.supervisor
        return RunRecord(
            rows=self.cycles.rows(),
            layout=self.layout,
            segment_log=tuple(self.controller.segment_log),
            settle_angle_tol=self.spec.settle_angle_tol,
            settle_speed_tol=self.spec.settle_speed_tol,
            period=self.period,
            tau_max=tuple(float(x) for x in sup.tau_max),
            t_arm=sup.t_arm,
            cycles=self.cycles.n,
            missed_reads=sup.missed_reads,
            torque_sent=sup.torque_sent,
            stop=self.outcome.stop if self.outcome is not None else None,
            loop=self._stats(),
            feasibility=tuple(self.feasibility),
            notes=tuple(self.notes),
            events=tuple(self.events),
            link_lost=self.end_reason in (None, ExitReason.COMM_LOST),
        )


def _driver_guess(exc: BaseException | None) -> str:
    """The driver's inference of where a watchdog trip's silence happened (WatchdogTripped.guess), found
    on the exception that ended the run or the fault it was raised from; "" when there is none."""
    seen = 0
    while exc is not None and seen < 8:  # a StopRun raised from the driver's fault, at most a short chain
        if isinstance(exc, WatchdogTripped):
            return exc.guess
        exc = exc.__cause__ or exc.__context__
        seen += 1
    return ""
