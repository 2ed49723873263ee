"""A single-producer, single-consumer ring of float64 rows: the hot path's only data structure.

The loop thread `push`es one row per cycle; a sink's background thread `take`s everything pushed so
far. No locks: the producer writes the slot before publishing the new write count, and the consumer
publishes its read count only after copying, so under the GIL neither side ever sees a half-written
row. When the consumer lags by `capacity` rows, new rows are dropped and counted rather than blocking
the loop or growing memory.
"""

from __future__ import annotations

import numpy as np


class RowRing:
    """Preallocated (capacity, width) float64 ring; `push` copies, never allocates, never blocks."""

    def __init__(self, capacity: int, width: int) -> None:
        if capacity < 1 or width < 1:
            raise ValueError(f"RowRing: capacity and width must be >= 1, got {capacity}, {width}")
        self._buf = np.zeros((capacity, width), dtype=np.float64)
        self._cap = capacity
        self._written = 0  # rows published by the producer, ever
        self._read = 0  # rows consumed, ever
        self.dropped = 0

    @property
    def capacity(self) -> int:
        return self._cap

    @property
    def width(self) -> int:
        return self._buf.shape[1]

    @property
    def pushed(self) -> int:
        """Rows accepted so far (dropped rows not included)."""
        return self._written

    def pending(self) -> int:
        return self._written - self._read

    def push(self, row: np.ndarray) -> bool:
        """Copy `row` in; False (and counted in `dropped`) when the consumer is `capacity` rows behind."""
        w = self._written
        if w - self._read >= self._cap:
            self.dropped += 1
            return False
        self._buf[w % self._cap] = row
        self._written = w + 1
        return True

    def take(self) -> np.ndarray:
        """Consumer side: a fresh (n, width) array of every row pushed since the last take."""
        r = self._read
        w = self._written
        n = w - r
        if n == 0:
            return self._buf[:0].copy()
        i = r % self._cap
        j = i + n
        if j <= self._cap:
            out = self._buf[i:j].copy()
        else:
            out = np.concatenate((self._buf[i:], self._buf[: j - self._cap]))
        self._read = w
        return out
