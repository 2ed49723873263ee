"""Live Rerun streaming: what the viewer gets matches the recording, and a bad viewer never hurts the run."""

from __future__ import annotations

import io
import socket
import threading
from pathlib import Path

import numpy as np
import psutil
import pytest
from rerun.chunk import RrdReader

from hil.errors import UserError
from hil.telemetry import CYCLE_COLUMNS, MultiSink, NullSink, Phase, RunRecorder, load_recording
from hil.telemetry.rerun_sink import (
    RerunSink,
    RerunSpec,
    default_rerun_mode,
    log_series,
    make_rerun_sink,
    parse_rerun_spec,
    read_rrd_scalars,
    rrd_cycle_columns,
)

WIDTH = len(CYCLE_COLUMNS)
I_SAT = CYCLE_COLUMNS.index("saturated")


def synthetic_rows(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    rows = rng.normal(size=(n, WIDTH))
    rows[:, 0] = np.arange(n) * 1e-3
    rows[:, 1] = np.linspace(0.0, np.pi, n)
    rows[:, I_SAT] = rng.random(n) < 0.1
    rows[:, CYCLE_COLUMNS.index("state")] = Phase.MOVE
    return rows


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def rrd_rows(path: Path, entity: str, column: str) -> list:
    out: list = []
    for chunk in RrdReader(str(path)).stream():
        if str(chunk.entity_path) == "/" + entity:
            batch = chunk.to_record_batch()
            if column in batch.schema.names:
                out.extend(batch.column(column).to_pylist())
    return out


def test_saved_rrd_matches_the_parquet_recording_of_the_same_run(tmp_path: Path) -> None:
    rows = synthetic_rows(3000)
    rec = RunRecorder(tmp_path / "run.parquet")
    live = RerunSink("save", str(tmp_path / "run.rrd"), theta_d=np.pi, pendulum_length=0.2)
    sink = MultiSink([rec, live])
    row = np.empty(WIDTH)
    for i, r in enumerate(rows):
        row[:] = r
        sink.append(row)
        if i % 1000 == 0:
            sink.event(r[0], f"event {i}", "error" if i else "info")
    sink.close()

    parquet = load_recording(tmp_path / "run.parquet")
    viewer = rrd_cycle_columns(tmp_path / "run.rrd")
    assert set(viewer) == set(CYCLE_COLUMNS)
    for name in CYCLE_COLUMNS:
        assert len(viewer[name]) == len(parquet[name]) == 3000, name
        if name == "t":  # the timeline stores integer nanoseconds
            np.testing.assert_allclose(viewer[name], parquet[name], atol=1e-9, rtol=0)
        else:
            np.testing.assert_array_equal(viewer[name], parquet[name], err_msg=name)

    scalars = read_rrd_scalars(tmp_path / "run.rrd")
    _, duty_sat = scalars["plots/duty/saturated_marks"]
    sat = parquet["saturated"] > 0.5
    np.testing.assert_array_equal(duty_sat[:, 0], parquet["duty"][sat])
    assert np.all(scalars["plots/theta/target"][1] == np.pi)

    # The pendulum at 50 Hz: one frame per 20 ms of cycles, the bob l away from the pivot at theta.
    bobs = np.array([p[0] for p in rrd_rows(tmp_path / "run.rrd", "pendulum/bob", "Points3D:positions")])
    assert len(bobs) == 3000 // 20
    theta = parquet["theta"][::20]
    np.testing.assert_allclose(bobs[:, 0], 0.2 * np.sin(theta), atol=1e-6)
    np.testing.assert_allclose(bobs[:, 2], -0.2 * np.cos(theta), atol=1e-6)

    texts = [row[0] for row in rrd_rows(tmp_path / "run.rrd", "events", "TextLog:text")]
    assert texts == ["event 0", "event 1000", "event 2000"]
    assert RrdReader(str(tmp_path / "run.rrd")).blueprints(), "the blueprint is sent with the data"
    assert live.stats().sent == 3000 and live.dropped == 0


class BlockingSink(RerunSink):
    """A real sink whose sender blocks on its first batch, as if the viewer side had hung."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        self.entered = threading.Event()
        self.release = threading.Event()
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]

    def _send_batch(self, rows: np.ndarray, events: list) -> None:
        self.entered.set()
        self.release.wait()
        super()._send_batch(rows, events)


def test_a_stalled_sender_drops_and_counts_while_the_recording_stays_complete(tmp_path: Path) -> None:
    rows = synthetic_rows(2001, seed=3)
    rec = RunRecorder(tmp_path / "run.parquet")
    stalled = BlockingSink("save", str(tmp_path / "s.rrd"), capacity=256, out=io.StringIO())
    sink = MultiSink([rec, stalled])
    sink.append(rows[0])
    assert stalled.entered.wait(30), "the sender never took the first row"
    for r in rows[1:]:
        sink.append(r)  # must return although the sender is stuck: a hang here fails by timeout
    assert stalled.dropped == 2000 - 256
    stalled.release.set()
    sink.close()
    assert stalled.stats().sent == 1 + 256
    data = load_recording(tmp_path / "run.parquet")
    np.testing.assert_array_equal(data["theta"], rows[:, 1])


def test_an_unreachable_viewer_leaves_the_run_and_recording_untouched(tmp_path: Path) -> None:
    rows = synthetic_rows(3000, seed=4)
    rec = RunRecorder(tmp_path / "run.parquet")
    err = io.StringIO()
    dead = RerunSink("connect", f"rerun+http://127.0.0.1:{free_port()}/proxy", out=err)
    sink = MultiSink([rec, dead])
    for r in rows:
        sink.append(r)
    sink.event(2.999, "safe stop", "info")
    dead.close(timeout=0.5)
    sink.close()
    data = load_recording(tmp_path / "run.parquet")
    assert len(data["t"]) == 3000
    np.testing.assert_array_equal(data["tau"], rows[:, CYCLE_COLUMNS.index("tau")])
    assert dead.dropped == 0
    assert dead.stats().send_errors >= 1 and "send errors" in err.getvalue()  # the user is told, once


def test_serve_binds_localhost_only_by_default(tmp_path: Path) -> None:
    port = free_port()
    out = io.StringIO()
    sink = RerunSink("serve", str(port), web_viewer=False, out=out)
    try:
        listening = [
            c.laddr
            for c in psutil.net_connections(kind="tcp")
            if c.status == psutil.CONN_LISTEN and c.laddr and c.laddr.port == port
        ]
        assert listening and all(a.ip == "127.0.0.1" for a in listening)
        assert f"127.0.0.1:{port}/proxy" in out.getvalue()
        sink.append(synthetic_rows(1)[0])
    finally:
        sink.close()


def test_spawn_without_a_display_says_so_and_serves(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    out = io.StringIO()
    port = free_port()
    sink = RerunSink("spawn", str(port), web_viewer=False, out=out)
    sink.close()
    lines = out.getvalue().splitlines()
    assert "no display" in lines[0] and sink.mode == "serve" and str(port) in lines[1]


def test_log_series_sends_whole_arrays(tmp_path: Path) -> None:
    t = np.linspace(0.0, 3.0, 301)
    values = np.column_stack([np.sin(t), np.cos(t)])
    live = RerunSink("save", str(tmp_path / "sim.rrd"), blueprint=False)
    log_series(MultiSink([live, NullSink()]), "sim/e", t, values, names=["e1", "e2"])
    log_series(NullSink(), "sim/e", t, values)  # logging off: nothing, no error
    live.close()
    t_back, v_back = read_rrd_scalars(tmp_path / "sim.rrd")["sim/e"]
    np.testing.assert_allclose(t_back, t, atol=1e-9)
    np.testing.assert_array_equal(v_back, values)
    with pytest.raises(ValueError, match="times"):
        log_series(live, "x", t, values[:-1])


@pytest.mark.parametrize(
    ("text", "spec"),
    [
        ("off", RerunSpec("off")),
        ("serve", RerunSpec("serve")),
        ("serve=0.0.0.0:9000", RerunSpec("serve", "0.0.0.0:9000")),
        (
            "connect=rerun+http://10.0.0.2:9876/proxy",
            RerunSpec("connect", "rerun+http://10.0.0.2:9876/proxy"),
        ),
        ("run.rrd", RerunSpec("save", "run.rrd")),
        ("save=run.rrd", RerunSpec("save", "run.rrd")),
    ],
)
def test_rerun_option_parses(text: str, spec: RerunSpec) -> None:
    assert parse_rerun_spec(text) == spec


@pytest.mark.parametrize(
    ("text", "hint"),
    [
        ("plot", "unknown mode"),
        ("save", r"\.rrd"),
        ("save=/no/such/dir/run.rrd", "does not exist"),
        ("connect=http://host:9876", "rerun\\+http://"),
        ("serve=localhost:99999", "PORT in 1..65535"),
    ],
)
def test_bad_rerun_options_say_how_to_fix_them(text: str, hint: str) -> None:
    with pytest.raises(UserError, match=hint):
        parse_rerun_spec(text)


def test_default_mode_is_off_without_display_or_on_ci() -> None:
    assert default_rerun_mode({}) == "off"
    assert default_rerun_mode({"DISPLAY": ":0", "CI": "true"}) == "off"
    assert default_rerun_mode({"WAYLAND_DISPLAY": "wayland-0"}) == "spawn"
    assert parse_rerun_spec(None, env={}) == RerunSpec("off")
    assert isinstance(make_rerun_sink("off", None), NullSink)
