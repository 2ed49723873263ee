"""`tbg-hil identify`: the servo's and the pendulum's parameters, measured on the servo itself
(hil.identify), written as a TOML fragment that `tbg-hil run --params FILE` applies."""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path
from typing import Any

from hil import jsonout
from hil.config.app import load_config
from hil.config.overrides import looks_like_override
from hil.errors import UserError
from hil.identify.experiments import SequenceSpec
from hil.identify.report import estimates, toml_fragment, warnings
from hil.identify.session import ANCHORS, IdentifyOptions, identify
from hil.runtime.outcome import PROCESS
from hil.telemetry.rerun_spec import add_rerun_argument, parse_rerun_spec


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "identify",
        help="measure k_e, friction, mass, damping and rotor inertia on the servo (a TOML fragment for run)",
        description=(
            "A safe sequence of short PWM experiments (bounded duty, the config's angle window and speed "
            "limit every cycle, torque off between them, the run's safe stop at the end), then a least-"
            "squares fit of the controller's motor and pendulum model. Writes [motor], [model] and "
            "[controller] velocity_truncated for `tbg-hil run --params FILE`."
        ),
    )
    p.add_argument(
        "config", nargs="?", default=None, help="TOML config (default: the packaged pendulum.toml)"
    )
    p.add_argument("overrides", nargs="*", help="section.key=value overrides, e.g. limits.speed_max=4")
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--port", metavar="DEV", help="serial device of the servo (hardware or an emulator pty)"
    )
    where.add_argument("--emulator", action="store_true", help="use the in-process emulator (the default)")
    p.add_argument("--virtual-time", action="store_true", help="lock-step virtual time (emulator only)")
    p.add_argument("--out", metavar="FILE.toml", help="write the fragment here (default: print it)")
    p.add_argument("--json", action="store_true", help="print the estimates as one JSON object")
    p.add_argument("--plot", metavar="DIR", help="write DIR/identify.png, the fit against the data")
    add_rerun_argument(p)
    p.add_argument(
        "--max-duty", type=float, default=0.3, metavar="D", help="largest |PWM duty| (default 0.3)"
    )
    p.add_argument("--anchor", choices=ANCHORS, default="motor",
                   help="the torque scale: 'motor' = k_t/R of [motor] (datasheet stall torque, default), "
                   "'mass' = [model] mass weighed on a scale")  # fmt: skip
    p.add_argument("--joint", metavar="NAME", help="which [[joint]] (when the config has several)")
    p.add_argument("--friction", choices=("auto", "coulomb-viscous", "stribeck-load"), default="auto",
                   help="the friction model the fragment carries: 'auto' = the one the held-out data "
                   "support (the richer only if its held-out RMS is 10 %% lower); or force one")  # fmt: skip
    p.set_defaults(func=handle)


def _spec(args: argparse.Namespace) -> SequenceSpec:
    if not (math.isfinite(args.max_duty) and 0.02 <= args.max_duty <= 1.0):
        raise UserError(f"--max-duty {args.max_duty}: use a duty in 0.02..1, e.g. --max-duty 0.3")
    return SequenceSpec(duty_max=args.max_duty)


def _print_table(ests: list[Any], result: Any) -> None:
    print(f"{'key':<24} {'value':>12}  {'95 %':>10}  source")
    for e in ests:
        if e.fixed:
            hw = ""
        elif e.key == "model.mount_angle":  # near 0 a relative interval means nothing
            hw = f"{e.half_width:.2g} rad"
        else:
            hw = f"{100 * e.relative:.2f} %"
        print(f"{e.key:<24} {e.value:>12.5g}  {hw:>10}  {e.source}")
    if result.stiction is not None and math.isfinite(result.stiction.value):
        print(
            f"{'breakaway torque':<24} {result.stiction.value:>12.5g}  {'':>10}  "
            "breakaway steps (not in the model)"
        )
    v = result.velocity
    print(f"velocity check: Present Velocity {v.offset_lsb:+.2f} LSB against the position "
          f"({'truncates' if v.truncated else 'rounds'}; {v.runs} runs, {v.seconds:.1f} s)")  # fmt: skip


def _rerun(spec: Any, result: Any) -> None:
    from hil.telemetry.rerun_sink import make_rerun_sink

    sink = make_rerun_sink(
        spec.mode, spec.target, theta_d=0.0, pendulum_length=result.model.length, columns=("t",)
    )
    from hil.figures.identify import log_rerun

    log_rerun(sink, result)
    sink.close()


