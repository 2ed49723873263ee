"""CPU added to the loop thread per cycle by telemetry, at 1 kHz in real time.

For each configuration, a paced 1 kHz loop fills a row and hands it to the sink; the time spent in
the sink call (perf_counter around it) is the cost to the loop. Printed: median, p99 and max in
microseconds, plus the loop thread's CPU time per cycle (thread_time) and the sink's drop count.
The reference is the naive way: `rr.set_time` plus one `rr.log(Scalars)` per column per cycle.

Run: /work/venv/bin/python benchmarks/bench_telemetry.py [--seconds S]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
import uuid
from collections.abc import Callable
from pathlib import Path

import numpy as np
import rerun as rr

from hil.clock import RealClock
from hil.telemetry import CYCLE_COLUMNS, MultiSink, NullSink, RunRecorder
from hil.telemetry.rerun_sink import RerunSink


def paced(
    call: Callable[[np.ndarray], None], seconds: float, rate: float = 1000.0
) -> tuple[np.ndarray, np.ndarray]:
    """Per-cycle cost of `call(row)`: wall time (s) and the calling thread's CPU time (s)."""
    clock = RealClock()
    n = int(seconds * rate)
    cost = np.empty(n)
    row = np.zeros(len(CYCLE_COLUMNS))
    rng = np.random.default_rng(0)
    noise = rng.normal(size=(1024, len(CYCLE_COLUMNS)))
    cpu = np.empty(n)
    t_next = clock.now()
    for i in range(n):
        t_next += 1.0 / rate
        clock.sleep_until(t_next)
        row[:] = noise[i & 1023]
        row[0] = i / rate
        c = time.thread_time_ns()
        a = time.perf_counter()
        call(row)
        cost[i] = time.perf_counter() - a
        cpu[i] = (time.thread_time_ns() - c) * 1e-9
    return cost, cpu


def naive_logger(path: Path) -> tuple[Callable[[np.ndarray], None], rr.RecordingStream]:
    rec = rr.RecordingStream("tbg-hil-bench", recording_id=uuid.uuid4())
    rec.save(path)
    names = CYCLE_COLUMNS[1:]

    def log(row: np.ndarray) -> None:
        rec.set_time("sim_time", duration=float(row[0]))
        for k, name in enumerate(names, start=1):
            rec.log(f"naive/{name}", rr.Scalars(row[k]))

    return log, rec


def report(label: str, cost: np.ndarray, cpu: np.ndarray, dropped: int | str = "-") -> None:
    us = cost * 1e6
    cpu_us = cpu * 1e6
    print(
        f"{label:44s} wall median {np.median(us):7.2f} p99 {np.percentile(us, 99):8.2f} max {us.max():9.1f}"
        f" | CPU median {np.median(cpu_us):7.2f} p99 {np.percentile(cpu_us, 99):8.2f} us | dropped {dropped}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0)
    args = ap.parse_args()
    s = args.seconds
    print(f"telemetry cost in the loop thread, {s:g} s at 1 kHz each, {len(CYCLE_COLUMNS)} columns per cycle")
    with tempfile.TemporaryDirectory() as tmp, open(os.devnull, "w") as quiet:
        d = Path(tmp)
        null = NullSink()
        report("off (NullSink)", *paced(null.append, s))

        rec = RunRecorder(d / "a.parquet")
        c = paced(rec.append, s)
        rec.close()
        report("Parquet recording (RunRecorder)", *c, rec.dropped)

        sink = RerunSink("save", str(d / "b.rrd"), theta_d=np.pi, out=quiet)
        c = paced(sink.append, s)
        sink.close()
        report("Rerun streaming, save .rrd", *c, sink.dropped)

        sink = RerunSink("serve", "127.0.0.1:19877", theta_d=np.pi, web_viewer=False, out=quiet)
        c = paced(sink.append, s)
        sink.close()
        report("Rerun streaming, serve (gRPC, no viewer)", *c, sink.dropped)

        rec = RunRecorder(d / "c.parquet")
        sink = RerunSink("save", str(d / "c.rrd"), theta_d=np.pi)
        both = MultiSink([rec, sink])
        c = paced(both.append, s)
        both.close()
        report("recording + Rerun save (MultiSink)", *c, both.dropped)

        log, naive = naive_logger(d / "naive.rrd")
        c = paced(log, s)
        naive.flush()
        naive.disconnect()
        report(f"naive: rr.log per scalar per cycle ({len(CYCLE_COLUMNS) - 1} logs)", *c)


if __name__ == "__main__":
    main()
