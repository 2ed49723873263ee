"""`tbg-hil run`: the paper's pendulum experiment (Sec. IV.B) on the emulator or the real servo.

With a `[comparison]` section (configs/paper_fig4.toml) the same experiment runs again with each listed law
(Polyakov's), each a full run of its own (connect .. safe stop), once the TBG run has ended normally;
`--plot DIR` then writes the paper's Fig. 4 (b) and (c) side by side (hil.figures.fig4)."""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
from pathlib import Path
from typing import Any

from hil import jsonout
from hil.config.app import AppConfig, load_config, with_overrides
from hil.config.overrides import looks_like_override
from hil.errors import UserError
from hil.figures import check_plot_target
from hil.figures.fig4 import plot_fig4, plot_run
from hil.identify.report import params_overrides
from hil.runtime.outcome import PROCESS, ExitReason
from hil.runtime.run import RunResult
from hil.telemetry.recorder import check_record_target
from hil.telemetry.rerun_spec import add_rerun_argument, parse_rerun_spec
from hil.wiring.experiment import RunOptions, build_experiment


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
    p.add_argument(
        "overrides",
        nargs="*",
        help="section.key=value overrides, anywhere among the flags, e.g. experiment.tau_s=2",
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
    p.add_argument(
        "--overwrite", action="store_true", help="let --record replace an existing recording and summary"
    )
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    add_rerun_argument(p)
    p.add_argument("--force", action="store_true", help="run even if the feasibility check fails (warns)")
    p.add_argument("--plot", metavar="DIR", help="write the run's figure(s) to DIR (needs matplotlib)")
    p.add_argument("--params", metavar="FILE", help="identified parameters (tbg-hil identify --out FILE)")
    p.set_defaults(func=handle)


def _options(args: argparse.Namespace) -> RunOptions:
    rerun = target = None
    if args.rerun is not None:  # otherwise [recording] rerun of the config decides (default off)
        spec = parse_rerun_spec(args.rerun)
        rerun, target = spec.mode, spec.target
    if args.duration is not None and not (args.duration > 0 and math.isfinite(args.duration)):
        raise UserError(f"--duration {args.duration}: use a positive number of seconds, e.g. --duration 5")
    return RunOptions(
        port=args.port,
        emulator=args.emulator,
        virtual_time=args.virtual_time,
        duration=args.duration,
        record=args.record,
        overwrite=args.overwrite,
        rerun=rerun,
        rerun_target=target,
        force=args.force,
    )


def _fmt(x: Any, spec: str, unit: str = "") -> str:
    if isinstance(x, list | tuple):  # one value per joint
        return "[" + ", ".join(_fmt(v, spec) for v in x) + "]" + unit
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:{spec}}{unit}"


def _hold_line(h: dict[str, Any] | None) -> list[str]:
    if not h:
        return []
    return [
        f"hold, last {h['window_s']:.2f} s: tau {h['tau_pp'] * 1e3:.2f} mN m and PWM "
        f"{_fmt(h.get('pwm_pp'), '.0f')} counts peak to peak, per-cycle torque step p99 "
        f"{h['tau_step_p99'] * 1e3:.2f} mN m (max {h['tau_step_max'] * 1e3:.2f})"
    ]


