"""`tbg-hil compare [CONFIG] --out DIR [--json]`: the paper's Fig. 1 comparison (Sec. IV.A.1).

Tunes every baseline to settle in 6 s from (1, 0.5), sweeps x1(0) over [0, 100] with x2(0) = 0.5, and
writes DIR/fig1.csv (settling time and max |u| per controller and initial condition), DIR/fig1.png and
DIR/summary.json. Without CONFIG the paper's settings (= configs/paper_fig1.toml) are used.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from hil import jsonout, laws
from hil.config import vocabulary
from hil.config.schema import from_mapping, read_toml, rng
from hil.config.vocabulary import TBGConfig
from hil.errors import ConfigError, UserError
from hil.figures import check_output_dir, check_plot_target
from hil.telemetry.offline import add_rerun_option


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("compare", help="Fig. 1: TBG vs finite/fixed-time controllers over x1(0) in [0, 100]")
    p.add_argument("config", nargs="?", help="comparison config (TOML), e.g. configs/paper_fig1.toml")
    p.add_argument("--out", required=True, help="output directory for fig1.csv, fig1.png, summary.json")
    p.add_argument("--json", action="store_true", help="print the summary JSON to stdout")
    p.add_argument("--no-plot", action="store_true", help="skip fig1.png (no matplotlib needed)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_rerun_option(p)
    p.set_defaults(func=run)


def load_compare_config(path: str | None) -> Any:
    """The [sweep]/[tuning]/[tbg] config as a CompareConfig; bad values raise ConfigError."""
    from hil.offline.compare import CompareConfig

    if path is None:
        return CompareConfig()
    data = dict(read_toml(path, "configs/paper_fig1.toml"))
    return compare_from_mapping(data, str(path))


@dataclass(frozen=True, slots=True)
class _CompareTBG(TBGConfig):
    """The shared [tbg] table (hil.config.vocabulary) with the TBG law's tau_s; Fig. 1 uses Prop. 3.4."""

    kind: str = field(default="poly", metadata=rng(choices=("poly",)))
    tau_s: float = field(default=6.0, metadata=rng(lo=0.0, lo_open=True, unit="s"))


@dataclass(frozen=True, slots=True)
class _CompareController:
    """[controller] of compare: the "tbg" row's law, any registered law that follows a TBG (default
    Theorem 3.2); its gains are keys of this table (or of its own table)."""

    law: str = "linear"


def compare_from_mapping(data: dict[str, Any], where: str) -> Any:
    """[sweep]/[tuning] as they are; [tbg] and [controller] in the vocabulary run and simulate share."""
    from hil.offline.compare import CompareConfig, TBGRow

    tbg = vocabulary.tbg_section(data, where, _CompareTBG)
    controller, params = vocabulary.controller_section(data, where, _CompareController, use="compare")
    own = laws.get(
        controller.law
    ).section  # a law with a table of its own reads it; other tables stay unknown
    rest = {k: v for k, v in data.items() if k not in ("tbg", "controller", own)}
    cfg = from_mapping(CompareConfig, rest, where)
    p = params[controller.law]
    if "K_f" in {f.name for f in fields(p)}:
        K_f = p.K_f if p.K_f is not None else (2.0, 3.0)
        if len(K_f) != 2:
            raise ConfigError(where, "controller.K_f", list(K_f), "give 2 gains for the double integrator")
        p = replace(p, K_f=tuple(float(k) for k in K_f))
    vocabulary.check_law(controller.law, p, 2, where)
    return replace(cfg, tbg=TBGRow(tau_s=tbg.tau_s, law=controller.law, params=p))


def _fmt(x: float) -> str:
    return repr(float(x)) if math.isfinite(x) else "nan"


def write_table(comparison: Any, path: Path) -> None:
    """One row per controller and initial condition; settling_time_s is nan when never settled."""
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["controller", "x1_0", "x2_0", "settled", "settling_time_s", "max_abs_u"])
        x2 = comparison.config.sweep.x2
        for r in comparison.results:
            for x1, T, u in zip(comparison.x1, r.settling_time, r.max_abs_u, strict=True):
                w.writerow([r.name, _fmt(x1), _fmt(x2), str(math.isfinite(T)).lower(), _fmt(T), _fmt(u)])


