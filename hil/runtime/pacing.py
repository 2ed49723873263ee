"""Fixed-rate pacing for the 1 kHz loop, timing statistics, and real-time hardening.

Pacing: absolute deadlines t_k = t0 + k T, so rounding and jitter never accumulate into drift.
Each wait goes through the injected `Clock` (`RealClock` sleeps, then spins the tail; `VirtualClock`
jumps, which also advances the emulator's physics in lock step).

Overrun policy: if the next deadline has already passed when the cycle's work is done, that
deadline is skipped and counted; the loop resumes on the first future deadline t0 + k T, never
"catches up" with a burst of back-to-back cycles (which would feed the servo stale, bunched commands).

Phase timing (read, compute, write, log) uses `time.perf_counter`: the real cost of the work, even
when the loop itself runs in virtual time.
"""

from __future__ import annotations

import contextlib
import gc
import math
import os
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from hil.clock import Clock


class Pacer:
    """Absolute-deadline pacing: `start()` once, then `wait()` at the end of every cycle."""

    def __init__(self, clock: Clock, rate_hz: float) -> None:
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        self.clock = clock
        self.period = 1.0 / rate_hz
        self.t0 = 0.0
        self.k = 0
        self.overruns = 0

    def start(self, t0: float | None = None) -> float:
        """Fix the deadline grid at t0 (default: now); returns t0, the deadline of cycle 0."""
        self.t0 = self.clock.now() if t0 is None else float(t0)
        self.k = 0
        self.overruns = 0
        return self.t0

    def deadline(self, k: int) -> float:
        return self.t0 + k * self.period

    def wait(self) -> float:
        """Sleep until the next deadline not yet passed; returns that deadline.

        A deadline already in the past is an overrun: skipped and counted.
        """
        k_next = self.k + 1
        now = self.clock.now()
        if now > self.deadline(k_next):
            k_due = math.ceil((now - self.t0) / self.period)
            if self.deadline(k_due) <= now:
                k_due += 1
            self.overruns += k_due - k_next
            k_next = k_due
        self.k = k_next
        t = self.deadline(k_next)
        self.clock.sleep_until(t)
        return t


@dataclass(frozen=True, slots=True)
class LoopStats:
    """Loop timing over a run: actual periods between cycle starts and per-phase costs [us].

    drift_s: the last cycle's start minus its ideal time t0 + k T (0 for a perfect loop).
    stall_max_ms, stall_at_s: the longest time on the clock in which no cycle started, up to the loop's
    end (a process stopped by SIGSTOP or a VM pause runs no cycle boundary: the clock still shows it),
    and the clock time it began (NaN without one).
    """

    cycles: int
    overruns: int
    period_p50_us: float
    period_p99_us: float
    period_max_us: float
    period_err_p99_us: float
    drift_s: float
    read_p99_us: float
    compute_p99_us: float
    write_p99_us: float
    log_p99_us: float
    stall_max_ms: float = 0.0
    stall_at_s: float = math.nan

    def as_dict(self) -> dict[str, float | int]:
        return {name: getattr(self, name) for name in self.__slots__}


