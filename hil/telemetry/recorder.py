"""Run recording: every cycle to Parquet, written so that a crash or SIGKILL loses at most ~100 ms.

A Parquet file has no readable footer until it is closed, so while the run is going the rows live in
a journal next to it, `<path>.partial.arrows`: an Arrow IPC stream to which a background thread
appends one record batch every `flush_interval` (20 ms by default, at most 50 ms) and flushes to
the OS. The OS keeps what was flushed even if the process is killed outright, so a kill loses the
rows of the current interval and the batch being written; the 20 ms default leaves room for the
writer thread being scheduled late on a busy 2-core machine and still meet the 100 ms bound.
`close()` turns the journal into the final `<path>` Parquet (atomically, via a
temporary file) and removes it. `load_recording` reads either, and reads a journal whose last batch
was cut short by the kill up to the last complete batch.

Lifecycle events go the same way into `<path>.partial.events.jsonl`, and at close into the Parquet
file's metadata.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import sys
import threading
from collections import deque
from collections.abc import Mapping, Sequence
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from hil import jsonout
from hil.errors import RecordingError, UserError
from hil.telemetry.ring import RowRing
from hil.telemetry.schema import CYCLE_COLUMNS, Event, check_level, column_unit

JOURNAL_SUFFIX = ".partial.arrows"
# Rows per record batch: a writer that fell behind (virtual time outruns it) writes its backlog in pieces,
# so that a disk that fills up keeps every piece that fitted instead of losing the whole backlog.
BATCH_ROWS = 256
EVENTS_SUFFIX = ".partial.events.jsonl"
_EVENTS_KEY = b"tbg_hil.events"


def journal_path(path: Path) -> Path:
    """Where the crash-safe journal of the recording at `path` lives while the run is going."""
    return path.with_name(path.name + JOURNAL_SUFFIX)


def events_journal_path(path: Path) -> Path:
    return path.with_name(path.name + EVENTS_SUFFIX)


def arrow_schema(columns: Sequence[str]) -> pa.Schema:
    """All float64; each field carries its unit so the file explains itself."""
    fields = [
        pa.field(name, pa.float64(), nullable=False, metadata={"unit": column_unit(name)}) for name in columns
    ]
    return pa.schema(fields, metadata={"tbg_hil.format": "cycles-v1"})


def check_record_target(path: Path, overwrite: bool = False, locked: bool = False) -> None:
    """UserError (exit 2) unless `path` can take a new recording: a `.parquet` name in an existing,
    writable directory, not a directory itself, and neither it nor its `.json` summary already there
    (unless `overwrite`). Called before the port is opened, so a refused target never arms the servo."""
    if path.suffix != ".parquet":
        raise UserError(f"recording {path}: the file name must end in .parquet, e.g. run.parquet")
    if not path.parent.is_dir():
        raise UserError(
            f"recording {path}: directory {path.parent} does not exist; "
            "create it or pass another --record PATH"
        )
    if not locked:
        os.close(_take_lock(path))  # refused now if another run records there
    journal = journal_path(path)
    if journal.exists() and not overwrite:
        raise UserError(
            f"recording {path}: a crash journal {journal.name} is there (a run that was killed); recover "
            f"it with `tbg-hil recover {path}`, or pass --overwrite to replace it"
        )
    for target in (path, path.with_suffix(".json")):
        if target.is_dir():
            raise UserError(f"recording {path}: {target} is a directory; pass a file name to --record")
        if target.exists() and not overwrite:
            raise UserError(
                f"recording {path}: {target} exists; pass --overwrite to replace it, or another --record PATH"
            )
        if target.exists() and not os.access(target, os.W_OK):
            raise UserError(f"recording {path}: {target} is not writable; check its permissions")
    if not os.access(path.parent, os.W_OK | os.X_OK):
        raise UserError(f"recording {path}: directory {path.parent} is not writable; use another --record")


class RunRecorder:
    """A `Sink` that records every cycle to `path` (Parquet), incrementally and crash-safely.

    `append` copies the row into a preallocated ring (`capacity` rows, 65 s at 1 kHz by default) and
    returns; a background thread drains the ring into the journal every `flush_interval` seconds.
    Should the writer fall `capacity` rows behind (a disk stalled for a minute), rows are dropped
    and counted in `dropped` rather than blocking the loop.
    """

    def __init__(
        self,
        path: Path | str,
        columns: Sequence[str] = CYCLE_COLUMNS,
        flush_interval: float = 0.02,
        capacity: int = 1 << 16,
        overwrite: bool = False,
    ) -> None:
        self.path = Path(path)
        self.columns: tuple[str, ...] = tuple(columns)
        self._lock = -1
        if self.path.suffix == ".parquet" and self.path.parent.is_dir():
            self._lock = _take_lock(self.path)  # first: a live run's journal is not a crash's
        try:
            check_record_target(self.path, overwrite, locked=True)
        except UserError:
            self._release_lock()
            raise
        if not 0.0 < flush_interval <= 0.05:
            # The 100 ms loss bound is one interval plus the batch in flight; keep it honest.
            raise ValueError(f"RunRecorder: flush_interval must be in (0, 0.05] s, got {flush_interval}")
        self.journal = journal_path(self.path)
        self.events_journal = events_journal_path(self.path)
        self.flush_interval = flush_interval
        self._schema = arrow_schema(self.columns)
        self._ring = RowRing(capacity, len(self.columns))
        self._events: deque[Event] = deque()
        self._all_events: list[Event] = []
        self.rows_written = 0
        self.write_errors = 0
        self.last_error: str | None = None
        self._closed = False
        self._close_lock = threading.Lock()
        self._io_lock = threading.Lock()  # the writer thread and flush() callers share the files
        try:
            self._file = pa.OSFile(str(self.journal), "wb")
            self._writer = pa.ipc.new_stream(self._file, self._schema)
            self._file.flush()
            self._events_file = open(self.events_journal, "w", encoding="utf-8")  # noqa: SIM115
        except OSError as exc:
            self._release_lock()
            raise UserError(f"recording {self.path}: cannot write the journal {self.journal}: {exc}") from exc
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="tbg-hil-recorder", daemon=True)
        self._thread.start()

    # --- the loop's side -------------------------------------------------------------------------
    def append(self, row: np.ndarray) -> None:
        """Hot path: one copy into the ring; RecordingError once the writer has failed (the run stops)."""
        if self.last_error is not None:
            raise RecordingError(
                f"recording {self.path}: cannot write ({self.last_error}); {self.rows_written} rows saved"
            )
        self._ring.push(row)

    def event(self, t: float, text: str, level: str = "info") -> None:
        self._events.append(Event(float(t), str(text), check_level(level)))

    @property
    def dropped(self) -> int:
        return self._ring.dropped

    @property
    def rows(self) -> int:
        """Rows accepted so far (written or about to be)."""
        return self._ring.pushed

    # --- the writer thread -------------------------------------------------------------------------
    def _run(self) -> None:
        while not self._stop.wait(self.flush_interval):
            self.flush()
        self.flush()

    def flush(self) -> None:
        """Write everything appended so far to the journal. Blocking I/O: not for the loop thread."""
        with self._io_lock:
            if self._closed:
                return
            rows = self._ring.take()
            try:
                for i in range(0, len(rows), BATCH_ROWS):
                    part = rows[i : i + BATCH_ROWS]
                    batch = pa.RecordBatch.from_arrays(
                        [pa.array(part[:, k]) for k in range(part.shape[1])], schema=self._schema
                    )
                    self._writer.write_batch(batch)
                    self._file.flush()
                    self.rows_written += len(part)
                while self._events:
                    ev = self._events.popleft()
                    self._all_events.append(ev)
                    self._events_file.write(json.dumps(dataclasses.asdict(ev)) + "\n")
                    self._events_file.flush()
            except Exception as exc:  # a full disk must not kill the thread; close() reports it
                self.write_errors += 1
                self.last_error = f"{type(exc).__name__}: {exc}"

    # --- the end -----------------------------------------------------------------------------------
    def close(self) -> None:
        """Drain, then write the final Parquet and remove the journal. Idempotent; never raises.

        If the Parquet cannot be written the journal stays, `load_recording` still reads it, and one
        line on stderr says so.
        """
        with self._close_lock:
            if self._closed:
                return
            self._stop.set()
            self._thread.join()
            self.flush()
            with self._io_lock:
                self._closed = True
                for closer in (self._writer.close, self._file.close, self._events_file.close):
                    with contextlib.suppress(Exception):
                        closer()
            try:
                finalize_journal(self.path, self._all_events)
            except Exception as exc:
                self.write_errors += 1
                self.last_error = f"{type(exc).__name__}: {exc}"
            self._release_lock()
            if self.write_errors or self.dropped:
                last = f" (last: {self.last_error}; journal kept)" if self.last_error else ""
                msg = (
                    f"{self.rows_written} rows saved, {self.dropped} rows dropped, "
                    f"{self.write_errors} write errors{last}"
                )
                with contextlib.suppress(OSError):
                    print(f"recording {self.path}: {msg}", file=sys.stderr)

    def _release_lock(self) -> None:
        if self._lock >= 0:
            with contextlib.suppress(OSError):
                os.close(self._lock)
            self._lock = -1

    @property
    def failure(self) -> str | None:
        """What went wrong with the recording once it is closed (write errors, rows dropped), else None."""
        if not (self.write_errors or self.dropped):
            return None
        last = f" (last: {self.last_error})" if self.last_error else ""
        return (
            f"recording {self.path}: {self.rows_written} rows saved, {self.dropped} rows dropped, "
            f"{self.write_errors} write errors{last}"
        )

    @property
    def saved(self) -> bool:
        """The final Parquet file was written (no write error)."""
        return self.last_error is None and self.path.exists()

    def __enter__(self) -> RunRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def stats(self) -> dict[str, Any]:
        """What the recording holds: `rows_saved` reached the disk; `path` is the Parquet file, or the
        journal kept when the Parquet could not be written (`tbg-hil recover` turns it into one)."""
        where = self.path if self.saved or not self.journal.exists() else self.journal
        return {
            "path": str(where), "rows": self.rows, "rows_saved": self.rows_written, "dropped": self.dropped,
            "write_errors": self.write_errors, "last_error": self.last_error,
        }  # fmt: skip

    def write_summary(self, summary: Mapping[str, Any]) -> Path:
        """The run's summary as JSON next to the recording (`path.with_suffix(".json")`).

        Adds a `recording` entry (path, rows, dropped) unless the caller gave one. NaN and infinity
        become null, so the file is strict JSON.
        """
        out = dict(summary)
        out.setdefault("recording", self.stats())
        target = self.path.with_suffix(".json")
        tmp = target.with_name(target.name + ".tmp")
        tmp.write_text(jsonout.dumps(_jsonable(out), indent=2) + "\n", encoding="utf-8")
        os.replace(tmp, target)
        return target


def recover(path: Path | str, overwrite: bool = False) -> tuple[Path, int]:
    """`tbg-hil recover PATH`: the crash journal of PATH into the Parquet file PATH (not while a run
    records there; an existing PATH only with `overwrite`). Returns the path and the rows recovered."""
    final, journal = _resolve(path)
    if not journal.exists():
        raise UserError(f"recover {final}: no crash journal {journal.name} next to it; nothing to recover")
    if final.exists() and not overwrite:
        raise UserError(f"recover {final}: it exists; pass --overwrite to replace it with the journal's rows")
    lock = _take_lock(final)
    try:
        rows = _read_journal(journal).num_rows
        finalize_journal(final)
    except OSError as exc:
        raise UserError(f"recover {final}: cannot write it ({exc}); the journal is kept") from None
    finally:
        os.close(lock)
    return final, rows


def _take_lock(path: Path) -> int:
    """An exclusive lock on `<path>.lock` for the recorder's life: a second run on the same --record path
    is refused (flock: released by the kernel when the process dies, so a killed run leaves no stale
    lock)."""
    import fcntl

    lock = path.with_name(path.name + ".lock")
    try:
        fd = os.open(lock, os.O_WRONLY | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)
    except OSError as exc:
        raise UserError(f"recording {path}: cannot create the lock {lock.name}: {exc}") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        raise UserError(
            f"recording {path}: another tbg-hil run is recording to it now; wait for it or pass another "
            "--record PATH"
        ) from None
    return fd


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return _jsonable(dataclasses.asdict(obj))
    if isinstance(obj, Enum):
        return obj.name
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return _jsonable(obj.item())
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def _read_journal(journal: Path) -> pa.Table:
    """Every complete batch of a journal; a batch cut short by a kill ends the read, silently."""
    batches: list[pa.RecordBatch] = []
    with pa.OSFile(str(journal), "rb") as f:
        try:
            reader = pa.ipc.open_stream(f)
        except (pa.ArrowInvalid, OSError) as exc:
            raise UserError(f"recording journal {journal}: unreadable ({exc}); it holds no data") from exc
        schema = reader.schema
        while True:
            try:
                batches.append(reader.read_next_batch())
            except StopIteration:
                break
            except (pa.ArrowInvalid, OSError, EOFError):
                break  # the torn tail of a killed run: everything before it is intact
    return pa.Table.from_batches(batches, schema=schema)


def _read_events_journal(path: Path) -> list[Event]:
    events: list[Event] = []
    if not path.exists():
        return events
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            events.append(Event(**json.loads(line)))
        except (ValueError, TypeError):
            break  # a torn last line
    return events


def finalize_journal(path: Path | str, events: Sequence[Event] | None = None) -> Path:
    """Turn `<path>.partial.arrows` into the Parquet file `path`, then remove the journal.

    Also the way to salvage a killed run into a normal recording. The Parquet appears atomically:
    a reader sees either no file or the whole file.
    """
    path = Path(path)
    journal = journal_path(path)
    ev_journal = events_journal_path(path)
    table = _read_journal(journal)
    if events is None:
        events = _read_events_journal(ev_journal)
    meta = dict(table.schema.metadata or {})
    meta[_EVENTS_KEY] = json.dumps([dataclasses.asdict(e) for e in events]).encode()
    table = table.replace_schema_metadata(meta)
    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)
    journal.unlink(missing_ok=True)
    ev_journal.unlink(missing_ok=True)
    return path


def _resolve(path: Path | str) -> tuple[Path, Path]:
    """(final parquet path, journal path) from either of them."""
    path = Path(path)
    if path.name.endswith(JOURNAL_SUFFIX):
        base = path.with_name(path.name[: -len(JOURNAL_SUFFIX)])
        return base, path
    return path, journal_path(path)


def _open_table(path: Path | str) -> tuple[pa.Table, Path]:
    final, journal = _resolve(path)
    if final.exists() and not Path(path).name.endswith(JOURNAL_SUFFIX):
        try:
            return pq.read_table(final), final
        except (pa.ArrowInvalid, OSError) as exc:
            if not journal.exists():
                raise UserError(f"recording {final}: not a readable Parquet file ({exc})") from exc
    if journal.exists():
        return _read_journal(journal), journal
    raise UserError(
        f"recording {final}: no such file, and no journal {journal.name} to recover from; "
        "check the path given to --record"
    )


def load_recording(path: Path | str) -> dict[str, np.ndarray]:
    """Columns of a recording as float64 arrays, from the final Parquet or, after a crash, the journal."""
    table, _ = _open_table(path)
    return {name: table.column(name).to_numpy().astype(np.float64, copy=False) for name in table.column_names}


def load_events(path: Path | str) -> list[Event]:
    """The lifecycle events of a recording (final Parquet metadata, or the events journal)."""
    table, source = _open_table(path)
    if source.suffix == ".parquet":
        raw = (table.schema.metadata or {}).get(_EVENTS_KEY)
        return [Event(**e) for e in json.loads(raw)] if raw else []
    final, _ = _resolve(path)
    return _read_events_journal(events_journal_path(final))
