"""Real time that the emulator cannot keep up with: a bounded catch-up, and the lag it leaves.

The emulator integrates lazily: a packet brings the physics from its last time to the packet's arrival.
When integrating costs more host time than the time it covers (a 4-joint chain at 1 kHz on a loaded
2-core machine), every transaction finds a longer gap than the last and takes longer still: the host's
cycles grow without bound, and a stop request (SIGTERM, Ctrl-C), which the host's loop polls between
transactions, waited 89 s for the OMX at load 10 (issue 27), its safe stop's packets each waiting on the
backlog too. A real servo never falls behind; an emulator that cannot keep up must drop behind and say so.

`LaggingClock` is the emulator's time: the host's clock minus `lag`. An `EmulatedBus` on one catches up
in chunks of `chunk` [s of emulated time] and, once a catch-up has taken `budget` [s of host time], stops
where it is: the rest of the gap is added to `lag` (the emulated world ran slower than the clock there)
and counted in `cut_short`. A bus call then costs at most about `budget` plus one chunk's integration,
whatever the backlog. A catch-up shorter than one chunk is never cut, so a bus that keeps up is exactly
the unbounded one. `packet_budget` (default `budget`) bounds the catch-up of a received packet apart from
an idle tick's (`EmulatedBus.tick`): over a pty the client's reply timeout (a few ms) runs while its packet
is caught up to, so a packet there integrates one chunk at most and the idle ticks do the rest.

An idle tick also pays the lag back (`EmulatedBus.tick(recover=True)`): within the same budget it
integrates past its own time towards the host's, and what it reaches is taken off `lag` (`recover`), the
emulated time jumping forward by it. The servos then have run through the skipped stretch with the
commands they held, as real ones would have; what the lag cost the client is replies from up to `lag`
earlier while it lasted, not a world that stays behind. Without that, a cheap plant (one MX-28: 0.14 ms
of CPU per emulated ms) on a quiet VM whose scheduler held the emulator for a few ms now and then
dropped 0.1-0.3 s in a 2.5 s run, and the pendulum lagged the TBG reference its client was tracking
by as much (a 2 s move then settled at 2.26 s). A plant costlier than real time has no budget left
over and drops behind as before.
"""

from __future__ import annotations

from sim_backend.clock import Clock

__all__ = ["CATCH_UP_BUDGET_S", "CATCH_UP_CHUNK_S", "LaggingClock"]

CATCH_UP_BUDGET_S = 0.02  # [s] host time one bus call may spend catching up (a 1 kHz host's 20 cycles)
CATCH_UP_CHUNK_S = 0.005  # [s] emulated time integrated between two looks at the host's clock


class LaggingClock:
    """The emulator's clock: `host.now() - lag` (module docstring)."""

    def __init__(
        self,
        host: Clock,
        budget: float = CATCH_UP_BUDGET_S,
        chunk: float = CATCH_UP_CHUNK_S,
        packet_budget: float | None = None,
    ) -> None:
        if not (budget > 0.0 and chunk > 0.0):
            raise ValueError(f"budget and chunk must be > 0, got {budget!r}, {chunk!r}")
        if packet_budget is not None and not packet_budget >= 0.0:
            raise ValueError(f"packet_budget must be >= 0 (or None: budget), got {packet_budget!r}")
        self.host = host
        self.budget = float(budget)
        self.chunk = float(chunk)
        # a packet's catch-up (None: `budget`); a client's reply timeout runs meanwhile, an idle tick's not
        self.packet_budget = self.budget if packet_budget is None else float(packet_budget)
        self.lag = 0.0  # [s] how far the emulated time is behind the host's
        self.cut_short = 0  # catch-ups stopped at the budget
        self.armed_lag = 0.0  # [s] the part of `lag` dropped while a servo had torque on
        self.armed_cut_short = 0
        self.dropped = 0.0  # [s] every catch-up's drop, before any recovery (`lag` is what is left)
        self.recovered = 0.0  # [s] paid back by idle ticks
        self.peak_lag = 0.0  # [s] the largest `lag` yet
        self._mark = (0.0, 0)

    def mark(self) -> None:
        """Count `since_mark` from here (a client connects: the idle time before it is not its lag)."""
        self._mark = (self.armed_lag, self.armed_cut_short)

    @property
    def since_mark(self) -> tuple[float, int]:
        """(lag [s], catch-ups cut short) while a servo had torque on, since the last `mark()`: the lag that
        changed what a client drove (a resting, unpowered arm is the same a little later)."""
        return self.armed_lag - self._mark[0], self.armed_cut_short - self._mark[1]

    def now(self) -> float:
        return self.host.now() - self.lag

    def drop(self, dt: float, armed: bool = True) -> None:
        """The emulated world skips `dt` of the host's time (a catch-up cut short); `armed`: while a servo
        had torque on."""
        self.lag += dt
        self.dropped += dt
        self.peak_lag = max(self.peak_lag, self.lag)
        self.cut_short += 1
        if armed:
            self.armed_lag += dt
            self.armed_cut_short += 1

    def recover(self, dt: float) -> None:
        """The emulated world has been brought `dt` past `now()` (at most `lag`): the lag shrinks by it."""
        dt = min(max(dt, 0.0), self.lag)
        self.lag -= dt
        self.recovered += dt
