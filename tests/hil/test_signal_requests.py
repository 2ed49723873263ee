"""hil/runtime/signals.py with real signals delivered to this process (main thread): each of the four signals
is a stop request with its own name and reason, the request outlives the run for the rest of a `tbg-hil`
process (PROCESS), a guard outside the main thread installs nothing, and the process handlers raise only
before a safe stop has begun.

What a user relies on, written here: Ctrl-C (SIGINT) is "interrupted" (exit 130), SIGTERM, SIGHUP and
SIGQUIT "terminated" (exit 143); a run started after a signal does not arm ("received SIGTERM earlier in
this process: not started"); once a stop has begun no signal interrupts anything."""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Iterator

import pytest

from hil.runtime import signals
from hil.runtime.outcome import PROCESS, ExitReason
from hil.runtime.signals import SignalGuard, StopRun, ignore_after_stop, install_process_handlers

FOUR = ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT")


@pytest.fixture(autouse=True)
def fresh_process() -> Iterator[None]:
    """A `tbg-hil` process session (PROCESS.begin(), as the CLI's main), with this process's handlers and
    the stop-begun latch put back afterwards."""
    saved = {name: signal.getsignal(getattr(signal, name)) for name in FOUR}
    begun = signals._STOP_BEGUN.is_set()
    signals._STOP_BEGUN.clear()
    PROCESS.begin()
    try:
        yield
    finally:
        PROCESS.end()
        PROCESS.begin()
        PROCESS.end()
        for name, old in saved.items():
            signal.signal(getattr(signal, name), old)
        if begun:
            signals._STOP_BEGUN.set()
        else:
            signals._STOP_BEGUN.clear()


@pytest.mark.parametrize(
    ("name", "reason"),
    [("SIGINT", ExitReason.INTERRUPTED), ("SIGTERM", ExitReason.TERMINATED),
     ("SIGHUP", ExitReason.TERMINATED), ("SIGQUIT", ExitReason.TERMINATED)],
)  # fmt: skip
def test_each_signal_is_a_stop_request_named_in_the_stop(name: str, reason: ExitReason) -> None:
    guard = SignalGuard()
    with guard.installed():
        guard.check()  # nothing asked yet
        os.kill(os.getpid(), getattr(signal, name))
        assert (guard.reason, guard.signal_name, guard.inherited) == (reason, name, False)
        with pytest.raises(StopRun) as info:
            guard.check()
    assert info.value.reason is reason and info.value.detail == f"received {name}"
    assert PROCESS.stop_requested and PROCESS.signal_name == name
    assert PROCESS.exit_code(0) == (130 if name == "SIGINT" else 143)


def test_a_second_signal_keeps_the_first_ones_name() -> None:
    guard = SignalGuard()
    with guard.installed():
        os.kill(os.getpid(), signal.SIGHUP)
        os.kill(os.getpid(), signal.SIGTERM)
    assert guard.signal_name == "SIGHUP" and PROCESS.signal_name == "SIGHUP"


def test_a_run_after_a_signal_of_this_process_is_not_started() -> None:
    first = SignalGuard()
    with first.installed():
        os.kill(os.getpid(), signal.SIGTERM)
    later = SignalGuard()
    with later.installed():
        assert later.inherited and later.reason is ExitReason.TERMINATED and later.signal_name == "SIGTERM"
        with pytest.raises(StopRun) as info:
            later.check()
    assert info.value.detail == "received SIGTERM earlier in this process: not started"
    again = SignalGuard()  # after a Ctrl-C: the next run is "interrupted", named SIGINT
    PROCESS.begin()
    PROCESS.note_signal("SIGINT", True)
    with again.installed():
        assert again.reason is ExitReason.INTERRUPTED and again.signal_name == "SIGINT" and again.inherited


def test_outside_a_tbg_hil_session_an_earlier_signal_does_not_stop_a_run() -> None:
    PROCESS.end()  # an embedding caller: no session
    first = SignalGuard()
    with first.installed():
        os.kill(os.getpid(), signal.SIGTERM)
    later = SignalGuard()
    with later.installed():
        later.check()
        assert later.reason is None and not later.inherited