class _Bar:
    """tqdm over simulated seconds (tuning, then sweep), updated every 0.25 simulated s."""

    def __init__(self, tuning_s: float, sweep_s: float, quiet: bool) -> None:
        from tqdm import tqdm

        self.offsets = {"tuning": 0.0, "sweep": tuning_s}
        self.bar = tqdm(
            total=round(tuning_s + sweep_s, 2),
            unit="sim s",
            file=sys.stderr,
            disable=quiet,
            desc="compare",
            bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} sim s [{elapsed}<{remaining}]",
        )
        self.next = 0.0
        self.phase = ""

    def __call__(self, phase: str, t: float) -> None:
        pos = self.offsets[phase] + t
        if pos >= self.next:
            if phase != self.phase:
                self.phase = phase
                self.bar.set_description(f"compare ({phase})")
            self.bar.update(min(pos, self.bar.total) - self.bar.n)
            self.next = pos + 0.25

    def close(self) -> None:
        self.bar.update(self.bar.total - self.bar.n)
        self.bar.close()


def gains_markdown(comparison: Any) -> str:
    """The tuned gains per controller as a markdown table (the Rerun view's text document)."""
    tc = comparison.config.tuning
    lines = [
        f"**Tuned gains**: every baseline scaled to settle in {tc.target:g} s from ({tc.x1:g}, {tc.x2:g}); "
        f"sweep x2(0) = {comparison.config.sweep.x2:g}.",
        "",
        "| controller | time scale w | gains |",
        "|---|---|---|",
    ]
    for r in comparison.results:
        w = "-" if r.time_scale is None else f"{r.time_scale:.6g}"
        gains = ", ".join(f"{k} = {_gain(v)}" for k, v in r.gains.items())
        lines.append(f"| {r.label} | {w} | {gains} |")
    return "\n".join(lines)


def _gain(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_gain(x) for x in v) + "]"
    return str(v)


def _rerun(spec: Any, comparison: Any) -> None:
    """The sweep as Rerun plots: settling time and max |u| against x1(0), one series per controller."""
    import numpy as np

    from hil.telemetry.offline import finish, log_comparison, open_rerun

    sink = open_rerun(spec, "tbg-hil-compare")
    try:
        log_comparison(
            sink,
            comparison.x1,
            [r.label for r in comparison.results],
            np.stack([r.settling_time for r in comparison.results], 1),
            np.stack([r.max_abs_u for r in comparison.results], 1),
            gains_markdown(comparison),
        )
    finally:
        finish(sink)


def check_work(cfg: Any, where: str) -> None:
    """The step limit (hil.offline.chains.MAX_STEPS) for the tuning runs and for the sweep, before any
    work."""
    from hil.offline.chains import check_step_count
    from hil.offline.tuning import HORIZON

    if any(c != "tbg" for c in cfg.controllers):
        check_step_count(HORIZON * cfg.tuning.target, cfg.sweep.dt, where, "sweep.dt", "tuning.target")
    check_step_count(cfg.sweep.t_end, cfg.sweep.dt, where, "sweep.dt", "sweep.t_end")


def run(args: argparse.Namespace) -> int:
    from hil.offline.compare import run_comparison, sim_seconds
    from hil.telemetry.offline import rerun_spec

    cfg = load_compare_config(args.config)
    check_work(cfg, str(args.config or "defaults"))
    rerun = rerun_spec(args.rerun)  # before the long run: a typo fails at once
    out = Path(args.out)
    # fail before the long run, not after it
    check_output_dir(out, "--out")
    if not args.no_plot:
        check_plot_target(out, "--out", directory=True, without="pass --no-plot")
    bar = _Bar(*sim_seconds(cfg), quiet=args.quiet)
    try:
        comparison = run_comparison(cfg, progress=bar)
    except ValueError as exc:  # e.g. no time scale reaches the target within [w_min, w_max]
        raise UserError(f"{args.config or 'defaults'}: {exc}") from None
    finally:
        bar.close()
    write_table(comparison, out / "fig1.csv")
    summary = comparison.summary()
    (out / "summary.json").write_text(jsonout.dumps(summary, indent=1), encoding="utf-8")
    if not args.no_plot:
        from hil.figures.fig1 import plot_fig1

        plot_fig1(comparison, out / "fig1.png")
    if args.json:
        print(jsonout.dumps(summary))
    else:
        print(
            f"wrote {out / 'fig1.csv'}, {out / 'summary.json'}"
            + ("" if args.no_plot else f", {out / 'fig1.png'}")
        )
        for r in comparison.results:
            T = [t for t in r.settling_time if math.isfinite(t)]
            never = len(r.settling_time) - len(T)
            span = f"{min(T):.2f}-{max(T):.2f} s" if T else "never"
            extra = f", {never} not settled by {cfg.sweep.t_end:g} s" if never else ""
            print(f"  {r.label:30s} settling {span}{extra}; max|u| up to {max(r.max_abs_u):.4g}")
    if rerun is not None:  # last: `serve` keeps the process alive until Ctrl-C, after the results are out
        sys.stdout.flush()
        _rerun(rerun, comparison)
    return 0
