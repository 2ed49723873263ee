"""Live Rerun plots, off the hot path.

The loop's `append` copies its row into a preallocated ring (`RowRing`) and returns. A background
thread wakes every `batch_interval` (20 ms), takes what has accumulated and sends it with
`send_columns` on the `sim_time` timeline (a duration, seconds since the run's clock origin): one
call per plot rather than one `rr.log` per scalar per cycle, which would cost the loop ~200 us
(facts/rerun.md). If the viewer side lags long enough for the ring to fill, new samples are dropped
and counted (`dropped`); exceptions in the sender are caught and counted (`send_errors`). Nothing the
viewer does can block `append`.

Each sink owns its `rr.RecordingStream`, never the global one, so several sinks (a run and an
emulator view, or tests in parallel) do not mix.
"""

from __future__ import annotations

import contextlib
import socket
import sys
import threading
import time
import uuid
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
import rerun as rr

from hil.errors import UserError
from hil.telemetry.blueprint import (
    EVENTS,
    PENDULUM,
    SATURATION_MARKS,
    TARGET,
    TIMELINE,
    SeriesGroup,
    build_blueprint,
    entity_groups,
    static_styles,
)
from hil.telemetry.fanout import MultiSink, NullSink
from hil.telemetry.rerun_spec import (  # noqa: F401  (re-exported: the sink's public option API)
    DEFAULT_CONNECT_URL,
    DEFAULT_GRPC_PORT,
    DEFAULT_WEB_PORT,
    MODES,
    RERUN_HELP,
    RerunSpec,
    add_rerun_argument,
    check_target,
    default_rerun_mode,
    has_display,
    parse_bind,
    parse_rerun_spec,
)
from hil.telemetry.ring import RowRing
from hil.telemetry.schema import CYCLE_COLUMNS, Event, Sink, check_level

_TEXT_LEVEL = {
    "debug": rr.TextLogLevel.DEBUG,
    "info": rr.TextLogLevel.INFO,
    "warn": rr.TextLogLevel.WARN,
    "error": rr.TextLogLevel.ERROR,
    "critical": rr.TextLogLevel.CRITICAL,
}


def port_free(host: str, port: int) -> bool:
    """True if a TCP server could bind `host:port` now (the check Rerun's own server does not report)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


def free_port(host: str) -> int:
    """A port the OS says is free on `host` now."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


@dataclass(frozen=True)
class RerunStats:
    """What a sink did: rows accepted and sent, rows dropped because the sender lagged, errors."""

    accepted: int
    sent: int
    dropped: int
    send_errors: int
    last_error: str | None


