"""How much of a paced 1 kHz recording a SIGKILL loses, in real time (the figure behind the recorder's
"at most one flush_interval plus the batch in flight"; tests/hil/test_telemetry_recorder.py checks the
deterministic part, that every flushed row survives). Printed, not asserted.

Run: python benchmarks/bench_recorder_kill.py [--runs N] [--rows N] [--seed S]

Each kill lands at a seeded random point between `rows` / 4 and `rows` paced rows (not always on the same
phase of the 20 ms flush), and the loss is the time between the last row appended and the last row on
disk. The figure is the max over all runs (issue 26: at least 50), with the median and p99, and the count
of kills that lost more than the 100 ms design bound.
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from hil.telemetry import load_recording

CHILD = r"""
import sys, numpy as np
from hil.clock import RealClock
from hil.telemetry import CYCLE_COLUMNS, RunRecorder
progress = np.memmap(sys.argv[2], dtype=np.float64, mode="r+", shape=(2,))
rec = RunRecorder(sys.argv[1])
clock = RealClock()
row = np.zeros(len(CYCLE_COLUMNS))
i = 0
while True:
    clock.sleep_until(i * 1e-3)
    row[0] = clock.now()
    row[1] = i
    rec.append(row)
    progress[0] = i + 1
    progress[1] = row[0]
    i += 1
"""


def one_kill(tmp: Path, rows: int) -> tuple[int, float]:
    """(rows appended, seconds of recording lost) for one kill after about `rows` paced rows."""
    path, script, prog = tmp / "run.parquet", tmp / "child.py", tmp / "progress.bin"
    script.write_text(CHILD)
    progress = np.memmap(prog, dtype=np.float64, mode="w+", shape=(2,))
    child = subprocess.Popen([sys.executable, str(script), str(path), str(prog)])
    try:
        deadline = time.monotonic() + 60
        while progress[0] < rows and child.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)
        child.send_signal(signal.SIGKILL)
        child.wait()
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    appended, t_last = int(progress[0]), float(progress[1])
    data = load_recording(path)
    return appended, t_last - float(data["t"][-1])


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--rows", type=int, default=800)
    ap.add_argument("--seed", type=int, default=26)
    args = ap.parse_args(argv if argv is not None else [])
    rng = np.random.default_rng(args.seed)
    lost = []
    t0 = time.monotonic()
    for _ in range(args.runs):
        with tempfile.TemporaryDirectory() as d:
            lost.append(one_kill(Path(d), int(rng.integers(args.rows // 4, args.rows + 1)))[1])
    ms = 1e3 * np.array(lost)
    print(
        f"   SIGKILL at a random point of <= {args.rows} paced rows, {args.runs} kills in "
        f"{time.monotonic() - t0:.0f} s: lost median {np.median(ms):.1f} ms, "
        f"p99 {np.percentile(ms, 99):.1f} ms, "
        f"max {ms.max():.1f} ms; {int(np.sum(ms > 100))} over the 100 ms design bound "
        "(20 ms interval + the batch in flight)"
    )


if __name__ == "__main__":
    main(sys.argv[1:])
