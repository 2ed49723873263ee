"""Status packets on their way to the host: the bytes in flight and the bytes the adapter has received.

Each packet has the time its last byte becomes readable. The host's input stream is every packet whose
time has come, in the order of those times (bytes reach a real adapter in wire order, so a reply delayed
past a later transaction's reply arrives after it, not before). A flush (`discard_readable`) drops only
the bytes already readable, as a USB adapter's does: bytes still in flight arrive afterwards.

Each packet also carries the baud rate it was sent at. Taken by a host whose port is now at another rate
(beyond the 3 % a UART tolerates), its bytes arrive as garbage, as on a real wire: the receiving UART
samples the wrong bit times. The model keeps the byte count (so `readable` need not know the reader's
rate) and maps every byte below 0x80, so no 0xFF 0xFF header, hence no valid status packet, can form.

A held packet (a late reply in the "next_request" mode of `sim_backend.faults`) is not readable at all
until the host writes a request at or after its time; it then becomes readable at that instant, ahead of
the replies to that request, i.e. it lands inside the transaction that request starts.
"""

from __future__ import annotations

import bisect

BAUD_TOLERANCE = 0.03  # a UART frames bytes up to a few percent of rate error (sim_backend.transport)


def _ready(entry: list) -> float:
    return entry[0]


def mismatched(sent: int | None, read: int | None) -> bool:
    """True when bytes sent at `sent` bit/s cannot be framed by a port at `read` (None, 0: unknown)."""
    return bool(sent and read) and abs(read - sent) > BAUD_TOLERANCE * sent  # type: ignore[operator]


def garbled(data: bytes | bytearray) -> bytearray:
    """What a UART at the wrong rate makes of `data`: as many bytes, none >= 0x80 (so never a header)."""
    return bytearray(((b * 37 + i * 11) & 0x7F) for i, b in enumerate(data))


class Outbox:
    """The status packets not yet taken by the host, ordered by readable time (stable for equal times)."""

    def __init__(self) -> None:
        self._q: list[list] = []  # [ready, bytearray, baud sent at], sorted by ready
        self._held: list[tuple[float, bytes, int | None]] = []

    def __len__(self) -> int:
        return len(self._q) + len(self._held)

    def put(self, ready: float, data: bytes, *, hold: bool = False, baud: int | None = None) -> None:
        """Queue a packet readable at `ready`, sent at `baud` (None: any reader frames it); `hold`: only once
        a request at or after `ready` was written."""
        if hold:
            self._held.append((ready, bytes(data), baud))
        else:
            bisect.insort_right(self._q, [ready, bytearray(data), baud], key=_ready)

    def request(self, t: float) -> None:
        """The host wrote a request at `t`: held packets due by then become readable at `t`."""
        if not self._held:
            return
        due = [(d, baud) for ready, d, baud in self._held if ready <= t]
        self._held = [h for h in self._held if h[0] > t]
        for data, baud in due:
            bisect.insort_right(self._q, [t, bytearray(data), baud], key=_ready)

    def readable(self, now: float) -> int:
        n = 0
        for ready, buf, _baud in self._q:
            if ready > now:
                break
            n += len(buf)
        return n

    def take(self, n: int, now: float, baud: int | None = None) -> bytes:
        """Up to `n` readable bytes (n < 0: all readable), as a port at `baud` receives them (None: as
        sent; packets sent at another rate arrive garbled)."""
        out = bytearray()
        q = self._q
        while q and q[0][0] <= now and (n < 0 or len(out) < n):
            if mismatched(q[0][2], baud):
                q[0][1], q[0][2] = garbled(q[0][1]), None  # once: what the UART made of it stays
            buf = q[0][1]
            want = len(buf) if n < 0 else n - len(out)
            if want >= len(buf):
                out += buf
                q.pop(0)
            else:
                out += buf[:want]
                del buf[:want]
        return bytes(out)

    def next_ready_time(self) -> float | None:
        """When the next byte in flight becomes readable (held packets wait for a request: not counted)."""
        return self._q[0][0] if self._q else None

    def discard_readable(self, now: float) -> None:
        """The host flushed its input buffer: bytes already readable are gone, bytes in flight are not."""
        k = bisect.bisect_right(self._q, now, key=_ready)
        del self._q[:k]
