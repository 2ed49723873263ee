"""The run as a state machine (DESIGN.md, "The run, as a state machine"), with safe stop on every exit.

connect -> configure -> first valid read -> arm (Goal PWM 0, torque on; e_i measured) -> move
(t_i .. t_i + tau_s, the TBG law of Theorem 3.2 / 3.3 under computed torque, paper (27)) -> hold ->
safe stop. A multi-start experiment (paper Fig. 4) is a list of segments, each a move and a hold
(phases REACH/REACH for "get to the start", MOVE/HOLD for the experiment proper), each arming a
fresh law from the state measured when it begins.

Every exit path ends in `_safe_stop`: servo.safe_stop() (never raises), port closed, recording flushed
and closed, summary written, with the reason. Normal ends exit 0, Ctrl-C 130, SIGTERM 143, a refused
(infeasible) plan 2, any fault 1. Nothing is commanded before a valid state was read.

Signals: SIGINT and SIGTERM only set a flag during the run; the loop sees it within one period and
stops between transactions, so the driver is never interrupted half-way through a packet (which
would leave the SDK's port "busy" and the safe stop unable to write). A second Ctrl-C raises.
"""

from __future__ import annotations

import contextlib
import math
import signal
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from enum import StrEnum
from types import FrameType
from typing import Any, Protocol

import numpy as np

from drivers.errors import CommError, DriverError, HardwareError, PortError, ServoNotFound, WatchdogTripped
from drivers.state import Servo, ServoState
from hil import run_summary as reports
from hil.clock import Clock
from hil.config import LimitsConfig
from hil.errors import UserError
from hil.loop import LoopStats, Pacer, TimingLog, realtime_hardening
from hil.pendulum import FrictionCompensation, PendulumParams, computed_torque_scalar
from hil.safety import Feasibility, LimitMonitor, clamp_torque
from hil.telemetry.schema import COLUMN_INDEX, CYCLE_COLUMNS, Phase


class ExitReason(StrEnum):
    """Why a run ended; the summary's `exit_reason`."""

    COMPLETED = "completed"
    DURATION = "duration"  # --duration reached: a normal, user-requested end
    INTERRUPTED = "interrupted"  # SIGINT / Ctrl-C
    TERMINATED = "terminated"  # SIGTERM
    CONTROL_ERROR = "control_error"  # an exception (or a non-finite torque) in the control code
    COMM_LOST = "comm_lost"
    HARDWARE_ERROR = "hardware_error"
    WATCHDOG = "watchdog"
    LIMIT = "limit"
    INFEASIBLE = "infeasible"
    SETUP_ERROR = "setup_error"  # connect / configure failed (no servo, wrong port, ...)

    @property
    def exit_code(self) -> int:
        return _EXIT_CODES.get(self, 1)

    @property
    def is_fault(self) -> bool:
        return self.exit_code != 0


_EXIT_CODES = {
    ExitReason.COMPLETED: 0,
    ExitReason.DURATION: 0,
    ExitReason.INTERRUPTED: 130,
    ExitReason.TERMINATED: 143,
    ExitReason.INFEASIBLE: 2,
    ExitReason.SETUP_ERROR: 2,
}


class Law(Protocol):
    """A TBG control law on e (hil.control): u = step(t, e), and its reference at t."""

    def step(self, t: float, e: np.ndarray) -> Any: ...

    def reference(self, t: float) -> tuple[np.ndarray, float]: ...


@dataclass(frozen=True, slots=True)
class Segment:
    """One TBG move to `target` (pendulum angle [rad]) in tau_s [s], then hold_s [s] at it."""

    target: float
    tau_s: float
    hold_s: float
    move_phase: Phase = Phase.MOVE
    hold_phase: Phase = Phase.HOLD

    @property
    def length(self) -> float:
        return self.tau_s + self.hold_s


