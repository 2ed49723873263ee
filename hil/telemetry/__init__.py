"""Telemetry: the per-cycle record, its Parquet recording, and live Rerun plots, all off the hot path."""

from __future__ import annotations

from hil.telemetry.fanout import MultiSink, NullSink
from hil.telemetry.recorder import RunRecorder, finalize_journal, load_events, load_recording
from hil.telemetry.schema import COLUMN_INDEX, COLUMN_UNITS, CYCLE_COLUMNS, Event, Phase, Sink

__all__ = [
    "COLUMN_INDEX",
    "COLUMN_UNITS",
    "CYCLE_COLUMNS",
    "Event",
    "MultiSink",
    "NullSink",
    "Phase",
    "RunRecorder",
    "Sink",
    "finalize_journal",
    "load_events",
    "load_recording",
]