def _print_json(out: dict[str, Any], exit_code: int) -> None:
    out["exit_code"] = PROCESS.exit_code(exit_code)  # the process's (the one rule), sealed with it
    PROCESS.seal()
    print(jsonout.dumps(out), flush=True)


def handle(args: argparse.Namespace) -> int:
    config, overrides = args.config, list(args.overrides or [])
    if config is not None and looks_like_override(config) and not Path(config).exists():
        config, overrides = None, [config, *overrides]
    cfg = load_config(config, overrides)
    rerun = parse_rerun_spec(args.rerun) if args.rerun is not None else None  # bad input before moving
    options = IdentifyOptions(
        args.port, args.emulator, args.virtual_time, args.joint, args.anchor, _spec(args)
    )
    if not args.json:
        where = args.port or (
            "emulator" if cfg.experiment.backend == "emulator" or args.emulator else cfg.experiment.port
        )
        print(f"tbg-hil identify: {cfg.source} on {where}, |duty| <= {args.max_duty:g}", flush=True)
    result = identify(cfg, options)
    unconfirmed = result.stop is not None and not result.stop.confirmed
    if unconfirmed:  # loud, on stderr whatever else is printed: the exit code is 4 (PROCESS)
        print("tbg-hil identify: safe stop NOT CONFIRMED by the servo: CHECK IT NOW; "
              + "; ".join(result.stop.failures), file=sys.stderr, flush=True)  # fmt: skip
    if PROCESS.stop_requested and result.model_fit is not None:
        # the sequence's stop has begun, then a signal: the user wants out; nothing is written
        print(f"tbg-hil identify: {PROCESS.signal_name} received: the fit is not written or printed",
              file=sys.stderr)  # fmt: skip
        return PROCESS.exit_code(0)
    if result.model_fit is None:
        stop = result.stop
        if stop is None:
            safe = "torque never on"
        else:
            safe = "torque off confirmed" if stop.confirmed else "torque off NOT confirmed"
        print(f"tbg-hil identify: stopped: {result.reason.value}: {result.detail} ({safe})", file=sys.stderr)
        if args.json:
            stopped = None if stop is None else {"confirmed": stop.confirmed, "failures": list(stop.failures)}
            _print_json(
                {"exit_reason": result.reason.value, "detail": result.detail, "safe_stop": stopped},
                result.exit_code or 1,
            )
        return result.exit_code or 1
    if args.friction != "auto" and result.friction is not None:  # the user's choice over the rule's
        result = dataclasses.replace(
            result, friction=dataclasses.replace(result.friction, chosen=args.friction)
        )
    ests = estimates(cfg, result, args.anchor)
    notes = warnings(ests, result)
    fragment = toml_fragment(cfg, result, ests, notes)
    figures = []
    if args.plot:
        from hil.figures.identify import plot_identify

        figures.append(str(plot_identify(result, Path(args.plot))))
    if rerun is not None:
        _rerun(rerun, result)
    if args.out:
        Path(args.out).write_text(fragment, encoding="utf-8")
    if args.json:
        out = {
            "exit_reason": result.reason.value,
            "safe_stop": {"confirmed": result.stop.confirmed, "failures": list(result.stop.failures)},
            "servo_time_s": result.record.duration,
            "estimates": [dataclasses.asdict(e) for e in ests],
            "breakaway_torque": result.stiction.value if result.stiction else None,
            "velocity": dataclasses.asdict(result.velocity),
            "residual": {
                "theta_rms": result.model_fit.rms_theta,
                "omega_rms": result.model_fit.rms_omega,
                "variance_ratio": result.model_fit.s2,
            },
            "friction": None
            if result.friction is None
            else {
                "chosen": result.friction.chosen,
                "held_out_rms_coulomb_viscous": result.friction.held_out_cv,
                "held_out_rms_stribeck_load": result.friction.held_out_rich,
            },
            "warnings": notes,
            "params": args.out,
            "figures": figures,
        }
        _print_json(out, 0)
        return 0
    _print_table(ests, result)
    if result.friction is not None:
        print(result.friction.verdict())
    for w in notes:
        print(f"warning: {w}", file=sys.stderr)
    print(
        f"sequence: {result.record.duration:.1f} s of servo time, "
        f"safe stop confirmed: {result.stop.confirmed}"
    )
    if args.out:
        print(f"params: {args.out} (use: tbg-hil run --params {args.out})")
    else:
        print(fragment, end="")
    for f in figures:
        print(f"figure: {f}")
    return 0
