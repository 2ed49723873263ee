"""Signals during a run: SIGINT, SIGTERM, SIGHUP and SIGQUIT become a stop request the loop polls.

A handler never interrupts a bus transaction half-way (that would leave the SDK's port "busy" and the
safe stop unable to write): it only sets a flag, and the loop sees it within one period. A second Ctrl-C
while the loop runs raises KeyboardInterrupt (the user insists: a loop stuck in a read is escaped), but
once the safe stop has begun every signal is deferred: nothing can interrupt it.

Every signal is also a stop request for the rest of the process (hil.runtime.outcome.PROCESS): a run that
would start after it (the Fig. 4 comparison, identify's next leg) does not arm, and the process exits with
the signal's code.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType
from typing import Any

from hil.runtime.outcome import PROCESS, ExitReason, StopRun

_NAMES = {signal.SIGINT: "SIGINT", signal.SIGTERM: "SIGTERM"}
for _name in ("SIGHUP", "SIGQUIT"):  # POSIX only
    if hasattr(signal, _name):
        _NAMES[getattr(signal, _name)] = _name


class SignalGuard:
    """Stop requests from signals (installed only from the main thread)."""

    def __init__(self) -> None:
        self.reason: ExitReason | None = None
        self.signal_name = ""
        self.deferred: list[str] = []  # signals that arrived during the safe stop
        self.stopping = False
        self.inherited = False  # the request came before this guard (an earlier run of the process)
        self._old: dict[int, Any] = {}

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        name = _NAMES[signum]  # installed for the signals of _NAMES only
        PROCESS.note_signal(name, signum == signal.SIGINT)
        if self.stopping:
            self.deferred.append(name)
            return
        if signum == signal.SIGINT and self.reason is ExitReason.INTERRUPTED:
            raise KeyboardInterrupt  # a second Ctrl-C before the stop: escape a stuck loop
        if self.reason is None:
            self.reason = ExitReason.INTERRUPTED if signum == signal.SIGINT else ExitReason.TERMINATED
            self.signal_name = name

    @contextlib.contextmanager
    def installed(self) -> Iterator[SignalGuard]:
        if threading.current_thread() is not threading.main_thread():
            yield self
            return
        if PROCESS.stop_requested and self.reason is None:  # an earlier signal of this process
            self.reason = ExitReason.INTERRUPTED if PROCESS.signal_name == "SIGINT" else ExitReason.TERMINATED
            self.signal_name = PROCESS.signal_name
            self.inherited = True
        for sig in _NAMES:
            self._old[sig] = signal.signal(sig, self._handler)
        try:
            yield self
        finally:
            for sig, old in self._old.items():
                signal.signal(sig, old)
            self._old.clear()

    def check(self) -> None:
        """StopRun if a stop was requested."""
        if self.reason is not None:
            when = " earlier in this process: not started" if self.inherited else ""
            raise StopRun(self.reason, f"received {self.signal_name}{when}")

    @contextlib.contextmanager
    def deferred_section(self) -> Iterator[None]:
        """Signals that arrive inside are recorded, never raised (the safe stop runs inside)."""
        self.stopping = True
        _STOP_BEGUN.set()
        yield


_STOP_BEGUN = threading.Event()  # a safe stop has begun in this process


def _process_handler(signum: int, frame: FrameType | None) -> None:
    PROCESS.note_signal(_NAMES[signum], signum == signal.SIGINT)  # installed for _NAMES only
    if _STOP_BEGUN.is_set():
        # A run's stop is done or under way: never raise into the printing or into the next run's set-up;
        # the request is latched instead, so that no later run arms and the exit code is the signal's.
        return
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise SystemExit(_EXIT_TERMINATED)


_EXIT_TERMINATED = ExitReason.TERMINATED.exit_code


def install_process_handlers() -> None:
    """For the `tbg-hil` process itself (not for a caller that embeds it): outside a run, SIGINT raises
    KeyboardInterrupt and SIGTERM, SIGHUP, SIGQUIT exit 143, as before; once a run's safe stop has begun,
    all four only latch a stop request (PROCESS) for the rest of the process: a Ctrl-C that arrives after
    the run restored these handlers (while the summary is printed, or the next run is being built) cannot
    kill the process by signal, and no later run arms. A run installs its own SignalGuard over these."""
    if threading.current_thread() is not threading.main_thread():
        return
    for sig in _NAMES:
        signal.signal(sig, _process_handler)


def ignore_after_stop() -> None:
    """For the `tbg-hil` process, as it exits: once a run's stop has begun, ignore the four signals
    (SIG_IGN, which, unlike a Python handler, the interpreter keeps while it shuts down): a Ctrl-C then
    cannot turn the exit code into death by SIGINT."""
    if _STOP_BEGUN.is_set() and threading.current_thread() is threading.main_thread():
        for sig in _NAMES:
            signal.signal(sig, signal.SIG_IGN)