@dataclass(frozen=True, slots=True)
class RunSpec:
    """Everything the state machine needs besides its collaborators."""

    segments: tuple[Segment, ...]
    model: PendulumParams
    limits: LimitsConfig
    rate_hz: float = 1000.0
    duration: float | None = None  # stop (normally) this long after arming
    settle_angle_tol: float = 0.01
    settle_speed_tol: float = 0.05
    realtime: bool = True
    cpu: int = -1
    force: bool = False  # run an infeasible plan anyway (with a warning)
    friction: FrictionCompensation | None = None  # the loop's friction feed-forward (hil.pendulum)


@dataclass(frozen=True, slots=True)
class RunResult:
    """What a run did: why it stopped, its recorded cycles (one row per CYCLE_COLUMNS), the summary."""

    reason: ExitReason
    detail: str
    rows: np.ndarray
    stats: LoopStats
    summary: dict[str, Any] = field(default_factory=dict)

    @property
    def exit_code(self) -> int:
        return self.reason.exit_code


LawFactory = Callable[[Segment, float, np.ndarray], Law]
FeasibilityCheck = Callable[[Segment, np.ndarray, float], Feasibility | None]  # None: not checkable
TorqueLimit = Callable[[float], float]  # measured voltage [V] -> torque clamp [N m]


class StopRun(Exception):
    """Raised inside the state machine to go to safe stop with a reason."""

    def __init__(self, reason: ExitReason, detail: str) -> None:
        self.reason = reason
        self.detail = detail
        super().__init__(f"{reason.value}: {detail}")


class SignalFlag:
    """SIGINT/SIGTERM -> a flag the loop polls (installed only from the main thread)."""

    def __init__(self) -> None:
        self.reason: ExitReason | None = None
        self._old: dict[int, Any] = {}

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        if signum == signal.SIGINT and self.reason is ExitReason.INTERRUPTED:
            raise KeyboardInterrupt  # a second Ctrl-C: the user insists
        self.reason = ExitReason.INTERRUPTED if signum == signal.SIGINT else ExitReason.TERMINATED

    @contextlib.contextmanager
    def installed(self) -> Iterator[SignalFlag]:
        if threading.current_thread() is not threading.main_thread():
            yield self
            return
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handler)
        try:
            yield self
        finally:
            for sig, old in self._old.items():
                signal.signal(sig, old)
            self._old.clear()

    def check(self) -> None:
        if self.reason is not None:
            raise StopRun(
                self.reason, f"received {'SIGINT' if self.reason is ExitReason.INTERRUPTED else 'SIGTERM'}"
            )


def _valid(st: ServoState) -> bool:
    return math.isfinite(st.theta) and math.isfinite(st.dtheta) and math.isfinite(st.voltage)


