"""Is a status packet this transaction's, or a late reply to an earlier one? (MX-28(2.0) e-manual:
Realtime Tick (120), Bus Watchdog (98).)

A reply that comes after its read timed out lands in a later transaction, ahead of that one's own reply,
with the same ID, length and instruction (0x55): nothing in the packet tells it from a fresh one except
its content. The servo's Realtime Tick (1 ms, 0..32767, then 0 again) does: every state read carries
it, and a reply whose tick is behind the last accepted one is older than a state already used.
"""

from __future__ import annotations

from typing import Any

from drivers.control_table import ControlTable
from drivers.errors import CommTimeout, CorruptReply

TICK_MODULUS = 32768  # Realtime Tick counts 0..32767 and wraps
_BEHIND = TICK_MODULUS // 2  # a step of more than 16.4 s forward is read as a step back


class TickCheck:
    """The last accepted Realtime Tick of one servo; `fresh(tick)` accepts a tick that did not go back
    (an equal tick is two reads within one servo millisecond) and remembers it."""

    __slots__ = ("last",)

    def __init__(self) -> None:
        self.last: int | None = None

    def fresh(self, tick: int) -> bool:
        if self.last is not None and (tick - self.last) % TICK_MODULUS >= _BEHIND:
            return False
        self.last = tick
        return True


def stale_watchdog(bus: Any, table: ControlTable, sid: int, seen: int) -> CommTimeout | CorruptReply | None:
    """A watchdog trip or a reset (Bus Watchdog -1 or 0 while armed) ends the run, so it is confirmed
    by a fresh READ of Bus Watchdog first: a late reply may carry a value from before. None when the
    fresh read confirms `seen`; otherwise the error to count as a missed read. (A late reply already in
    the input buffer is no risk: dynamixel_sdk's txPacket clears the port before it sends the READ.)"""
    try:
        now = bus.read_register(sid, table["bus_watchdog"], retries=0)
    except (CommTimeout, CorruptReply) as exc:
        return exc
    if now == seen:
        return None
    return CorruptReply(sid, "READ state", f"stale reply: Bus Watchdog {seen}, a fresh read says {now}")