def format_summary(s: dict[str, Any]) -> str:
    """The readable summary printed at the end of a run."""
    loop = s.get("loop", {})
    fe = s.get("final_error") or {}
    reason = s["exit_reason"]
    if reason == "completed":
        verdict = "target: MET (every move settled within tau_s and ended on target)"
    elif reason == "missed_target":
        verdict = "target: MISSED"
    else:
        verdict = f"target: not reached (the run ended early: {reason})" if reason != "duration" else ""
    stop = s.get("safe_stop")
    lines = [
        f"exit: {reason} ({s['detail']})",
        *([verdict] if verdict else []),
        *(
            ["safe stop: NOT CONFIRMED by the servo: CHECK IT NOW; " + "; ".join(stop["failures"])]
            if stop is not None and not stop["confirmed"] and stop.get("torque_sent", True)
            else []
        ),
        f"tau_s {_fmt(s.get('tau_s'), '.3f', ' s')}, "
        f"settling time {_fmt(s.get('settling_time'), '.3f', ' s')}"
        f" (within tau_s: {'yes' if s.get('settled_within_tau_s') else 'no'})",
        f"final error {_fmt(fe.get('angle'), '.4f', ' rad')}, {_fmt(fe.get('speed'), '.4f', ' rad/s')}",
        f"peak torque {_fmt(s.get('peak_torque'), '.3f', ' N m')} "
        f"(clamp {_fmt(s.get('torque_clamp'), '.2f', ' N m')})",
        *_hold_line(s.get("hold")),
        f"loop: {loop.get('cycles', 0)} cycles, period p50 {_fmt(loop.get('period_p50_us'), '.0f')} us, "
        f"p99 {_fmt(loop.get('period_p99_us'), '.0f')} us, max {_fmt(loop.get('period_max_us'), '.0f')} us, "
        f"overruns {loop.get('overruns', 0)}",
    ]
    segs = [g for g in s.get("segments", []) if g.get("phase") == "MOVE"]
    if len(segs) > 1:
        lines.append(
            "moves: "
            + "; ".join(
                f"q0 {g['target'] + g['e_i'][0]:.2f} rad settled {_fmt(g.get('settling_time'), '.3f', ' s')}"
                for g in segs
            )
        )
    if (stop or {}).get("confirmed"):  # an unconfirmed stop has its own line above
        lines.append(_stop_line(stop))
    for note in s.get("notes", []):
        lines.append(f"note: {note}")
    if s.get("recording"):
        saved = s.get("recording_rows_saved")
        lines.append(f"recording: {s['recording']}" + ("" if saved is None else f" ({saved} rows saved)"))
    return "\n".join(lines)


def _stop_line(stop: dict[str, Any]) -> str:
    """Said only when the servo confirmed torque off (read back), with any step that needed a retry."""
    steps = stop.get("failures") or []
    tail = f", after {len(steps)} failed step(s): " + "; ".join(steps) if steps else ""
    return "safe stop: confirmed (torque off read back)" + tail


def _comparison_options(options: RunOptions, law: str) -> RunOptions:
    """A comparison run records next to the main recording (NAME.LAW.parquet) and does not stream."""
    record = options.record
    if record:
        p = Path(record)
        record = str(p.with_name(f"{p.stem}.{law}{p.suffix or '.parquet'}"))
    return RunOptions(
        port=options.port,
        emulator=options.emulator,
        virtual_time=options.virtual_time,
        duration=options.duration,
        record=record,
        overwrite=options.overwrite,
        rerun="off",
        force=options.force,
    )


def _execute(cfg: AppConfig, options: RunOptions, args: argparse.Namespace, log: Any, label: str) -> Any:
    experiment = build_experiment(cfg, options, log=log)
    if not args.json:
        where = options.port or (
            "hardware " + cfg.experiment.port if experiment.emulator is None else "emulator"
        )
        clock = "virtual time" if options.virtual_time else "real time"
        print(f"tbg-hil run: {cfg.source}{label} on {where}, {clock}", flush=True)
    result: RunResult = experiment.execute()
    summary = dict(result.summary)
    if experiment.recorder is not None:
        stats = experiment.recorder.stats()
        summary["recording"] = stats["path"]
        summary["recording_rows_saved"] = stats["rows_saved"]
    return result, summary


