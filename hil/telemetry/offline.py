"""Rerun for commands that have their data as whole arrays (simulate, compare) or sample it themselves
(emulate): the `--rerun` option, a sink without the cycle layout, sends on any timeline, and the views.

The streaming `RerunSink` of `hil.telemetry.rerun_sink` opens the recording (spawn / connect / serve /
save, its fall-backs and its bounded close); here it is built with no cycle columns and no blueprint, and
the data goes out as one `send_columns` per plot. Nothing in this module imports rerun at import time,
so that registering `--rerun` costs the CLI's start-up nothing, and with "off" rerun is never loaded.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Mapping, Sequence
from typing import IO, Any

import numpy as np

from hil.telemetry.rerun_spec import RerunSpec, add_rerun_argument, default_rerun_mode, parse_rerun_spec

SIM_ROOT = "simulate"
COMPARE_ROOT = "compare"
SWEEP_TIMELINE = "x1_0_milli"  # compare: sequence index round(1000 * x1(0)), see `sweep_indexes`
SWEEP_SCALE = 1000


def add_rerun_option(parser: Any) -> None:
    """`--rerun MODE[=TARGET]` (see `hil.telemetry.rerun_spec`)."""
    add_rerun_argument(parser)


def rerun_spec(text: str | None, env: Mapping[str, str] = os.environ) -> RerunSpec | None:
    """The parsed `--rerun` value, or None for off (given, or the default on CI and without a display);
    bad input is a `UserError`. Call it before any long computation, so that a typo fails at once."""
    spec = parse_rerun_spec(text, env)
    return None if spec.mode == "off" else spec


def default_is_off(env: Mapping[str, str] = os.environ) -> bool:
    """True where `--rerun` defaults to off: on CI, or without a display."""
    return default_rerun_mode(env) == "off"


def open_rerun(spec: Any, app_id: str, out: IO[str] | None = None) -> Any:
    """A `RerunSink` for `spec` with no cycle columns and no cycle blueprint, or None when off.

    With off nothing of rerun's is imported or built (the caller skips every send).
    """
    if spec is None or spec.mode == "off":
        return None
    from hil.telemetry.rerun_sink import RerunSink

    return RerunSink(spec.mode, spec.target, app_id=app_id, columns=("t",), blueprint=False, out=out)


def send_scalars(
    sink: Any,
    entity: str,
    indexes: Sequence[Any],
    values: np.ndarray,
    names: Sequence[str] | None = None,
) -> None:
    """One `send_columns` of `values` ((n,) or (n, k), k named series) against the given time columns."""
    import rerun as rr

    values = np.asarray(values, dtype=np.float64)
    if names is not None:
        sink.rec.log(entity, rr.SeriesLines(names=list(names)), static=True)
    sink.rec.send_columns(entity, indexes=list(indexes), columns=rr.Scalars.columns(scalars=values))


def send_markdown(sink: Any, entity: str, text: str) -> None:
    """A static markdown document (summaries, tuned gains)."""
    import rerun as rr

    sink.rec.log(entity, rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)


def send_blueprint(sink: Any, blueprint: Any) -> None:
    sink.rec.send_blueprint(blueprint)


def finish(sink: Any, out: IO[str] | None = None, wait: threading.Event | None = None) -> None:
    """Close the sink; a `serve` sink first keeps serving until Ctrl-C or SIGTERM.

    An offline command has sent everything by now, but a gRPC server lives only as long as this
    process: exiting at once would leave a viewer nothing to connect to. `wait` replaces the signals
    (for callers not on the main thread).
    """
    if sink.mode == "serve":
        out = out if out is not None else sys.stderr
        print("rerun: all data sent; serving it until Ctrl-C", file=out, flush=True)
        _hold(wait)
    sink.close()


def _hold(wait: threading.Event | None) -> None:
    if wait is not None:
        wait.wait()
        return
    done = threading.Event()

    def stop(signum: int, frame: object) -> None:
        done.set()

    old = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        while not done.wait(0.2):
            pass
    finally:
        for s, h in old.items():
            signal.signal(s, h)


# --- simulate -------------------------------------------------------------------------------------------
def log_simulation(
    sink: Any, t: np.ndarray, e: np.ndarray, e_ref: np.ndarray, u: np.ndarray, u_ff: np.ndarray, summary: str
) -> None:
    """The states e_j against the references (H(t) e_i)_j (paper (1), Sec. III) and the input u beside
    its reference K_t(t) e_i, on `sim_time`: one entity (and one send) per plot."""
    from hil.telemetry.rerun_sink import log_series

    n = e.shape[1]
    for j in range(n):
        names = [f"e{j + 1}", f"(H(t) e_i)_{j + 1}"]
        log_series(sink, f"{SIM_ROOT}/e{j + 1}", t, np.stack([e[:, j], e_ref[:, j]], 1), names)
    log_series(sink, f"{SIM_ROOT}/u", t, np.stack([u, u_ff], 1), ["u", "K_t(t) e_i (reference input)"])
    send_markdown(sink, f"{SIM_ROOT}/summary", summary)
    send_blueprint(sink, simulation_blueprint(n))


def simulation_blueprint(n: int) -> Any:
    """States in the left column (one plot each), u and the summary in the right."""
    import rerun.blueprint as rrb

    from hil.telemetry.blueprint import TIMELINE

    states = [
        rrb.TimeSeriesView(origin=f"{SIM_ROOT}/e{j + 1}", name=f"e{j + 1} and its reference")
        for j in range(n)
    ]
    right = rrb.Vertical(
        rrb.TimeSeriesView(origin=f"{SIM_ROOT}/u", name="input u"),
        rrb.TextDocumentView(origin=f"{SIM_ROOT}/summary", name="summary"),
        row_shares=[3, 1],
    )
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Vertical(*states), right),
        rrb.TimePanel(timeline=TIMELINE, state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )


# --- compare --------------------------------------------------------------------------------------------
def sweep_indexes(x1: np.ndarray) -> list[Any]:
    """The sweep's two index columns: `x1_0_milli` (a sequence, round(1000 x1(0)), the axis the blueprint
    plots against) and `sim_time` carrying x1(0) itself as seconds, so that `read_rrd_scalars` (and any
    reader of the project's timeline) recovers the exact x1(0) of each sample."""
    import rerun as rr

    from hil.telemetry.blueprint import TIMELINE

    x1 = np.asarray(x1, dtype=np.float64)
    seq = np.round(x1 * SWEEP_SCALE).astype(np.int64)
    return [rr.TimeColumn(SWEEP_TIMELINE, sequence=seq), rr.TimeColumn(TIMELINE, duration=x1)]


def log_comparison(
    sink: Any,
    x1: np.ndarray,
    labels: Sequence[str],
    settling_time: np.ndarray,
    max_abs_u: np.ndarray,
    gains_markdown: str,
) -> None:
    """Fig. 1 as plots (paper Sec. IV.A.1): settling time and max |u| (also as log10, the viewer has no
    log axis) against x1(0), one series per controller; NaN (never settled) leaves a gap."""
    idx = sweep_indexes(x1)
    send_scalars(sink, f"{COMPARE_ROOT}/settling_time", idx, settling_time, labels)
    send_scalars(sink, f"{COMPARE_ROOT}/max_abs_u", idx, max_abs_u, labels)
    with np.errstate(divide="ignore", invalid="ignore"):
        log_u = np.log10(max_abs_u)
    send_scalars(sink, f"{COMPARE_ROOT}/log10_max_abs_u", idx, log_u, labels)
    send_markdown(sink, f"{COMPARE_ROOT}/gains", gains_markdown)
    send_blueprint(sink, comparison_blueprint())


def comparison_blueprint() -> Any:
    import rerun.blueprint as rrb

    x_axis = f"against x1(0) (timeline {SWEEP_TIMELINE} = 1000 x1(0))"
    plots = rrb.Vertical(
        rrb.TimeSeriesView(origin=f"{COMPARE_ROOT}/settling_time", name=f"settling time (s) {x_axis}"),
        rrb.Tabs(
            rrb.TimeSeriesView(origin=f"{COMPARE_ROOT}/log10_max_abs_u", name="log10 max |u|"),
            rrb.TimeSeriesView(origin=f"{COMPARE_ROOT}/max_abs_u", name="max |u|"),
        ),
    )
    return rrb.Blueprint(
        rrb.Horizontal(plots, rrb.TextDocumentView(origin=f"{COMPARE_ROOT}/gains", name="tuned gains")),
        rrb.TimePanel(timeline=SWEEP_TIMELINE, state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )
