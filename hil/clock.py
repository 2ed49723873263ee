"""The clock seam shared by the loop and the emulator.

The loop paces itself with `sleep_until`; the emulator's physics integrates up to `now()`
whenever a packet arrives. Real time and virtual (lock-step) time are therefore one code path:
only the clock object differs.
"""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    """Monotonic seconds since an arbitrary origin."""

    def now(self) -> float: ...

    def sleep_until(self, t: float) -> None: ...


class RealClock:
    """perf_counter time; sleeps coarsely, then spins for the last `spin_s` seconds.

    `time.sleep` overshoots: on this project's 2-core VM a 500 us sleep came back 111 us late at the
    median and 597 us late at p99. Spinning the last 500 us keeps a 1 kHz loop on its deadlines at the
    cost of about half a core (bench_loop: p99 period 1655 us with 500 us, 2399 us with 200 us).
    """

    def __init__(self, spin_s: float = 500e-6) -> None:
        self._t0 = time.perf_counter()
        self.spin_s = spin_s

    def now(self) -> float:
        return time.perf_counter() - self._t0

    def sleep_until(self, t: float) -> None:
        remaining = t - self.now()
        if remaining > self.spin_s:
            time.sleep(remaining - self.spin_s)
        while self.now() < t:
            pass


class VirtualClock:
    """Virtual time for tests and `--virtual-time`: `sleep_until` jumps, nothing waits."""

    def __init__(self, t0: float = 0.0) -> None:
        self._t = float(t0)

    def now(self) -> float:
        return self._t

    def sleep_until(self, t: float) -> None:
        if t > self._t:
            self._t = float(t)

    def advance(self, dt: float) -> None:
        if dt < 0:
            raise ValueError(f"VirtualClock.advance: dt must be >= 0, got {dt}")
        self._t += float(dt)
