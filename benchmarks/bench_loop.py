"""The 1 kHz loop in real time against the in-process emulator, beside a naive time.sleep loop.

Both loops do the same work per cycle (one READ through the real driver and dynamixel_sdk into the
emulator, the TBG law, computed torque, one Goal PWM write). The paced loop is `tbg-hil run`'s own
(hil.runtime on absolute deadlines, sleep-then-spin, hardening where permitted); the naive loop
sleeps `period` after its work. Figures: period p50/p99/max, p99 period error, overruns (paced: deadlines
skipped; naive: periods over 2 T), and drift (paced: the last cycle's start against its slot on the
deadline grid; naive: the time its cycles took minus cycles * T).

    /work/venv/bin/python benchmarks/bench_loop.py [seconds]
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

from hil import laws
from hil.clock import RealClock
from hil.config.app import load_config, with_overrides
from hil.models.pendulum import computed_torque_scalar
from hil.wiring import (
    RunOptions,
    TBGCache,
    build_experiment,
    emulator_connect,
    motor_model,
    segments_for,
)


def paced(seconds: float) -> dict[str, float]:
    cfg = load_config(None)
    cfg = with_overrides(cfg, experiment={"hold_s": seconds + 1.0})
    exp = build_experiment(cfg, RunOptions(duration=seconds, emulator=True))
    res = exp.execute()
    t = res.rows[:, 0]
    st = res.stats
    n = t.size
    periods = np.diff(t)
    # drift: where the last cycle started against its slot on the absolute deadline grid
    drift = st.drift_s
    return {
        "cycles": float(n),
        "p50_us": float(np.percentile(periods, 50) * 1e6),
        "p99_us": float(np.percentile(periods, 99) * 1e6),
        "max_us": float(periods.max() * 1e6),
        "err_p99_us": float(np.percentile(np.abs(periods - 1e-3), 99) * 1e6),
        "overruns": float(st.overruns),
        "drift_ms": drift * 1e3,
        "elapsed_s": float(t[-1] - t[0]),
        "reason": res.reason.value,  # type: ignore[dict-item]
        "notes": "; ".join(res.summary.get("notes", [])),  # type: ignore[dict-item]
    }


def naive(seconds: float) -> dict[str, float]:
    cfg = load_config(None)
    clock = RealClock()
    connect, _emu = emulator_connect(cfg, clock, [motor_model(cfg)])
    servo = connect()
    servo.configure()
    st = servo.read_all()[0]
    servo.enable()
    seg = segments_for(cfg)[0]
    model = cfg.model
    t_arm = clock.now()
    q = st.theta - model.mount_angle
    target = seg.target[0]
    entry = laws.get(cfg.controller.law)
    tbg = TBGCache(cfg)(seg.tau_s).shifted(t_arm)
    ctx = laws.LawContext(2, tbg, np.array([q - target, st.dtheta]))
    law = entry.build(cfg.law_params[entry.name], ctx)
    period = 1.0 / cfg.experiment.rate_hz
    n = round(seconds / period) + 1
    starts = np.empty(n)
    try:
        for i in range(n):
            starts[i] = clock.now()
            st = servo.read_all()[0]
            q = st.theta - model.mount_angle
            v = float(law.step(starts[i], np.array([q - target, st.dtheta])))
            servo.command_torques((computed_torque_scalar(model, q, st.dtheta, v),))[0]
            time.sleep(period)
    finally:
        servo.safe_stop()
        servo.close()
    periods = np.diff(starts)
    return {
        "cycles": float(n),
        "p50_us": float(np.percentile(periods, 50) * 1e6),
        "p99_us": float(np.percentile(periods, 99) * 1e6),
        "max_us": float(periods.max() * 1e6),
        "err_p99_us": float(np.percentile(np.abs(periods - period), 99) * 1e6),
        "overruns": float(np.sum(periods > 2 * period)),
        "drift_ms": float(starts[-1] - starts[0] - (n - 1) * period) * 1e3,
        "elapsed_s": float(starts[-1] - starts[0]),
    }


def machine_stalls(seconds: float = 2.0, gap_s: float = 100e-6) -> dict[str, float]:
    """The machine's own baseline: a bare spin loop doing nothing, and the gaps in it longer than
    `gap_s` (preemption, a VM's stolen time). No loop on this machine can beat these figures."""
    gaps = []
    t0 = last = time.perf_counter()
    while last - t0 < seconds:
        t = time.perf_counter()
        if t - last > gap_s:
            gaps.append(t - last)
        last = t
    return {
        "gaps": float(len(gaps)),
        "lost_pct": 100.0 * sum(gaps) / seconds,
        "max_ms": 1e3 * max(gaps, default=0.0),
    }


def main(seconds: float = 10.0) -> None:
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"bench_loop: {seconds:g} s at 1 kHz, real time, in-process emulator, real driver; load {load:.2f}")
    m = machine_stalls()
    print(
        f"machine baseline (bare spin loop, 2 s): {m['gaps']:.0f} gaps > 100 us, "
        f"{m['lost_pct']:.1f} % of the time "
        f"lost, longest {m['max_ms']:.1f} ms"
    )
    a = paced(seconds)
    b = naive(seconds)
    print(f"{'':24s}{'tbg-hil loop':>16s}{'naive sleep':>16s}")
    for key, label in [
        ("cycles", "cycles"),
        ("p50_us", "period p50 [us]"),
        ("p99_us", "period p99 [us]"),
        ("max_us", "period max [us]"),
        ("err_p99_us", "|period-T| p99 [us]"),
        ("overruns", "overruns"),
        ("drift_ms", "drift [ms]"),
        ("elapsed_s", "elapsed [s]"),
    ]:
        print(f"{label:24s}{a[key]:16.1f}{b[key]:16.1f}")
    print(f"paced run ended: {a['reason']}")
    if a["notes"]:
        print(f"notes: {a['notes']}")


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 10.0)
