"""hil/runtime/pacing.py against numbers written here: the deadline grid and its overrun count in virtual
time, and the timing log's rows, chunks, capacity and statistics (each percentile by the linear rule
written out: rank q/100 (n - 1) in the sorted values, interpolated), with each phase column distinct so a
column read for another shows."""

from __future__ import annotations

import gc
import itertools
import math

import numpy as np
import pytest

from hil.clock import VirtualClock
from hil.runtime.pacing import Pacer, TimingLog, realtime_hardening


def _pct(values: list[float], q: float) -> float:
    s = sorted(values)
    rank = q / 100 * (len(s) - 1)
    lo = math.floor(rank)
    hi = min(lo + 1, len(s) - 1)
    return s[lo] + (rank - lo) * (s[hi] - s[lo])


@pytest.mark.parametrize("rate", [0.0, -5.0])
def test_a_rate_that_is_not_positive_is_refused(rate: float) -> None:
    with pytest.raises(ValueError, match=rf"^rate_hz must be > 0, got {rate}$"):
        Pacer(VirtualClock(), rate)


def test_the_grid_starts_where_told_and_each_wait_lands_on_the_next_deadline() -> None:
    clock = VirtualClock(10.0)
    p = Pacer(clock, 250.0)  # 4 ms
    assert p.start() == 10.0 and p.t0 == 10.0  # default: now
    assert p.start(2.5) == 2.5 and (p.k, p.overruns) == (0, 0)
    clock2 = VirtualClock(2.5)
    p = Pacer(clock2, 250.0)
    p.start()
    for k in range(1, 6):
        clock2.advance(0.001)  # 1 ms of work
        assert p.wait() == pytest.approx(2.5 + 0.004 * k, abs=1e-12)
        assert clock2.now() == pytest.approx(2.5 + 0.004 * k, abs=1e-12)
    assert p.overruns == 0 and p.k == 5
    assert p.deadline(7) == pytest.approx(2.5 + 0.028, abs=1e-12)


@pytest.mark.parametrize(("work_ms", "skipped"), [(4.5, 1), (9.0, 2), (12.0, 3), (12.5, 3)])
def test_an_overrun_skips_every_passed_deadline_and_counts_them(work_ms: float, skipped: int) -> None:
    clock = VirtualClock(0.0)
    p = Pacer(clock, 250.0)
    p.start()
    clock.advance(work_ms * 1e-3)
    t = p.wait()
    # the first deadline after now: 4 ms grid, never one already passed (12 ms exactly: passed, so 16)
    want = (math.floor(work_ms / 4.0) + 1) * 4e-3
    assert t == pytest.approx(want, abs=1e-12) and p.k == round(want / 4e-3)
    assert p.overruns == skipped


def test_the_log_keeps_rows_in_order_across_chunks_and_counts_past_capacity() -> None:
    log = TimingLog(capacity=5, chunk=2)
    rows = [(0.001 * k, 1e-5 * k, 2e-5 * k, 3e-5 * k, 4e-5 * k) for k in range(8)]
    for r in rows:
        log.record(*r)
    assert log.n == 5
    assert log.start.tolist() == [r[0] for r in rows[:5]]
    assert log.phases.tolist() == [list(r[1:]) for r in rows[:5]]
    assert log.periods().tolist() == pytest.approx([0.001] * 4)
    assert log.stats(0.001, 0, 0.0).cycles == 8  # every cycle counted, only 5 kept
    assert TimingLog(capacity=0).capacity == 1


def test_the_stats_are_each_columns_own_percentiles() -> None:
    period = 0.001
    starts = [0.0, 0.001, 0.002, 0.0041, 0.0050, 0.0062]
    log = TimingLog(capacity=100, chunk=4)
    phases = []
    for k, t in enumerate(starts):
        ph = (10e-6 + k * 1e-6, 100e-6 + 3 * k * 1e-6, 50e-6 - k * 1e-6, 7e-6 * (k % 3))
        phases.append(ph)
        log.record(t, *ph)
    s = log.stats(period, overruns=3, t0=0.0)
    per = [(b - a) * 1e6 for a, b in itertools.pairwise(starts)]
    assert s.cycles == 6 and s.overruns == 3
    assert s.period_p50_us == pytest.approx(_pct(per, 50), rel=1e-9)
    assert s.period_p99_us == pytest.approx(_pct(per, 99), rel=1e-9)
    assert s.period_max_us == pytest.approx(max(per), rel=1e-9)
    assert s.period_err_p99_us == pytest.approx(_pct([abs(p - 1000.0) for p in per], 99), rel=1e-9)
    assert s.drift_s == pytest.approx(0.0062 - 0.006, abs=1e-12)  # the last start against its grid point
    for name, col in (("read_p99_us", 0), ("compute_p99_us", 1), ("write_p99_us", 2), ("log_p99_us", 3)):
        assert getattr(s, name) == pytest.approx(_pct([ph[col] * 1e6 for ph in phases], 99), rel=1e-9), name
    d = s.as_dict()
    assert set(d) == {
        "cycles", "overruns", "period_p50_us", "period_p99_us", "period_max_us", "period_err_p99_us",
        "drift_s", "read_p99_us", "compute_p99_us", "write_p99_us", "log_p99_us",
        "stall_max_ms", "stall_at_s",
    }  # fmt: skip
    assert d["period_max_us"] == s.period_max_us
    # the longest gap between cycle starts on the clock, and where it began (0.002 -> 0.0041 s)
    k = int(np.argmax(per))
    assert s.stall_max_ms == pytest.approx(per[k] / 1e3, rel=1e-9) and s.stall_at_s == pytest.approx(
        starts[k]
    )


def test_an_empty_log_has_zero_stats_and_a_late_start_drifts_negative() -> None:
    s = TimingLog(capacity=10).stats(0.001, 0, 0.0)
    assert (s.cycles, s.period_p50_us, s.period_max_us, s.drift_s, s.read_p99_us) == (0, 0.0, 0.0, 0.0, 0.0)
    log = TimingLog(capacity=10)
    log.record(1.0, 0, 0, 0, 0)
    log.record(1.0019, 0, 0, 0, 0)
    assert log.stats(0.001, 0, 1.0).drift_s == pytest.approx(-0.0001, abs=1e-12)  # nearest grid point 2 ms


def test_disabled_hardening_changes_nothing() -> None:
    was = gc.isenabled()
    with realtime_hardening(enable=False) as notes:
        assert notes == [] and gc.isenabled() == was
    assert gc.isenabled() == was
