"""Serve an `EmulatedBus` on a pseudo-terminal, in real time, like a U2D2 with servos behind it.

The client opens the slave device (`/dev/pts/N`, printed by `tbg-hil emulate`) with any serial library.

Reading. A dedicated thread blocks in `read()` on the master and hands every chunk to the bus as soon as the
kernel wakes it, so no byte waits in the pty for the server's loop and the wire time of a packet is counted
from its arrival. What this cannot do is save a write that the client flushes at once (`tcflush(TCOFLUSH)`
right after `write()`, which on a U2D2 loses nothing because the bytes are already on the USB bus): on
Linux (checked on 6.18) the slave's TCOFLUSH discards the bytes still in the master's flip buffer, i.e. not
yet moved into the line discipline by the kernel's `flush_to_ldisc` worker; bytes the worker has moved
survive the flush whether or not the server has read them (write, wait 10 ms, flush: all there). The race
is between the client's next system call and a kernel worker being scheduled, and no reader in user space
can take the bytes before that worker has run. `benchmarks/bench_pty.py` prints how many of 200 such
writes arrive.

Writing. Each status packet becomes readable at its emulated wire time (`EmulatedBus` computes it: bytes at
the baud rate, Return Delay Time, adapter latency). The reader thread answers a reply that is due within
`SPIN_S` itself, spinning to the moment; the serving loop waits for later replies (and ticks the physics
while idle) and likewise sleeps only until `SPIN_S` before a deadline, then spins, so no timer overshoot
delays a reply. A lock serialises every use of the bus between the two threads.

Falling behind: on a `sim_backend.catchup.LaggingClock` (what `tbg-hil emulate` builds) a packet's or an
idle tick's catch-up is bounded, so a plant costlier than real time drops behind the clock (`clock.lag`)
instead of making every reply wait on the backlog; a client's torque-off packet is then answered within
an idle tick's budget and two chunks (`CATCH_UP_*`, sized for a pty client's reply timeout). `on_bytes`
keeps a chunk's arrival stamp consistent with a lag that grew while the chunk waited for the lock.

Baud detection: a pty carries no bit timing, but the client's `tcsetattr` lands in the slave's termios,
which the server reads on every chunk it receives. The server keeps its own slave descriptor open (so the
master never sees EIO between clients) and asks the kernel with `TCGETS2`, which also reports non-standard
rates set through BOTHER (pyserial does that for 4.5 Mbps); `tcgetattr` is the fallback for the standard
rates. A client whose speed differs from the servos' Baud Rate gets no valid reply, as on a real bus, and
neither does a client that changed its speed after a request: a reply sent at the old rate is delivered
garbled (sim_backend.outbox), as a UART at the new rate would receive it.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import struct
import sys
import termios
import threading
import tty
from collections.abc import Callable
from pathlib import Path

from sim_backend.realtime import SPIN_S, wait_until
from sim_backend.transport import EmulatedBus

_TCGETS2 = 0x802C542A  # _IOR('T', 0x2A, struct termios2), Linux
_BOTHER = 0o010000
_CBAUD = 0o010017
IDLE_TICK_S = 0.001  # physics catch-up period while no reply is pending
# The least wait between two idle ticks, however far behind: at SCHED_FIFO a serving loop that never waits
# takes its whole core, and the kernel's real-time throttling (sched_rt_runtime_us, 0.95 s of every 1 s)
# then stops it, and the pty reader with it, for tens of ms at a time. At most 1 ms of budget per tick,
# this keeps the loop at about 90 % of a core.
IDLE_GAP_S = 1e-4
# The bounded catch-up on a pty (a LaggingClock's budgets [s of host time] and chunk [s of emulated time]).
# The client times a reply out a few ms after its packet (wire time + 2 x 1 ms latency + 1.5 ms margin for
# the driver on a pty), so a packet may wait for one idle chunk (an idle tick yields to a packet waiting for
# the bus between chunks, `EmulatedBus.yield_to`) and then spend CATCH_UP_PACKET_BUDGET_S plus a chunk on
# its own, and is answered at the time reached. A chunk is 1 ms emulated: 0.4-0.6 ms of CPU for the armed
# 4-joint OMX chain with its play. Every chunk's end costs each servo an update (its present registers, its
# checks) and the plant a split grid step: at 0.25 ms chunks that was as much again as the physics (1.1 ms
# of CPU per emulated ms of the OMX against 0.6 ms at 1 ms chunks). A server that keeps up integrates an
# idle period (1 ms) in one chunk and is never cut. In process, where no timeout runs during the catch-up,
# sim_backend.catchup's 20 ms / 5 ms apply.
CATCH_UP_BUDGET_S = 0.001
CATCH_UP_CHUNK_S = 0.001
CATCH_UP_PACKET_BUDGET_S = 0.0005
# CPython hands the GIL over only every switch interval (5 ms by default): far too late for a reader that
# must take bytes within tens of microseconds while the other thread integrates physics.
SWITCH_INTERVAL_S = 50e-6

_SPEEDS = {
    getattr(termios, f"B{b}"): b
    for b in (
        9600,
        19200,
        38400,
        57600,
        115200,
        230400,
        460800,
        500000,
        576000,
        921600,
        1000000,
        1152000,
        1500000,
        2000000,
        2500000,
        3000000,
        3500000,
        4000000,
    )
    if hasattr(termios, f"B{b}")
}


def tty_baud(fd: int) -> int:
    """The output speed in bit/s that the tty behind `fd` is set to (0 if unknown)."""
    try:
        buf = fcntl.ioctl(fd, _TCGETS2, bytes(44))
        cflag = struct.unpack_from("I", buf, 8)[0]
        ospeed = struct.unpack_from("I", buf, 40)[0]
        if (cflag & _CBAUD) == _BOTHER or ospeed:
            return int(ospeed)
    except OSError:
        pass
    try:
        speed = termios.tcgetattr(fd)[5]
    except termios.error:
        return 0
    # Linux encodes speeds as B* codes; BSD and macOS store the rate itself (B57600 == 57600), so a value
    # that is no code is taken as bit/s
    return _SPEEDS.get(speed, speed if speed >= 50 else 0)


class PtyServer:
    """A pty pair whose master side is the bus. `serve(stop)` runs until `stop()` returns True."""

    def __init__(self, bus: EmulatedBus, link: str | None = None) -> None:
        self.bus = bus
        self.master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.path = os.ttyname(self._slave)
        self.link: Path | None = None
        self._lock = threading.Lock()
        self._wake = threading.Event()  # a reply was queued: the serving loop re-plans its wait
        self._stopping = False
        self._reader: threading.Thread | None = None
        # cleared while bytes read wait to be handed to the bus: an idle tick yields to them
        self._rx_idle = threading.Event()
        self._rx_idle.set()
        bus.yield_to = lambda: not self._rx_idle.is_set()
        if link:
            p = Path(link)
            # only an old symlink is replaced; a file or directory there makes symlink_to raise
            # FileExistsError, and nothing of the user's is deleted
            if p.is_symlink():
                p.unlink()
            try:
                p.symlink_to(self.path)
            except OSError:
                self.close()
                raise
            self.link = p

    # ---- reader thread ---------------------------------------------------------------------------------
    def _read_loop(self) -> None:
        clock = self.bus.clock
        while not self._stopping:
            try:
                data = os.read(self.master, 4096)
            except InterruptedError:
                continue
            except OSError:
                return
            t_rx = clock.now()  # the bytes' arrival: wire time is counted from here, not from the lock
            if self._stopping or not data:
                return
            self._rx_idle.clear()
            try:
                nxt = self.on_bytes(data, tty_baud(self._slave), t_rx)
            finally:
                self._rx_idle.set()
            if nxt is None:
                continue
            if nxt - clock.now() <= SPIN_S:
                wait_until(nxt, clock.now)
                self._deliver()
                with self._lock:
                    nxt = self.bus.next_ready_time()
            if nxt is not None:  # later replies are the serving loop's (not woken needlessly: CPU is scarce)
                self._wake.set()

    def on_bytes(self, data: bytes, baud: int, t_rx: float) -> float | None:
        """The bus hears `data`, stamped `t_rx` when `read()` returned; when its next reply is due.

        The stamp is taken before the lock: if the serving loop's idle tick cut a catch-up short meanwhile
        (sim_backend.catchup), the emulated time fell back by the dropped backlog and the stamp lies in the
        emulated future. Taken as it is, the packet would be caught up to again (and the excess counted as
        lag twice), its reply due only when the clock reached it: as late as the backlog was long. The
        bytes have arrived by now, so they arrive no later than now; a server that keeps up never clamps
        (its stamp is always earlier)."""
        with self._lock:
            self.bus.receive(data, baud, min(t_rx, self.bus.clock.now()))
            return self.bus.next_ready_time()

    def _deliver(self) -> None:
        """Write every reply that is due (under the lock, so that replies leave in order)."""
        baud = tty_baud(self._slave)  # the client's rate now: a reply sent at another one is garbage
        with self._lock:
            out = self.bus.take(-1, self.bus.clock.now(), baud or None)
            if out:
                with contextlib.suppress(OSError):
                    os.write(self.master, out)

    # ---- serving loop ----------------------------------------------------------------------------------
    def serve(self, stop: Callable[[], bool]) -> None:
        """Serve until `stop()` is True (asked at least every `IDLE_TICK_S`) or the port is closed."""
        clock = self.bus.clock
        wall = getattr(clock, "host", clock).now  # a LaggingClock's host: the ticks' period is real time
        old_interval = sys.getswitchinterval()
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        self._reader = threading.Thread(target=self._read_loop, name="pty-reader", daemon=True)
        self._reader.start()
        next_tick = wall()
        try:
            while not stop() and not self.bus.faults.port_closed:
                if not self._rx_idle.is_set():  # a yielding tick hands the lock over: CPython's is unfair
                    self._rx_idle.wait(IDLE_TICK_S)
                    continue
                self._wake.clear()  # before looking: a reply queued from here on wakes the wait below
                with self._lock:
                    nxt = self.bus.next_ready_time()
                if nxt is None or nxt - clock.now() > IDLE_TICK_S:
                    # Idle ticks start every IDLE_TICK_S, the tick's own time not added to the wait: a
                    # plant costing half of real time (the OMX with its play) otherwise waited 1 ms after
                    # each 1 ms tick, found 2 ms to catch up, overran the tick's budget and fell behind
                    # with the CPU half idle
                    wait = IDLE_TICK_S if nxt is not None else max(IDLE_GAP_S, next_tick - wall())
                    if self._wake.wait(wait):
                        continue  # something arrived: plan again
                    if nxt is None:  # a tick cut short would postpone a pending reply by what it drops
                        next_tick = wall() + IDLE_TICK_S
                        with self._lock:
                            self.bus.tick(clock.now())
                    continue
                if wait_until(nxt, clock.now, self._wake):
                    self._deliver()
        finally:
            sys.setswitchinterval(old_interval)
            self._stop_reader()

    def _stop_reader(self) -> None:
        self._stopping = True
        if self._reader is not None and self._reader.is_alive():
            # a byte written to our own slave end wakes the blocked read() on the master
            with contextlib.suppress(OSError):
                os.write(self._slave, b"\x00")
            self._reader.join(1.0)

    def close(self) -> None:
        self._stop_reader()
        for fd in (self.master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)
        if self.link is not None:
            with contextlib.suppress(OSError):
                self.link.unlink()
