"""Sinks that hold no data: `NullSink` (telemetry off) and `MultiSink` (fan-out)."""

from __future__ import annotations

import contextlib
from collections.abc import Iterable

import numpy as np

from hil.telemetry.schema import Sink


class NullSink:
    """Logging off: every method returns at once and nothing is built, so it costs the loop nothing."""

    dropped = 0

    def append(self, row: np.ndarray) -> None:
        pass

    def event(self, t: float, text: str, level: str = "info") -> None:
        pass

    def close(self) -> None:
        pass


class MultiSink:
    """Fan-out: each call goes to every sink in order; `close` closes all even if one misbehaves."""

    def __init__(self, sinks: Iterable[Sink]) -> None:
        # Null sinks are dropped here so that "recording on, Rerun off" costs one append, not two.
        self.sinks: tuple[Sink, ...] = tuple(s for s in sinks if type(s) is not NullSink)

    def append(self, row: np.ndarray) -> None:
        for sink in self.sinks:
            sink.append(row)

    def event(self, t: float, text: str, level: str = "info") -> None:
        for sink in self.sinks:
            sink.event(t, text, level)

    def close(self) -> None:
        for sink in self.sinks:
            # close() must never raise; one broken sink must not keep the others open.
            with contextlib.suppress(Exception):
                sink.close()

    @property
    def dropped(self) -> int:
        return sum(int(getattr(s, "dropped", 0)) for s in self.sinks)

    @property
    def failure(self) -> str | None:
        """The first sink's account of a recording that went wrong (RunRecorder.failure), else None."""
        return next((f for s in self.sinks if (f := getattr(s, "failure", None))), None)
