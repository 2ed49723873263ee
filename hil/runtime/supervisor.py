"""The supervisor: the only role that decides how a run ends.

It owns the signals (hil.runtime.signals), the missed-read count, the per-cycle limits and the torque
clamp (hil.controllers.feasibility), the fault table (hil.runtime.outcome) and the safe stop. The loop asks
it three
things per cycle: `admit(read)` (a state to act on, None for a missed read, or StopRun), `check(t, cmd)`
(the clamped command, or the reason to stop), and at the end `stop(reason)`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from drivers.errors import CommError, ConfigMismatch, DriverError, PortError
from drivers.state import JointGroup, JointStates, StopReport
from hil.config.app import LimitsConfig
from hil.controllers.base import Command, Plan
from hil.controllers.feasibility import LimitMonitor, LimitViolation
from hil.runtime.outcome import PROCESS, ExitReason, StopRun, classify
from hil.runtime.signals import SignalGuard


@dataclass(frozen=True, slots=True, eq=False)
class Verdict:
    """The supervisor's answer for one cycle: the torque to write (clamped, (m,)), which joints were
    clamped, and `stop` = (reason, detail) when the run must end this cycle instead."""

    tau: np.ndarray
    clamped: np.ndarray
    stop: tuple[ExitReason, str] | None = None


@dataclass(frozen=True, slots=True)
class Outcome:
    """How the run ended: the reason, its detail, and what the safe stop achieved."""

    reason: ExitReason
    detail: str
    stop: StopReport | None

    @property
    def exit_code(self) -> int:
        return self.reason.exit_code


class Supervisor:
    """Limits per joint, missed reads, signals, the fault table and the safe stop. See the module doc."""

    def __init__(
        self,
        limits: LimitsConfig,
        period: float,
        m: int,
        *,
        force: bool = False,
        duration: float | None = None,
        event: Callable[[str, str], None] | None = None,
        joint_limits: tuple[LimitsConfig, ...] = (),
    ) -> None:
        self.limits = limits
        self.m = m
        self.force = force
        self.duration = duration
        self.signals = SignalGuard()
        self.monitors = [LimitMonitor(lim, period) for lim in (joint_limits or (limits,) * m)]
        self.tau_max = np.full(m, math.inf)
        self.tracking_max = np.array([lim.tracking_error_max for lim in (joint_limits or (limits,) * m)])
        self._pwm_saturated = np.zeros(m, dtype=bool)  # the last write's PWM saturation, per joint
        self.missed_reads = 0
        self._consecutive_missed = 0
        self.armed = False
        self.torque_sent = False  # Torque Enable 1 was sent (even if its read-back was then lost)
        self.t_arm = math.nan
        self._event = event or (lambda _text, _level: None)

    # -- before the loop ----------------------------------------------------------------------------
    def set_clamp(self, tau_max: np.ndarray) -> None:
        self.tau_max = np.asarray(tau_max, dtype=float)

    def approve(self, plan: Plan) -> None:
        """A plan with problems ends the run before arming (torque still off), unless forced."""
        for note in plan.notes:
            self._event(note, "info")
        if plan.feasible:
            return
        text = "; ".join(plan.problems)
        if not self.force:
            raise StopRun(ExitReason.INFEASIBLE, text + "; raise tau_s or pass --force")
        self._event("infeasible plan run anyway (--force): " + text, "warn")

    def enable(self, group: JointGroup) -> None:
        """Torque on (the group's verified enable). From the moment Torque Enable 1 is sent the run counts
        as armed for the fault table: a read-back lost after it is not "refused before torque on"."""
        self.torque_sent = True
        group.enable()
        self.armed = True

    def classify(self, exc: BaseException) -> tuple[ExitReason, str]:
        """The reason for an exception that ended the run: the set-up table only while torque was never
        sent, or when the enable's read-back itself showed torque still off."""
        armed = self.armed or (self.torque_sent and not _enable_read_off(exc))
        return classify(exc, armed)

    # -- each cycle ---------------------------------------------------------------------------------
    def admit(self, group: JointGroup) -> JointStates | None:
        """One read through the fault table: a fault ends the run, a failed or stale read is counted
        (None), and `max_missed_reads` in a row mean the link is lost."""
        self.signals.check()
        try:
            states = group.read()
        except PortError as exc:  # the adapter is gone (EIO/ENXIO): no retry brings it back
            # a signal that came during the read is the user's stop, and likely the link's end too (a
            # Ctrl-C that reached `tbg-hil emulate` as well): the reason agrees with the exit code
            self.signals.check()
            raise StopRun(ExitReason.COMM_LOST, str(exc)) from exc
        except CommError as exc:
            return self._missed(str(exc))
        except DriverError as exc:
            raise StopRun(*classify(exc, armed=True)) from exc
        bad = np.flatnonzero(states.hardware_error)
        if bad.size:
            j = int(bad[0])
            bits = int(states.hardware_error[j])
            raise StopRun(
                ExitReason.HARDWARE_ERROR,
                f"servo ID {group.ids[j]} reports Hardware Error Status 0x{bits:02X}",
            )
        if not states.valid:
            return self._missed("stale or non-finite state")
        self._consecutive_missed = 0
        return states

    def _missed(self, why: str) -> None:
        self.missed_reads += 1
        self._consecutive_missed += 1
        if self._consecutive_missed >= self.limits.max_missed_reads:
            self.signals.check()  # a stop requested meanwhile comes first, as for a lost adapter
            raise StopRun(
                ExitReason.COMM_LOST, f"{self._consecutive_missed} consecutive reads failed; last: {why}"
            )
        return None

    def check(self, t: float, cmd: Command) -> Verdict:
        """The command against the plan's end, --duration, finiteness, the clamp and the limits."""
        if self.armed and not math.isfinite(self.t_arm):
            self.t_arm = t
        run_time = t - self.t_arm
        tau = cmd.tau
        zero = np.zeros(self.m, dtype=bool)
        if cmd.done:
            return Verdict(tau, zero, (ExitReason.COMPLETED, "move and hold completed"))
        if self.duration is not None and run_time >= self.duration:
            return Verdict(tau, zero, (ExitReason.DURATION, f"--duration {self.duration:g} s reached"))
        if not np.all(np.isfinite(tau)):
            return Verdict(tau, zero, (ExitReason.CONTROL_ERROR, f"non-finite torque demand {tau.tolist()}"))
        clamped = np.abs(tau) > self.tau_max
        out = np.clip(tau, -self.tau_max, self.tau_max)
        # The real limit at speed is the PWM duty (back-EMF eats into it): the driver's saturation of the
        # last write counts as clamped, so a demand the servo cannot follow trips torque_clamp_trip_s.
        limited = clamped | self._pwm_saturated
        for j, mon in enumerate(self.monitors):
            violation = mon.check(float(cmd.q[j]), float(cmd.dq[j]), run_time, bool(limited[j]))
            if violation is None and cmd.tracking is not None and abs(cmd.tracking[j]) > self.tracking_max[j]:
                violation = LimitViolation(
                    "tracking error", abs(float(cmd.tracking[j])), self.tracking_max[j], "rad"
                )
            if violation is not None:
                who = f"joint {j + 1}: " if self.m > 1 else ""
                return Verdict(out, clamped, (ExitReason.LIMIT, who + violation.describe()))
        return Verdict(out, clamped)

    def confirm_armed(self, group: JointGroup, limit: str) -> None:
        """Before a limit is named: a servo whose torque another client switched off falls and trips the
        tracking limit first. The group's read of Torque Enable (`check_torque`, where it has one) names
        that instead (StopRun, the limit in its detail); a servo still armed leaves the limit as it was."""
        check = getattr(group, "check_torque", None)
        if check is None:
            return
        try:
            check()
        except DriverError as exc:
            reason, detail = classify(exc, armed=True)
            raise StopRun(reason, f"{detail} (found when a limit tripped: {limit})") from exc

    def written(self, saturated: np.ndarray) -> None:
        """The driver's PWM saturation of the command just written (feeds the next cycle's clamp trip)."""
        self._pwm_saturated = np.asarray(saturated, dtype=bool)

    # -- the end ------------------------------------------------------------------------------------
    def stop(self, group: JointGroup | None, reason: ExitReason, detail: str) -> Outcome:
        """The safe stop, with every signal deferred: it cannot be interrupted."""
        with self.signals.deferred_section():
            report = group.safe_stop() if group is not None else None
            if group is not None:
                try:
                    group.close()
                except Exception as exc:  # the port may be gone already (an unplugged adapter)
                    self._event(f"closing the port failed: {exc}", "warn")
        if self.signals.deferred:
            self._event(f"deferred during the safe stop: {', '.join(self.signals.deferred)}", "warn")
        if report is not None:
            PROCESS.note_stop(self.torque_sent, report.confirmed, "; ".join(report.failures))
        return Outcome(reason, detail, report)

    @property
    def stop_matters(self) -> bool:
        """Whether the stop's confirmation is this run's concern: torque was (maybe) switched on by it. A
        servo never armed (not found, refused at set-up) is never reported as an unconfirmed stop."""
        return self.torque_sent


def _enable_read_off(exc: BaseException) -> bool:
    """The enable's read-back answered Torque Enable 0: torque did not go on."""
    return isinstance(exc, ConfigMismatch) and exc.register == "torque_enable" and exc.read_back == 0