class TimingLog:
    """Per-cycle timing in chunks of `chunk` rows (never preallocated from the run's limit: a long
    max_run_s costs nothing until it is used; a new chunk is one small allocation, not a copy)."""

    def __init__(self, capacity: int, chunk: int = 8192) -> None:
        self.capacity = max(int(capacity), 1)
        self.chunk = chunk
        self._chunks: list[np.ndarray] = []  # rows: start, read, compute, write, log [s]
        self._used = chunk
        self.n = 0
        self._dropped = 0
        self.t_end: float | None = None  # the clock when the loop ended (`stats` counts a final stall)

    def record(self, t_start: float, t_read: float, t_compute: float, t_write: float, t_log: float) -> None:
        if self.n >= self.capacity:
            self._dropped += 1
            return
        if self._used >= self.chunk:
            self._chunks.append(np.zeros((self.chunk, 5)))
            self._used = 0
        row = self._chunks[-1][self._used]
        row[0], row[1], row[2], row[3], row[4] = t_start, t_read, t_compute, t_write, t_log
        self._used += 1
        self.n += 1

    def _table(self) -> np.ndarray:
        if not self._chunks:
            return np.zeros((0, 5))
        return np.concatenate(self._chunks)[: self.n]

    @property
    def start(self) -> np.ndarray:
        return self._table()[:, 0]

    @property
    def phases(self) -> np.ndarray:
        return self._table()[:, 1:]

    def periods(self) -> np.ndarray:
        return np.diff(self.start)

    def stats(self, period: float, overruns: int, t0: float) -> LoopStats:
        n = self.n
        table = self._table()
        start = table[:, 0]
        per = np.diff(start)

        def pct(a: np.ndarray, q: float) -> float:
            return float(np.percentile(a, q) * 1e6) if a.size else 0.0

        ph = table[:, 1:]
        gap, at, _io = self.stall()
        drift = 0.0
        if n:
            k_last = round((start[n - 1] - t0) / period)
            drift = float(start[n - 1] - (t0 + k_last * period))
        return LoopStats(
            cycles=n + self._dropped,
            overruns=overruns,
            period_p50_us=pct(per, 50),
            period_p99_us=pct(per, 99),
            period_max_us=float(per.max() * 1e6) if per.size else 0.0,
            period_err_p99_us=pct(np.abs(per - period), 99),
            drift_s=drift,
            read_p99_us=pct(ph[:, 0], 99),
            compute_p99_us=pct(ph[:, 1], 99),
            write_p99_us=pct(ph[:, 2], 99),
            log_p99_us=pct(ph[:, 3], 99),
            stall_max_ms=gap * 1e3,
            stall_at_s=at,
        )

    def stall(self) -> tuple[float, float, float]:
        """The longest time on the clock without a cycle start, up to `t_end` [s]; the clock time it began
        (NaN without one); and of it, the time inside that cycle's bus read and write (perf_counter) [s]."""
        table = self._table()
        if not self.n:
            return 0.0, math.nan, 0.0
        start = table[:, 0]
        marks = start if self.t_end is None else np.append(start, max(self.t_end, start[-1]))
        gaps = np.diff(marks)
        if not gaps.size:
            return 0.0, math.nan, 0.0
        k = int(np.argmax(gaps))
        return float(gaps[k]), float(marks[k]), float(table[k, 1] + table[k, 3])


def fifo_priority(priority: int) -> tuple[tuple[int, os.sched_param] | None, str | None]:
    """SCHED_FIFO at `priority` for the calling thread (and the threads it starts afterwards).

    Returns the policy it replaced (None if unchanged) and a one-line note when it could not be applied
    (SCHED_FIFO needs CAP_SYS_NICE or an rtprio limit)."""
    if not hasattr(os, "sched_setscheduler"):
        return None, "SCHED_FIFO not available on this platform"
    try:
        old = (os.sched_getscheduler(0), os.sched_getparam(0))
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as exc:
        return None, f"SCHED_FIFO not permitted ({exc.strerror or exc}); running at normal priority"
    return old, None


@contextlib.contextmanager
def realtime_hardening(enable: bool = True, cpu: int = -1, priority: int = 50) -> Iterator[list[str]]:
    """SCHED_FIFO, CPU affinity and a frozen, disabled garbage collector for the duration.

    Yields a list of one-line notes on what could not be applied (e.g. SCHED_FIFO needs
    CAP_SYS_NICE or an rtprio limit); everything is restored on exit.
    """
    notes: list[str] = []
    if not enable:
        yield notes
        return
    old_policy, note = fifo_priority(priority)
    if note:
        notes.append(note)
    old_affinity: set[int] | None = None
    if hasattr(os, "sched_setaffinity"):
        try:
            cpus = sorted(os.sched_getaffinity(0))
            target = cpus[-1] if cpu < 0 else cpu
            old_affinity = set(cpus)
            os.sched_setaffinity(0, {target})
        except (PermissionError, OSError, ValueError) as exc:
            old_affinity = None
            notes.append(f"CPU affinity not applied ({exc})")
    gc_was_enabled = gc.isenabled()
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        yield notes
    finally:
        if gc_was_enabled:
            gc.enable()
        gc.unfreeze()
        if old_affinity is not None:
            with contextlib.suppress(OSError):
                os.sched_setaffinity(0, old_affinity)
        if old_policy is not None:
            with contextlib.suppress(OSError):
                os.sched_setscheduler(0, old_policy[0], old_policy[1])