def handle(args: argparse.Namespace) -> int:
    config, overrides = args.config, list(args.overrides or [])
    if config is not None and looks_like_override(config) and not Path(config).exists():
        config, overrides = None, [config, *overrides]  # `tbg-hil run experiment.tau_s=2`
    if args.params:  # the identified fragment first: the command line's own overrides still win
        overrides = [*params_overrides(args.params), *overrides]
    cfg = load_config(config, overrides)
    options = _options(args)
    for law in cfg.comparison.laws if options.record else ():  # refused before the first run arms
        check_record_target(Path(_comparison_options(options, law).record or ""), options.overwrite)
    if args.plot:  # before the run: a missing matplotlib or an unwritable DIR fails now, not after it
        check_plot_target(args.plot, "--plot", directory=True)

    def log(msg: str) -> None:
        # the run calls this on warnings, also during safe stop: a closed stderr (`2>&1 | head`) must
        # not raise into it
        with contextlib.suppress(OSError):
            print(f"tbg-hil run: {msg}", file=sys.stderr, flush=True)

    result, summary = _execute(cfg, options, args, log, "")
    if result.reason in (ExitReason.INFEASIBLE, ExitReason.SETUP_ERROR):
        if args.json:
            _print_json(summary, {}, result.exit_code)
        raise UserError(result.detail)
    if not args.json:
        print(format_summary(summary), flush=True)
    exit_code = result.exit_code
    compared: dict[str, RunResult] = {}
    summaries: dict[str, dict[str, Any]] = {}
    skipped: list[dict[str, str]] = []
    for law in cfg.comparison.laws:
        why = _skip_reason(exit_code)
        if why is not None:  # an interrupted or faulty run does not go on to the comparison
            skipped.append({"phase": f"comparison {law}", "reason": why})
            log(f"comparison {law}: skipped, not armed: {why}")
            continue
        c_res, c_sum = _execute(cfg_for(cfg, law), _comparison_options(options, law), args, log,
                                f" [comparison {law}]")  # fmt: skip
        if PROCESS.stop_requested and not c_res.torque_sent:  # the request came while it was being built
            skipped.append({"phase": f"comparison {law}", "reason": _skip_reason(0) or ""})
            log(f"comparison {law}: skipped, not armed: {_skip_reason(0)}")
            continue
        compared[law], summaries[law] = c_res, c_sum
        if not args.json and c_res.reason not in (ExitReason.SETUP_ERROR, ExitReason.INFEASIBLE):
            print(format_summary(c_sum), flush=True)
        if c_res.exit_code != 0:
            exit_code = c_res.exit_code
            if c_res.reason in (ExitReason.SETUP_ERROR, ExitReason.INFEASIBLE):
                log(f"comparison {law}: {c_res.detail}")
    if skipped:
        summary["skipped"] = skipped
    if args.plot:
        path = plot_fig4(result, compared, args.plot) if compared else plot_run(result, args.plot)
        summary["figures"] = [str(path)]
        if not args.json:
            print(f"figure: {path}")
    if args.json:
        _print_json(summary, summaries, exit_code)
    return exit_code


def cfg_for(cfg: AppConfig, law: str) -> AppConfig:
    return with_overrides(cfg, controller={"law": law})


def _skip_reason(exit_code: int) -> str | None:
    """Why a later run must not arm: a stop request (a signal, at any moment before), or an earlier run
    that did not end normally."""
    if PROCESS.stop_requested:
        return f"{PROCESS.signal_name} received: a stop request ends the process's motion"
    if exit_code != 0:
        return f"an earlier run ended with exit code {exit_code}"
    return None


def _print_json(summary: dict[str, Any], comparisons: dict[str, dict[str, Any]], exit_code: int) -> None:
    """The one JSON object; its top-level `exit_code` is the process's (the one exit-code rule, sealed
    here so that a later signal cannot make them differ)."""
    out = {k: v for k, v in summary.items() if k != "events"}
    if comparisons:
        out["comparison"] = {
            law: {k: v for k, v in s.items() if k != "events"} for law, s in comparisons.items()
        }
    out["exit_code"] = PROCESS.exit_code(exit_code)
    PROCESS.seal()
    print(jsonout.dumps(out), flush=True)