class RerunSink:
    """A `Sink` streaming cycles to Rerun from a background thread (see the module docstring).

    mode: "spawn" (a viewer window, target its PORT; without a display, one line on stderr and
    `serve` on target instead),
    "connect" (target: a viewer's gRPC URL), "serve" (a gRPC server, target [HOST:]PORT, localhost
    by default; the URL and viewer commands are printed; the in-process web viewer, which rerun binds
    to all interfaces, only with a non-local HOST or `web_viewer=True`), "save" (target: PATH.rrd),
    "off" (does nothing).
    `theta_d` (rad), if given, is drawn beside theta; `set_target` changes it during the run.
    `blueprint=False` leaves the layout to the viewer (offline series through `log_series`).
    """

    def __init__(
        self,
        mode: str,
        target: str | None = None,
        app_id: str = "tbg-hil",
        columns: Sequence[str] = CYCLE_COLUMNS,
        batch_interval: float = 0.02,
        capacity: int = 1 << 14,
        pendulum_length: float = 0.2,
        *,
        theta_d: float | None = None,
        window: float = 10.0,
        frame_rate: float = 50.0,
        blueprint: bool = True,
        web_viewer: bool | None = None,
        out: IO[str] | None = None,
        arm: Any = None,
    ) -> None:
        if mode not in MODES:
            raise UserError(f"rerun mode {mode!r}: use one of {', '.join(MODES)}")
        check_target(mode, target, where=f"rerun {mode}")
        self.columns: tuple[str, ...] = tuple(columns)
        if "t" not in self.columns:
            raise ValueError("RerunSink: the columns must include the time column 't'")
        self.mode = mode
        self.arm = arm  # a hil.telemetry.arm_view.ArmView: the URDF arm in 3D, or None
        self.url: str | None = None
        self.batch_interval = batch_interval
        self.pendulum_length = float(pendulum_length)
        self.frame_rate = float(frame_rate)
        self._out = out if out is not None else sys.stderr
        self._i_t = self.columns.index("t")
        self._i_theta = self.columns.index("theta") if "theta" in self.columns else None
        self._i_duty = self.columns.index("duty") if "duty" in self.columns else None
        self._i_sat = self.columns.index("saturated") if "saturated" in self.columns else None
        self._groups: tuple[SeriesGroup, ...] = entity_groups(self.columns)
        self._group_idx = [np.array([self.columns.index(c) for c in g.columns]) for g in self._groups]
        self._ring = RowRing(capacity, len(self.columns))
        self._events: deque[Event] = deque()
        self._target: float | None = None if theta_d is None else float(theta_d)
        self._last_frame = -(2**62)
        self.sent = 0
        self.send_errors = 0
        self.last_error: str | None = None
        self._closed = False
        self._close_lock = threading.Lock()
        self.rec: rr.RecordingStream | None = None
        self._thread: threading.Thread | None = None
        if mode == "off":
            return
        self.rec = rr.RecordingStream(app_id, recording_id=uuid.uuid4())
        self._blueprint = build_blueprint(self._groups, window) if blueprint else None
        # connect_grpc blocks ~5 s when nobody listens: do it in the sender thread, so that the run
        # starts at once and the ring holds the first cycles meanwhile.
        deferred = mode == "connect"
        if not deferred:
            self._open(mode, target, web_viewer)
            self._send_statics()
        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=self._run, args=(target if deferred else None, deferred), name="tbg-hil-rerun", daemon=True
        )
        self._thread.start()

    # --- opening --------------------------------------------------------------------------------
    def _say(self, text: str) -> None:
        print(f"rerun: {text}", file=self._out, flush=True)

    def _port(self, host: str, port: int, mode: str) -> int:
        """`port` if it can be bound on `host`, else a free one, said on one line (Rerun itself only logs
        "Address already in use" and serves nothing)."""
        if port_free(host, port):
            return port
        free = free_port(host)
        self._say(f"port {port} on {host} is taken (another viewer or server?); {mode} on port {free}")
        return free

    def _open(self, mode: str, target: str | None, web_viewer: bool | None) -> None:
        assert self.rec is not None
        if mode == "spawn":
            if not has_display():
                self._say(
                    "no display (DISPLAY and WAYLAND_DISPLAY unset), so no viewer window; serving instead"
                )
                mode = "serve"
            else:
                _, port = parse_bind(target, f"rerun spawn {target}")
                port = self._port("127.0.0.1", port, "spawn")
                self.rec.spawn(port=port, connect=True)
                self.url = f"rerun+http://127.0.0.1:{port}/proxy"
        if mode == "connect":
            self.url = target or DEFAULT_CONNECT_URL
            self.rec.connect_grpc(self.url)
        elif mode == "save":
            assert target is not None
            self.url = str(Path(target).expanduser())
            self.rec.save(self.url)
        elif mode == "serve":
            host, port = parse_bind(target, f"rerun serve {target}")
            port = self._port(host, port, "serve")
            server = rr.GrpcServerSink(bind_ip=host, port=port, server_memory_limit="512MiB")
            self.rec.set_sinks(server)
            self.url = server.uri
            line = f"serving on {self.url} (native viewer: rerun {self.url}"
            # rerun 0.41's in-process web viewer always listens on 0.0.0.0, so by default it is only
            # started when the user already chose to expose the server beyond localhost.
            if web_viewer is None:
                web_viewer = host not in ("127.0.0.1", "localhost", "::1")
            if not web_viewer:
                line += f"; web viewer: rerun --serve-web --bind 127.0.0.1 {self.url})"
            else:
                line += ")"
                try:
                    rr.serve_web_viewer(web_port=DEFAULT_WEB_PORT, open_browser=False, connect_to=self.url)
                    line += f"; web viewer (all interfaces): http://{host}:{DEFAULT_WEB_PORT}/?url={self.url}"
                except Exception as exc:  # a taken web port must not stop the run; gRPC still serves
                    line += f"; web viewer not started ({exc})"
            self._say(line)
        self.mode = mode

    # --- the loop's side ------------------------------------------------------------------------
    def append(self, row: np.ndarray) -> None:
        """Hot path: one copy into the ring (or a counted drop when the sender lags)."""
        self._ring.push(row)

    def event(self, t: float, text: str, level: str = "info") -> None:
        if self.rec is not None:
            self._events.append(Event(float(t), str(text), check_level(level)))

    def set_target(self, theta_d: float | None) -> None:
        """The set point drawn beside theta from the next batch on (None hides it)."""
        self._target = None if theta_d is None else float(theta_d)

    @property
    def dropped(self) -> int:
        return self._ring.dropped

    def stats(self) -> RerunStats:
        return RerunStats(self._ring.pushed, self.sent, self._ring.dropped, self.send_errors, self.last_error)

    # --- the sender thread ------------------------------------------------------------------------
    def _send_statics(self) -> None:
        assert self.rec is not None
        for entity, archetype in static_styles(self._groups):
            self.rec.log(entity, archetype, static=True)
        if self.arm is not None:
            self.arm.log_statics(self.rec)
        if self._blueprint is not None:
            self.rec.send_blueprint(self._blueprint)

    def _run(self, target: str | None, deferred: bool) -> None:
        if deferred:
            try:
                self._open("connect", target, web_viewer=False)
                self._send_statics()
            except Exception as exc:
                self.send_errors += 1
                self.last_error = f"{type(exc).__name__}: {exc}"
        while not self._stop.wait(self.batch_interval):
            self._pump()
        self._pump()

    def _pump(self) -> None:
        rows = self._ring.take()
        events = [self._events.popleft() for _ in range(len(self._events))]
        if not len(rows) and not events:
            return
        try:
            self._send_batch(rows, events)
            self.sent += len(rows)
        except Exception as exc:  # a vanished viewer or a bad value: count it, keep the run going
            self.send_errors += 1
            self.last_error = f"{type(exc).__name__}: {exc}"

    def _send_batch(self, rows: np.ndarray, events: list[Event]) -> None:
        """One batch: a `send_columns` per plot, the pendulum frames and the events."""
        rec = self.rec
        assert rec is not None
        if events:
            rec.send_columns(
                EVENTS,
                indexes=[rr.TimeColumn(TIMELINE, duration=[e.t for e in events])],
                columns=rr.TextLog.columns(
                    text=[e.text for e in events], level=[_TEXT_LEVEL[e.level] for e in events]
                ),
            )
        if not len(rows):
            return
        t = rows[:, self._i_t]
        index = [rr.TimeColumn(TIMELINE, duration=t)]
        for group, idx in zip(self._groups, self._group_idx, strict=True):
            rec.send_columns(group.entity, indexes=index, columns=rr.Scalars.columns(scalars=rows[:, idx]))
            time.sleep(0)  # let the loop thread take the GIL between sends
        if self._target is not None:
            ends = t[[0, -1]]
            rec.send_columns(
                TARGET,
                indexes=[rr.TimeColumn(TIMELINE, duration=ends)],
                columns=rr.Scalars.columns(scalars=np.full(2, self._target)),
            )
        if self._i_duty is not None and self._i_sat is not None:
            sat = rows[:, self._i_sat] > 0.5
            if sat.any():
                rec.send_columns(
                    SATURATION_MARKS,
                    indexes=[rr.TimeColumn(TIMELINE, duration=t[sat])],
                    columns=rr.Scalars.columns(scalars=rows[sat, self._i_duty]),
                )
        if self._i_theta is not None:
            self._send_pendulum(t, rows[:, self._i_theta])
        if self.arm is not None:
            self.arm.send(rec, t, rows)

    def _send_pendulum(self, t: np.ndarray, theta: np.ndarray) -> None:
        """The pendulum at `frame_rate` (the first cycle of each frame): a strip pivot -> bob.

        theta = 0 hangs straight down, pi is upright (the paper's target), in the x-z plane, z up.
        """
        # The 1e-6 keeps cycles on a frame boundary (0.58 * 50 = 28.999...) in the frame they start.
        frame = np.floor(t * self.frame_rate + 1e-6).astype(np.int64)
        first = np.empty(len(frame), dtype=bool)
        first[0] = frame[0] != self._last_frame
        first[1:] = frame[1:] != frame[:-1]
        self._last_frame = int(frame[-1])
        if not first.any():
            return
        th = theta[first]
        bob = np.stack(
            [self.pendulum_length * np.sin(th), np.zeros_like(th), -self.pendulum_length * np.cos(th)], 1
        )
        strips = np.zeros((len(th), 1, 2, 3))
        strips[:, 0, 1, :] = bob
        index = [rr.TimeColumn(TIMELINE, duration=t[first])]
        assert self.rec is not None
        self.rec.send_columns(
            PENDULUM + "/rod", indexes=index, columns=rr.LineStrips3D.columns(strips=strips.tolist())
        )
        self.rec.send_columns(PENDULUM + "/bob", indexes=index, columns=rr.Points3D.columns(positions=bob))

    # --- the end ----------------------------------------------------------------------------------
    def close(self, timeout: float = 2.0) -> None:
        """Send what is left, flush, disconnect. Idempotent, never raises.

        Fast for save and serve. With an unreachable viewer (connect), rerun's flush fails after
        `timeout` and its disconnect waits 5 s more for a last connection attempt; that is reported
        (one line on stderr, with the drop and error counts) and the exit goes on. Call it after the
        servo is safe.
        """
        with self._close_lock:
            if self._closed:
                return
            self._closed = True
            if self.rec is None:
                return
            assert self._thread is not None
            self._stop.set()
            # A deferred connect to an unreachable viewer takes 5 s to give up: wait that out too.
            self._thread.join(timeout + 6.0)
            stuck = self._thread.is_alive()
            rec = self.rec

            def finish() -> None:
                try:
                    rec.flush(timeout_sec=timeout)
                except Exception as exc:
                    self.send_errors += 1
                    self.last_error = f"{type(exc).__name__}: {exc}"
                with contextlib.suppress(Exception):
                    rec.disconnect()

            if stuck:
                self.last_error = self.last_error or "sender thread still blocked at close"
            else:
                closer = threading.Thread(target=finish, name="tbg-hil-rerun-close", daemon=True)
                closer.start()
                # Bounded, but long enough for rerun's own 5 s shutdown wait: a daemon thread still
                # inside rerun when the interpreter exits aborts the process.
                closer.join(timeout + 8.0)
            if self.dropped or self.send_errors or stuck:
                last = f" (last: {self.last_error})" if self.last_error else ""
                self._say(f"{self.dropped} samples dropped, {self.send_errors} send errors{last}")

    def __enter__(self) -> RerunSink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def make_rerun_sink(mode: str | RerunSpec | None, target: str | None = None, **kwargs: object) -> Sink:
    """A `RerunSink`, or a `NullSink` for "off" (so that logging off costs the loop nothing).

    `mode` may be a `RerunSpec` (from `parse_rerun_spec`) or None (the default for this machine).
    """
    if isinstance(mode, RerunSpec):
        mode, target = mode.mode, mode.target if target is None else target
    if mode is None:
        mode = default_rerun_mode()
    if mode == "off":
        return NullSink()
    return RerunSink(mode, target, **kwargs)  # type: ignore[arg-type]