class Run:
    """One run of the state machine. `execute()` never raises for a fault: it returns the RunResult."""

    def __init__(
        self,
        spec: RunSpec,
        connect: Callable[[], Servo],
        clock: Clock,
        sink: Any,
        make_law: LawFactory,
        torque_limit: TorqueLimit,
        feasibility: FeasibilityCheck | None = None,
        write_summary: Callable[[dict[str, Any]], Any] | None = None,
        log: Callable[[str], None] | None = None,
    ) -> None:
        self.spec = spec
        self.connect = connect
        self.clock = clock
        self.sink = sink
        self.make_law = make_law
        self.torque_limit = torque_limit
        self.feasibility = feasibility
        self.write_summary = write_summary
        self.log = log or (lambda _msg: None)
        self.signals = SignalFlag()
        self.period = 1.0 / spec.rate_hz
        n_cap = math.ceil((spec.limits.max_run_s + 5.0) * spec.rate_hz) + 16
        if spec.duration is not None:
            n_cap = min(n_cap, math.ceil((spec.duration + 5.0) * spec.rate_hz) + 16)
        self.rows = np.full((n_cap, len(CYCLE_COLUMNS)), np.nan)
        self.n = 0
        self.timing = TimingLog(n_cap)
        self.pacer = Pacer(clock, spec.rate_hz)
        self.servo: Servo | None = None
        self.armed = False
        self.t_arm = math.nan
        self.segment_log: list[dict[str, Any]] = []
        self.events: list[tuple[float, str, str]] = []
        self.notes: list[str] = []
        self.missed_reads = 0
        self.feasibility_results: list[Feasibility] = []
        self.tau_max = math.inf
        self.turn_offset = 0.0
        self._last_t_log = 0.0
        self._t_prev = math.nan

    # -- small helpers -------------------------------------------------------------------------
    def _event(self, text: str, level: str = "info") -> None:
        t = self.clock.now()
        self.events.append((t, text, level))
        with contextlib.suppress(Exception):
            self.sink.event(t, text, level)
        if level in ("warn", "error", "critical"):
            self.log(text)

    def _read(self) -> ServoState | None:
        """One read; None (counted) on a communication failure, StopRun on a lost link or alarm."""
        assert self.servo is not None
        try:
            st = self.servo.read()
        except WatchdogTripped as exc:
            raise StopRun(ExitReason.WATCHDOG, str(exc)) from exc
        except HardwareError as exc:
            raise StopRun(ExitReason.HARDWARE_ERROR, str(exc)) from exc
        except CommError as exc:
            return self._missed(exc)
        except DriverError as exc:  # e.g. ServoReset: the servo rebooted or browned out while armed
            raise StopRun(ExitReason.HARDWARE_ERROR, str(exc)) from exc
        return self._check_state(st)

    def _missed(self, exc: CommError) -> None:
        """Count a failed read; `max_missed_reads` in a row mean the link is lost."""
        self.missed_reads += 1
        self._consecutive_missed += 1
        if self._consecutive_missed >= self.spec.limits.max_missed_reads:
            raise StopRun(
                ExitReason.COMM_LOST, f"{self._consecutive_missed} consecutive reads failed; last: {exc}"
            ) from exc

    def _check_state(self, st: ServoState) -> ServoState | None:
        if st.hardware_error:
            raise StopRun(
                ExitReason.HARDWARE_ERROR, f"servo reports Hardware Error Status 0x{st.hardware_error:02X}"
            )
        if getattr(st, "stale", False) or not _valid(st):
            self.missed_reads += 1
            self._consecutive_missed += 1
            if self._consecutive_missed >= self.spec.limits.max_missed_reads:
                raise StopRun(ExitReason.COMM_LOST, "consecutive reads failed (stale or non-finite state)")
            return None
        self._consecutive_missed = 0
        return st

    def _append(
        self, t: float, phase: Phase, values: dict[str, float], times: tuple[float, ...], timed: bool = True
    ) -> None:
        i = self.n
        if i >= self.rows.shape[0]:
            raise StopRun(ExitReason.LIMIT, "recording buffer full (max run time exceeded)")
        row = self.rows[i]
        row[:] = np.nan
        row[COLUMN_INDEX["t"]] = t
        for k, v in values.items():
            row[COLUMN_INDEX[k]] = v
        row[COLUMN_INDEX["period"]] = t - self._t_prev if math.isfinite(self._t_prev) else 0.0
        row[COLUMN_INDEX["t_read"]], row[COLUMN_INDEX["t_compute"]], row[COLUMN_INDEX["t_write"]] = times
        row[COLUMN_INDEX["t_log"]] = self._last_t_log  # this cycle's logging cost is known only after
        row[COLUMN_INDEX["state"]] = float(phase)
        self._t_prev = t
        self.n = i + 1
        p = time.perf_counter()
        self.sink.append(row)
        self._last_t_log = time.perf_counter() - p
        if timed:  # loop statistics cover the paced cycles after arming, not the set-up reads
            self.timing.record(t, times[0], times[1], times[2], self._last_t_log)

    # -- the state machine --------------------------------------------------------------------
    def execute(self) -> RunResult:
        reason, detail = ExitReason.COMPLETED, "move and hold completed"
        self._consecutive_missed = 0
        with self.signals.installed():
            try:
                self._setup()
                reason, detail = self._loop()
            except StopRun as stop:
                reason, detail = stop.reason, stop.detail
            except KeyboardInterrupt:
                reason, detail = ExitReason.INTERRUPTED, "KeyboardInterrupt"
            except UserError as exc:
                reason = ExitReason.SETUP_ERROR if not self.armed else ExitReason.CONTROL_ERROR
                detail = str(exc)
            except Exception as exc:
                reason, detail = ExitReason.CONTROL_ERROR, f"{type(exc).__name__}: {exc}"
            finally:
                summary = self._safe_stop(reason, detail)
        return RunResult(reason, detail, self.rows[: self.n].copy(), self._stats(), summary)

    def _setup(self, attempts: int = 3) -> None:
        """connect + configure; a transient communication failure is retried (torque is still off)."""
        for attempt in range(1, attempts + 1):
            self.signals.check()
            self._event("connect")
            try:
                self.servo = self.connect()
                self.signals.check()
                self._event("configure")
                self.servo.configure()
                self.signals.check()
                return
            except (CommError, ServoNotFound) as exc:
                if attempt == attempts or isinstance(exc, PortError):  # a missing port stays missing
                    raise
                self._event(f"set-up attempt {attempt} failed ({exc}); retrying", "warn")
                if self.servo is not None:
                    self.servo.safe_stop()
                    with contextlib.suppress(Exception):
                        self.servo.close()
                    self.servo = None

    def _first_valid_read(self) -> ServoState:
        for _ in range(self.spec.limits.max_missed_reads + 1):
            self.signals.check()
            p = time.perf_counter()
            st = self._read()
            t_read = time.perf_counter() - p
            t = self.clock.now()
            if st is not None:
                self._choose_turn(st.theta)
                q = self._pendulum_angle(st.theta)
                self._append(
                    t,
                    Phase.FIRST_READ,
                    {"theta": float(q), "dtheta": st.dtheta, "voltage": st.voltage},
                    (t_read, 0, 0),
                    timed=False,
                )
                return st
            self._append(t, Phase.FIRST_READ, {}, (t_read, 0, 0), timed=False)
            self.pacer.wait()
        raise StopRun(ExitReason.COMM_LOST, "no valid state read from the servo")

    def _choose_turn(self, theta: float) -> None:
        """The pendulum angle is defined modulo 2 pi and the servo reports one turn at power-up: pick the
        turn that puts the first reading within pi of the first target (the shorter way round)."""
        target = self.spec.segments[0].target
        q = theta - self.spec.model.mount_angle
        self.turn_offset = 2 * math.pi * math.floor((q - target + math.pi) / (2 * math.pi))

    def _pendulum_angle(self, theta: float) -> float:
        return theta - self.spec.model.mount_angle - self.turn_offset

    def _check_plan(self, st: ServoState) -> None:
        """Feasibility of every segment before arming: segment 0 from the measured state, each later one
        from rest at the previous target. Infeasible: stop (torque still off), or warn with --force."""
        if self.feasibility is None:
            return
        q = self._pendulum_angle(st.theta)
        start = (q, st.dtheta)
        for seg in self.spec.segments:
            e_i = np.array([start[0] - seg.target, start[1]])
            feas = self.feasibility(seg, e_i, st.voltage)
            if feas is None:  # a law without a planned trajectory: only the per-cycle limits apply
                start = (seg.target, 0.0)
                continue
            self.feasibility_results.append(feas)
            if not feas.feasible:
                need = (
                    f"{feas.min_tau_s:.2f} s"
                    if feas.min_tau_s is not None
                    else "none: the start state or the load alone needs more (check [model] and the start)"
                )
                msg = (
                    f"the move from q = {start[0]:.3f} rad to {seg.target:.3f} rad in "
                    f"tau_s = {seg.tau_s:g} s needs {feas.peak_duty * 100:.0f} % duty "
                    f"(peak {feas.peak_torque:.3f} N m of "
                    f"{feas.capability:.2f} N m) but the limit is {feas.margin * 100:.0f} % at "
                    f"{st.voltage:.1f} V; smallest feasible tau_s: {need}"
                )
                if not self.spec.force:
                    raise StopRun(ExitReason.INFEASIBLE, msg + "; raise tau_s or pass --force")
                self._event("infeasible plan run anyway (--force): " + msg, "warn")
            start = (seg.target, 0.0)

    def _start_segment(self, idx: int, t: float, q: float, dq: float) -> Law:
        seg = self.spec.segments[idx]
        e_i = np.array([q - seg.target, dq])
        law = self.make_law(seg, t, e_i)
        self.segment_log.append(
            {"index": idx, "t_i": t, "target": seg.target, "tau_s": seg.tau_s, "hold_s": seg.hold_s,
             "e_i": [float(e_i[0]), float(e_i[1])], "phase": seg.move_phase.name, "row_start": self.n}
        )  # fmt: skip
        self._event(f"segment {idx}: {seg.move_phase.name} to {seg.target:.4f} rad in {seg.tau_s:g} s")
        return law

    def _loop(self) -> tuple[ExitReason, str]:
        spec = self.spec
        model = spec.model
        friction = spec.friction
        assert self.servo is not None
        self.pacer.start()
        st = self._first_valid_read()
        self.tau_max = spec.limits.torque_max or self.torque_limit(st.voltage)
        self._event(f"torque clamp {self.tau_max:.3f} N m at {st.voltage:.1f} V")
        self._check_plan(st)
        # Arm: the driver writes Goal PWM 0 before Torque Enable (a mode switch leaves full duty).
        self.signals.check()
        self.pacer.wait()
        self.servo.enable()
        self.armed = True
        self.pacer.start()  # the deadline grid starts after arming (enable's verified writes take ms)
        self._event("armed: torque on at Goal PWM 0")
        monitor = LimitMonitor(spec.limits, self.period)
        seg_idx = 0
        law: Law | None = None
        seg_t0 = math.nan
        with realtime_hardening(spec.realtime, spec.cpu) as notes:
            for note in notes:
                self._event(note, "info")
                self.notes.append(note)
            while True:
                self.pacer.wait()
                t = self.clock.now()
                self.signals.check()
                p0 = time.perf_counter()
                st_opt = self._read()
                p1 = time.perf_counter()
                if st_opt is None:
                    self._append(t, Phase.MOVE if law is not None else Phase.ARM, {}, (p1 - p0, 0.0, 0.0))
                    continue
                st = st_opt
                q = self._pendulum_angle(st.theta)
                dq = st.dtheta
                if law is None:  # the arm cycle: e_i is measured now, with torque on at zero command
                    self.t_arm = seg_t0 = t
                    law = self._start_segment(0, t, q, dq)
                run_time = t - self.t_arm
                seg = spec.segments[seg_idx]
                if run_time >= 0 and t - seg_t0 >= seg.length:
                    seg_idx += 1
                    if seg_idx >= len(spec.segments):
                        return ExitReason.COMPLETED, "move and hold completed"
                    seg_t0 = t
                    law = self._start_segment(seg_idx, t, q, dq)
                    seg = spec.segments[seg_idx]
                if spec.duration is not None and run_time >= spec.duration:
                    return ExitReason.DURATION, f"--duration {spec.duration:g} s reached"
                phase = seg.move_phase if t - seg_t0 < seg.tau_s else seg.hold_phase
                e = np.array([q - seg.target, dq])
                try:
                    v = float(law.step(t, e))
                    e_ref, _u_ff = law.reference(t)
                    tau_demand = computed_torque_scalar(model, q, dq, v)
                    if friction is not None:
                        tau_demand += friction.torque(float(e_ref[1]), float(e[0]), dq, v)
                except Exception as exc:
                    raise StopRun(
                        ExitReason.CONTROL_ERROR, f"{type(exc).__name__} in the control law: {exc}"
                    ) from exc
                if not math.isfinite(tau_demand):
                    raise StopRun(
                        ExitReason.CONTROL_ERROR, f"non-finite torque demand {tau_demand} (v = {v})"
                    )
                tau, clamped = clamp_torque(tau_demand, self.tau_max)
                violation = monitor.check(q, dq, run_time, clamped)
                p2 = time.perf_counter()
                if violation is not None:
                    self._append(
                        t, phase, {"theta": q, "dtheta": dq, "voltage": st.voltage}, (p1 - p0, p2 - p1, 0.0)
                    )
                    raise StopRun(ExitReason.LIMIT, violation.describe())
                try:
                    cmd = self.servo.command_torque(tau)
                except WatchdogTripped as exc:
                    raise StopRun(ExitReason.WATCHDOG, str(exc)) from exc
                except HardwareError as exc:
                    raise StopRun(ExitReason.HARDWARE_ERROR, str(exc)) from exc
                p3 = time.perf_counter()
                self._append(
                    t,
                    phase,
                    {
                        "theta": q,
                        "dtheta": dq,
                        "theta_ref": seg.target + float(e_ref[0]),
                        "dtheta_ref": float(e_ref[1]),
                        "e1": float(e[0]),
                        "e2": float(e[1]),
                        "v": v,
                        "tau": tau,
                        "duty": cmd.duty,
                        "goal_pwm": float(cmd.goal_pwm),
                        "saturated": float(clamped or cmd.saturated),
                        "voltage": st.voltage,
                    },
                    (p1 - p0, p2 - p1, p3 - p2),
                )

    # -- safe stop and summary ----------------------------------------------------------------
    def _safe_stop(self, reason: ExitReason, detail: str) -> dict[str, Any]:
        if self.servo is not None:
            self.servo.safe_stop()  # never raises (Servo protocol)
            with contextlib.suppress(Exception):
                self.servo.close()
        # refusals (infeasible plan, set-up failure) are reported once, by the caller, as a UserError
        level = "error" if reason.is_fault and reason.exit_code != 2 else "info"
        self._event(f"safe stop: {reason.value}: {detail}", level)
        summary = self._summary(reason, detail)
        with contextlib.suppress(Exception):
            self.sink.close()
        if self.write_summary is not None:
            try:
                self.write_summary(summary)
            except Exception as exc:  # the summary is still returned (and printed) by the caller
                self.log(f"could not write the summary: {exc}")
        return summary

    def _stats(self) -> LoopStats:
        return self.timing.stats(self.period, self.pacer.overruns, self.pacer.t0)

    def _summary(self, reason: ExitReason, detail: str) -> dict[str, Any]:
        rows = self.rows[: self.n]
        spec = self.spec
        segments = reports.segment_reports(
            rows, self.segment_log, spec.settle_angle_tol, spec.settle_speed_tol, self.period
        )
        main = reports.main_segment(segments)
        target = main["target"] if main else (spec.segments[0].target if spec.segments else math.nan)
        return {
            "exit_reason": reason.value,
            "detail": detail,
            "exit_code": reason.exit_code,
            "tau_s": main["tau_s"] if main else None,
            "settling_time": main["settling_time"] if main else None,
            "settled_within_tau_s": main["settled_within_tau_s"] if main else None,
            "final_error": reports.final_error(rows, target),
            "peak_torque": reports.peak_torque(rows),
            "torque_clamp": reports.finite_or_none(self.tau_max),
            "t_arm": reports.finite_or_none(self.t_arm),
            "cycles": self.n,
            "missed_reads": self.missed_reads,
            "loop": self._stats().as_dict(),
            "segments": segments,
            "feasibility": [f.as_dict() for f in self.feasibility_results],
            "notes": self.notes,
            "events": [{"t": t, "text": text, "level": level} for t, text, level in self.events],
        }