def test_the_guard_restores_every_handler_it_replaced() -> None:
    mine = {name: signal.getsignal(getattr(signal, name)) for name in FOUR}
    guard = SignalGuard()
    with guard.installed():
        for name in FOUR:
            assert signal.getsignal(getattr(signal, name)) == guard._handler
    assert {name: signal.getsignal(getattr(signal, name)) for name in FOUR} == mine


def test_outside_the_main_thread_nothing_is_installed() -> None:
    before = signal.getsignal(signal.SIGTERM)
    seen: list[object] = []

    def body() -> None:
        guard = SignalGuard()
        with guard.installed() as g:
            seen.append(g is guard)
            seen.append(signal.getsignal(signal.SIGTERM))
        install_process_handlers()  # a no-op off the main thread
        seen.append(signal.getsignal(signal.SIGTERM))

    t = threading.Thread(target=body)
    t.start()
    t.join()
    assert seen == [True, before, before]


def test_inside_the_safe_stop_every_signal_is_deferred() -> None:
    guard = SignalGuard()
    with guard.installed():
        with guard.deferred_section():
            for name in FOUR:
                os.kill(os.getpid(), getattr(signal, name))
        assert guard.deferred == list(FOUR) and guard.reason is None
    assert PROCESS.signal_name == "SIGINT"  # still latched for the process


def test_process_handlers_raise_before_a_stop_and_only_latch_after_it() -> None:
    install_process_handlers()
    with pytest.raises(KeyboardInterrupt):
        os.kill(os.getpid(), signal.SIGINT)
    for name in ("SIGTERM", "SIGHUP", "SIGQUIT"):
        with pytest.raises(SystemExit) as info:
            os.kill(os.getpid(), getattr(signal, name))
        assert info.value.code == 143
    assert PROCESS.signal_name == "SIGINT"  # the first one names the request
    PROCESS.begin()
    guard = SignalGuard()
    with guard.installed(), guard.deferred_section():
        pass  # a run's safe stop began: from now on signals only latch
    for name in FOUR:
        os.kill(os.getpid(), getattr(signal, name))  # nothing raised
    assert PROCESS.signal_name == "SIGINT" and PROCESS.exit_code(0) == 130
    ignore_after_stop()
    assert all(signal.getsignal(getattr(signal, name)) is signal.SIG_IGN for name in FOUR)


def test_ignoring_is_only_after_a_stop_began() -> None:
    install_process_handlers()
    ignore_after_stop()
    assert signal.getsignal(signal.SIGTERM) is not signal.SIG_IGN


@pytest.mark.parametrize(("name", "code"), [("SIGINT", 130), ("SIGTERM", 143)])
def test_after_a_stop_began_the_first_signal_still_sets_its_own_exit_code(name: str, code: int) -> None:
    install_process_handlers()
    guard = SignalGuard()
    with guard.installed(), guard.deferred_section():
        pass  # a run's safe stop began (no signal yet)
    PROCESS.begin()  # the next command of the process
    os.kill(os.getpid(), getattr(signal, name))  # latched, not raised
    assert PROCESS.signal_name == name and PROCESS.exit_code(0) == code


@pytest.mark.parametrize(
    ("name", "escape", "code"), [("SIGINT", KeyboardInterrupt, 130), ("SIGTERM", SystemExit, 143)]
)
def test_before_a_stop_the_signal_that_escapes_sets_its_own_exit_code(
    name: str, escape: type[BaseException], code: int
) -> None:
    """Outside a run (no stop begun yet) the process handler raises, and the process still exits with the
    signal's own code: Ctrl-C 130 (128 + SIGINT's 2), SIGTERM 143 (128 + 15), whatever else failed."""
    install_process_handlers()
    with pytest.raises(escape):
        os.kill(os.getpid(), getattr(signal, name))
    assert PROCESS.signal_name == name and PROCESS.exit_code(0) == code
    assert PROCESS.exit_code(1) == code  # a failed command does not hide the signal