def _streams(sink: object) -> list[rr.RecordingStream]:
    if isinstance(sink, rr.RecordingStream):
        return [sink]
    if isinstance(sink, RerunSink):
        return [sink.rec] if sink.rec is not None else []
    if isinstance(sink, MultiSink):
        return [s for inner in sink.sinks for s in _streams(inner)]
    return []  # NullSink, RunRecorder, None: nothing to plot into


def log_series(
    sink_or_recording: object,
    entity: str,
    t: np.ndarray,
    values: np.ndarray,
    names: Sequence[str] | None = None,
) -> None:
    """Whole offline arrays at once (simulate, compare, emulate): one `send_columns`, no thread.

    `t` (n,) in seconds on the `sim_time` timeline; `values` (n,) or (n, k) for k series, named by
    `names`. Anything that is not a Rerun sink (a NullSink, a RunRecorder) is ignored.
    """
    streams = _streams(sink_or_recording)
    if not streams:
        return
    t = np.asarray(t, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    if values.shape[0] != t.shape[0]:
        raise ValueError(f"log_series({entity!r}): {t.shape[0]} times but {values.shape[0]} value rows")
    for rec in streams:
        if names is not None:
            rec.log(entity, rr.SeriesLines(names=list(names)), static=True)
        rec.send_columns(
            entity, indexes=[rr.TimeColumn(TIMELINE, duration=t)], columns=rr.Scalars.columns(scalars=values)
        )


def read_rrd_scalars(path: Path | str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Every `Scalars` entity of a saved .rrd, read with rerun's own reader, sorted by time.

    Returns {entity path without the leading "/": (t in s, values (n, k))}. For tests and for
    checking a saved recording against its Parquet twin.
    """
    from rerun.chunk import RrdReader

    parts: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    for chunk in RrdReader(str(path)).stream():
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if "Scalars:scalars" not in names or TIMELINE not in names:
            continue
        t = batch.column(TIMELINE).cast("int64").to_numpy(zero_copy_only=False) * 1e-9
        lists = batch.column("Scalars:scalars")
        width = len(lists[0]) if len(lists) else 0
        values = np.asarray(lists.flatten().to_numpy(zero_copy_only=False), dtype=np.float64).reshape(
            -1, width
        )
        parts.setdefault(str(chunk.entity_path).lstrip("/"), []).append((t, values))
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for entity, pieces in parts.items():
        t = np.concatenate([p[0] for p in pieces])
        v = np.concatenate([p[1] for p in pieces])
        order = np.argsort(t, kind="stable")
        out[entity] = (t[order], v[order])
    return out


def rrd_cycle_columns(path: Path | str, columns: Sequence[str] = CYCLE_COLUMNS) -> dict[str, np.ndarray]:
    """The cycle columns rebuilt from a saved .rrd (the inverse of RerunSink's layout).

    `t` comes back rounded to the nanosecond (the timeline's resolution).
    """
    scalars = read_rrd_scalars(path)
    out: dict[str, np.ndarray] = {}
    for group in entity_groups(columns):
        if group.entity not in scalars:
            continue
        t, values = scalars[group.entity]
        out.setdefault("t", t)
        for k, name in enumerate(group.columns):
            out[name] = values[:, k]
    return out
