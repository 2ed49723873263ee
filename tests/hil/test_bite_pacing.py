"""hil/runtime/pacing.py, what the mutation run of issue 28 found untested: the stall up to the loop's end
(TimingLog.t_end) and the bus time inside it, an empty or one-row log, the log phase's own 99th percentile,
an overrun on a grid that does not start at 0, overruns adding up, a rate below 1 Hz, and SCHED_FIFO
(what it replaced, what it set, its note when refused). Every expected value is worked out here by hand."""

from __future__ import annotations

import errno
import math
import os
import sys
from collections.abc import Iterator

import pytest

from hil.clock import VirtualClock
from hil.runtime import pacing
from hil.runtime.pacing import Pacer, TimingLog, fifo_priority

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="SCHED_FIFO is Linux's")


def test_a_stall_after_the_last_cycle_counts_up_to_the_loops_end_with_that_cycles_bus_time() -> None:
    """A process stopped (SIGSTOP, a VM pause) after its last cycle began: the stall runs to t_end."""
    log = TimingLog(capacity=10)
    # start, read, compute, write, log [s]: each column distinct so that a wrong column shows
    log.record(0.000, 1e-5, 2e-5, 3e-5, 4e-5)
    log.record(0.001, 5e-5, 6e-5, 7e-5, 8e-5)
    log.record(0.002, 9e-5, 10e-5, 11e-5, 12e-5)
    log.t_end = 0.250  # the clock when the loop ended: 248 ms after the last start
    gap, at, io = log.stall()
    assert gap == pytest.approx(0.248, abs=1e-12)
    assert at == pytest.approx(0.002, abs=1e-12)
    assert io == pytest.approx(9e-5 + 11e-5, abs=1e-15)  # that cycle's read + write
    s = log.stats(0.001, 0, 0.0)
    assert s.stall_max_ms == pytest.approx(248.0, abs=1e-9) and s.stall_at_s == pytest.approx(0.002)


def test_a_single_cycle_stalls_until_the_end_and_an_end_before_it_is_no_stall() -> None:
    log = TimingLog(capacity=10)
    log.record(1.0, 2e-5, 0.0, 3e-5, 0.0)
    gap, at, io = log.stall()  # no end known: one start is no gap at all
    assert gap == 0.0 and math.isnan(at) and io == 0.0
    log.t_end = 1.5
    assert log.stall() == pytest.approx((0.5, 1.0, 5e-5))
    log.t_end = 0.9  # a clock read before the last start (never later than it): no negative stall
    assert log.stall() == pytest.approx((0.0, 1.0, 5e-5))


def test_an_empty_log_has_no_stall_no_rows_and_four_phase_columns() -> None:
    log = TimingLog(capacity=10)
    log.t_end = 3.0
    gap, at, io = log.stall()
    assert gap == 0.0 and math.isnan(at) and io == 0.0
    assert log.start.shape == (0,) and log.phases.shape == (0, 4) and log.periods().shape == (0,)
    assert log.stats(0.001, 0, 0.0).stall_max_ms == 0.0


def test_the_log_phase_p99_is_its_own_percentile_not_its_maximum() -> None:
    log = TimingLog(capacity=200)
    for k in range(100):  # log phase 1..100 us; the others constant
        log.record(0.001 * k, 1e-5, 1e-5, 1e-5, (k + 1) * 1e-6)
    # linear interpolation (numpy's default): position 0.99 * 99 = 98.01 between 99 and 100 us
    assert log.stats(0.001, 0, 0.0).log_p99_us == pytest.approx(99.01, abs=1e-9)


def test_an_overrun_on_a_grid_that_starts_at_5_s_lands_on_its_next_future_deadline() -> None:
    clock = VirtualClock(5.0)
    pacer = Pacer(clock, 100.0)  # T = 10 ms
    pacer.start(5.0)
    clock.advance(0.0345)  # 34.5 ms of work: deadlines 5.01, 5.02, 5.03 passed
    assert pacer.wait() == pytest.approx(5.04) and clock.now() == pytest.approx(5.04)
    assert (pacer.k, pacer.overruns) == (4, 3)  # 5.01, 5.02 and 5.03 skipped
    clock.advance(0.0251)  # from 5.04: 5.05 and 5.06 passed, 5.07 next
    assert pacer.wait() == pytest.approx(5.07)
    assert (pacer.k, pacer.overruns) == (7, 5)  # 5.05 and 5.06 skipped: the count adds up


def test_a_rate_below_1_hz_is_a_valid_rate() -> None:
    pacer = Pacer(VirtualClock(), 0.5)
    assert pacer.period == 2.0
    pacer.start(0.0)
    assert pacer.wait() == 2.0


@pytest.fixture
def normal_policy() -> Iterator[tuple[int, int]]:
    """This process's scheduling policy and priority, put back afterwards whatever the test set."""
    if not hasattr(os, "sched_setscheduler"):
        pytest.skip("no sched_setscheduler on this platform")
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        yield policy, param.sched_priority
    finally:
        os.sched_setscheduler(0, policy, param)


@linux_only
def test_sched_fifo_is_set_on_this_process_and_the_policy_it_replaced_is_returned(
    normal_policy: tuple[int, int],
) -> None:
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        os.sched_setscheduler(0, normal_policy[0], os.sched_param(normal_policy[1]))
    except PermissionError:
        pytest.skip("SCHED_FIFO needs CAP_SYS_NICE or an rtprio limit here")
    old, note = fifo_priority(7)
    assert note is None and old is not None
    assert (old[0], old[1].sched_priority) == normal_policy
    assert os.sched_getscheduler(0) == os.SCHED_FIFO and os.sched_getparam(0).sched_priority == 7
    # a second call replaces FIFO 7, not some other process's policy (pid 1's is not FIFO 7)
    old2, _ = fifo_priority(9)
    assert old2 is not None and (old2[0], old2[1].sched_priority) == (os.SCHED_FIFO, 7)
    assert os.sched_getparam(0).sched_priority == 9


@linux_only
def test_a_refused_sched_fifo_says_why_in_the_systems_words_and_changes_nothing(
    normal_policy: tuple[int, int],
) -> None:
    old, note = fifo_priority(1000)  # outside SCHED_FIFO's 1..99: refused (EINVAL) with or without rights
    assert old is None
    assert note == f"SCHED_FIFO not permitted ({os.strerror(errno.EINVAL)}); running at normal priority"
    assert (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) == normal_policy


def test_without_sched_fifo_on_the_platform_the_note_says_so(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delattr(pacing.os, "sched_setscheduler", raising=False)  # macOS and Windows have none
    assert fifo_priority(60) == (None, "SCHED_FIFO not available on this platform")
