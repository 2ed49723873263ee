"""`tbg-hil run`: the paper's pendulum experiment (Sec. IV.B) on the emulator or the real servo."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from hil.config import load_config
from hil.errors import UserError
from hil.experiment import RunOptions, build_experiment
from hil.lifecycle import ExitReason, RunResult
from hil.telemetry import COLUMN_INDEX

RERUN_MODES = ("off", "save", "serve", "connect", "spawn")


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "run",
        help="run the TBG pendulum experiment (emulator by default, hardware with --port)",
        description=(
            "Run the paper's Sec. IV.B experiment: computed torque + TBG law on the MX-28T pendulum at "
            "1 kHz. Without arguments: configs/pendulum.toml on the in-process emulator in real time."
        ),
    )
    p.add_argument(
        "config", nargs="?", default=None, help="TOML config (default: the packaged pendulum.toml)"
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--port", metavar="DEV", help="serial device of the servo (hardware or an emulator pty)"
    )
    where.add_argument("--emulator", action="store_true", help="use the in-process emulator (the default)")
    p.add_argument("--virtual-time", action="store_true", help="lock-step virtual time, as fast as possible")
    p.add_argument("--duration", type=float, metavar="S", help="stop (normally) S seconds after arming")
    p.add_argument(
        "--record", metavar="PATH", help="record every cycle to PATH (.parquet) and a .json summary"
    )
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument(
        "--rerun", nargs="+", metavar=("MODE", "TARGET"), help=f"stream to Rerun: {', '.join(RERUN_MODES)}"
    )
    p.add_argument("--force", action="store_true", help="run even if the feasibility check fails (warns)")
    p.add_argument("--plot", metavar="DIR", help="write the run's figure(s) to DIR (needs matplotlib)")
    p.set_defaults(func=handle)


def _options(args: argparse.Namespace) -> RunOptions:
    rerun = target = None
    if args.rerun:
        if len(args.rerun) > 2 or args.rerun[0] not in RERUN_MODES:
            raise UserError(
                f"--rerun {' '.join(args.rerun)}: use --rerun MODE [TARGET], MODE one of {RERUN_MODES}"
            )
        rerun = args.rerun[0]
        target = args.rerun[1] if len(args.rerun) == 2 else None
    if args.duration is not None and not (args.duration > 0 and math.isfinite(args.duration)):
        raise UserError(f"--duration {args.duration}: use a positive number of seconds, e.g. --duration 5")
    return RunOptions(
        port=args.port,
        emulator=args.emulator,
        virtual_time=args.virtual_time,
        duration=args.duration,
        record=args.record,
        rerun=rerun,
        rerun_target=target,
        force=args.force,
    )


def _fmt(x: Any, spec: str, unit: str = "") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:{spec}}{unit}"


def format_summary(s: dict[str, Any]) -> str:
    """The readable summary printed at the end of a run."""
    loop = s.get("loop", {})
    fe = s.get("final_error") or {}
    lines = [
        f"exit: {s['exit_reason']} ({s['detail']})",
        f"tau_s {_fmt(s.get('tau_s'), '.3f', ' s')}, "
        f"settling time {_fmt(s.get('settling_time'), '.3f', ' s')}"
        f" (within tau_s: {'yes' if s.get('settled_within_tau_s') else 'no'})",
        f"final error {_fmt(fe.get('angle'), '.4f', ' rad')}, {_fmt(fe.get('speed'), '.4f', ' rad/s')}",
        f"peak torque {_fmt(s.get('peak_torque'), '.3f', ' N m')} "
        f"(clamp {_fmt(s.get('torque_clamp'), '.2f', ' N m')})",
        f"loop: {loop.get('cycles', 0)} cycles, period p50 {_fmt(loop.get('period_p50_us'), '.0f')} us, "
        f"p99 {_fmt(loop.get('period_p99_us'), '.0f')} us, max {_fmt(loop.get('period_max_us'), '.0f')} us, "
        f"overruns {loop.get('overruns', 0)}",
    ]
    for note in s.get("notes", []):
        lines.append(f"note: {note}")
    if s.get("recording"):
        lines.append(f"recording: {s['recording']}")
    return "\n".join(lines)


def plot_run(result: RunResult, out_dir: str) -> Path:
    """The paper's Fig. 4(b) layout: theta(t) and dtheta(t) of every MOVE segment against time since its
    t_i (top), the commanded torque (bottom), tau_s marked. One segment for a single run."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise UserError("--plot needs matplotlib: pip install 'tbg-hil[plots]'") from None
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--plot {out_dir}: cannot create the directory ({exc.strerror})") from None
    rows, col = result.rows, COLUMN_INDEX
    segs = result.summary.get("segments", [])
    moves = [(k, g) for k, g in enumerate(segs) if g["phase"] == "MOVE"]
    fig, (ax_q, ax_u) = plt.subplots(2, 1, sharex=True, figsize=(7.0, 5.5))
    tau_s = None
    for k, g in moves:
        end = segs[k + 1]["row_start"] if k + 1 < len(segs) else rows.shape[0]
        r = rows[g["row_start"] : end]
        t = r[:, col["t"]] - g["t_i"]
        q0 = g["target"] + g["e_i"][0]
        (line,) = ax_q.plot(t, r[:, col["theta"]], label=f"theta, q0 = {q0:.2f} rad")
        ax_q.plot(t, r[:, col["dtheta"]], "--", color=line.get_color(), linewidth=0.8)
        ax_u.plot(t, r[:, col["tau"]], color=line.get_color(), linewidth=0.8)
        tau_s = g["tau_s"]
    if tau_s is not None:
        for ax in (ax_q, ax_u):
            ax.axvline(tau_s, color="k", linewidth=0.6, linestyle=":")
    ax_q.set_ylabel("theta [rad] (solid), dtheta [rad/s] (dashed)")
    ax_q.legend(fontsize=8)
    ax_u.set_ylabel("tau [N m]")
    ax_u.set_xlabel("t - t_i [s]")
    ax_q.set_title(f"TBG pendulum, tau_s = {tau_s} s: {result.reason.value}")
    fig.tight_layout()
    path = out / ("fig4.png" if len(moves) > 1 else "run.png")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _json_default(obj: Any) -> Any:
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if hasattr(obj, "item"):
        return obj.item()
    return str(obj)


def handle(args: argparse.Namespace) -> int:
    cfg = load_config(args.config)
    options = _options(args)

    def log(msg: str) -> None:
        print(f"tbg-hil run: {msg}", file=sys.stderr, flush=True)

    experiment = build_experiment(cfg, options, log=log)
    if not args.json:
        where = options.port or (
            "hardware " + cfg.experiment.port if experiment.emulator is None else "emulator"
        )
        clock = "virtual time" if options.virtual_time else "real time"
        print(f"tbg-hil run: {cfg.source} on {where}, {clock}", flush=True)
    result: RunResult = experiment.execute()
    summary = dict(result.summary)
    if experiment.recorder is not None:
        summary["recording"] = str(experiment.recorder.path)
    if args.plot:
        summary["figures"] = [str(plot_run(result, args.plot))]
    if args.json:
        summary.pop("events", None)
        print(json.dumps(summary, default=_json_default))
    elif result.reason not in (ExitReason.SETUP_ERROR, ExitReason.INFEASIBLE):  # the error line says it
        print(format_summary(summary))
    if result.reason in (ExitReason.INFEASIBLE, ExitReason.SETUP_ERROR):
        raise UserError(result.detail)
    return result.exit_code
