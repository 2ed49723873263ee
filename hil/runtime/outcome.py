"""How a run ends: the exit reasons, their exit codes, and the one table from fault to reason.

The supervisor (hil.runtime.supervisor) is the only place that turns a fault into a reason; the loop and
the controller raise or report, they never decide.
"""

from __future__ import annotations

from enum import StrEnum

from drivers.errors import (
    BenchError,
    CommError,
    DriverError,
    HardwareError,
    PortError,
    ServoNotFound,
    ServoReset,
    TorqueSwitchedOff,
    WatchdogTripped,
)
from hil.errors import RecordingError, UserError


class ExitReason(StrEnum):
    """Why a run ended; the summary's `exit_reason`."""

    COMPLETED = "completed"
    MISSED_TARGET = "missed_target"  # the plan ran to its end, but a move did not settle within tau_s
    DURATION = "duration"  # --duration reached: a normal, user-requested end
    INTERRUPTED = "interrupted"  # SIGINT / Ctrl-C
    TERMINATED = "terminated"  # SIGTERM, SIGHUP, SIGQUIT
    CONTROL_ERROR = "control_error"  # an exception (or a non-finite torque) in the control code
    COMM_LOST = "comm_lost"
    HARDWARE_ERROR = "hardware_error"
    WATCHDOG = "watchdog"
    TORQUE_SWITCHED_OFF = "torque_switched_off"  # Torque Enable read 0 while armed: another client on the bus
    LIMIT = "limit"
    INFEASIBLE = "infeasible"
    SETUP_ERROR = "setup_error"  # connect / configure failed (no servo, wrong port, ...)
    RECORDING_ERROR = "recording_error"  # --record could not be written (disk full): stopped, not lost

    @property
    def exit_code(self) -> int:
        return _EXIT_CODES.get(self, 1)

    @property
    def is_fault(self) -> bool:
        return self.exit_code != 0


STOP_UNCONFIRMED_EXIT = 4  # whatever the reason: the servo did not confirm torque off

_EXIT_CODES = {
    ExitReason.COMPLETED: 0,
    ExitReason.MISSED_TARGET: 3,
    ExitReason.DURATION: 0,
    ExitReason.INTERRUPTED: 130,
    ExitReason.TERMINATED: 143,
    ExitReason.INFEASIBLE: 2,
    ExitReason.SETUP_ERROR: 2,
}


class StopRun(Exception):
    """Raised anywhere in a run to go to the supervisor's safe stop with a reason."""

    def __init__(self, reason: ExitReason, detail: str) -> None:
        self.reason = reason
        self.detail = detail
        super().__init__(f"{reason.value}: {detail}")


# The one table: a driver fault while armed -> the reason. First match wins (subclasses first).
ARMED_FAULTS: tuple[tuple[type[BaseException], ExitReason], ...] = (
    (WatchdogTripped, ExitReason.WATCHDOG),
    (TorqueSwitchedOff, ExitReason.TORQUE_SWITCHED_OFF),
    (HardwareError, ExitReason.HARDWARE_ERROR),
    (ServoReset, ExitReason.HARDWARE_ERROR),  # the servo rebooted or browned out while armed
    (PortError, ExitReason.COMM_LOST),
    (CommError, ExitReason.COMM_LOST),
    (DriverError, ExitReason.HARDWARE_ERROR),
)

# Before torque is on, anything the user can fix at the bench is a set-up error (exit 2).
SETUP_FAULTS: tuple[tuple[type[BaseException], ExitReason], ...] = (
    (ServoNotFound, ExitReason.SETUP_ERROR),
    (BenchError, ExitReason.SETUP_ERROR),
    (UserError, ExitReason.SETUP_ERROR),
    (DriverError, ExitReason.SETUP_ERROR),
)


def classify(exc: BaseException, armed: bool) -> tuple[ExitReason, str]:
    """The reason and detail for an exception that ended a run (the table above, then control error)."""
    if isinstance(exc, StopRun):
        return exc.reason, exc.detail
    if isinstance(exc, KeyboardInterrupt):
        return ExitReason.INTERRUPTED, "KeyboardInterrupt"
    if isinstance(exc, RecordingError):
        return ExitReason.RECORDING_ERROR, str(exc)
    for kind, reason in ARMED_FAULTS if armed else SETUP_FAULTS:
        if isinstance(exc, kind):
            return reason, str(exc)
    if isinstance(exc, UserError):
        return ExitReason.CONTROL_ERROR, str(exc)
    return ExitReason.CONTROL_ERROR, f"{type(exc).__name__}: {exc}"


class ProcessOutcome:
    """The one exit-code rule of a `tbg-hil` process, whatever it ran (runs, a comparison, identify) and
    whatever failed afterwards (a closed stdout, a hung-up terminal):

    1. 4 when any servo this process switched torque on was not confirmed off by its safe stop;
    2. else the signal's code (130 SIGINT, 143 SIGTERM/SIGHUP/SIGQUIT) once a stop was requested;
    3. else the command's own code.

    A stop request is latched for the rest of the process (`stop_requested`): no later run arms. Only a
    session opened by `begin()` (the CLI's `main`) latches, so that an embedding caller (or a test) that
    runs experiments directly is not affected by a signal of an earlier run. `seal()` freezes the code
    once the final output has been written: a signal after that changes nothing (there is nothing left
    to stop), so the printed `exit_code` is the process's.
    """

    def __init__(self) -> None:
        self._reset(active=False)

    def _reset(self, active: bool) -> None:
        self.active = active
        self.sealed = False
        self.signal_name = ""
        self.signal_code = 0
        self.unconfirmed: list[str] = []
        self.run_code = 0  # the first non-zero code of a run (for a command whose output was cut short)

    def begin(self) -> None:
        self._reset(active=True)

    def end(self) -> None:
        self.active = False

    def seal(self) -> None:
        self.sealed = True

    @property
    def stop_requested(self) -> bool:
        return self.active and bool(self.signal_name)

    def note_signal(self, name: str, interrupt: bool) -> None:
        """A stop request by signal (the first one names it)."""
        if not self.active or self.sealed or self.signal_name:
            return
        self.signal_name = name
        self.signal_code = (ExitReason.INTERRUPTED if interrupt else ExitReason.TERMINATED).exit_code

    def note_stop(self, torque_sent: bool, confirmed: bool, detail: str) -> None:
        """A safe stop's result; its confirmation matters only if this process sent Torque Enable 1."""
        if self.active and torque_sent and not confirmed:
            self.unconfirmed.append(detail)

    def note_run(self, code: int) -> None:
        if self.active and not self.run_code:
            self.run_code = code

    def exit_code(self, command_code: int) -> int:
        if self.unconfirmed:
            return STOP_UNCONFIRMED_EXIT
        if self.signal_code:
            return self.signal_code
        return command_code


PROCESS = ProcessOutcome()
