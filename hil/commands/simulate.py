"""`tbg-hil simulate`: an offline run of the integrator chain (1) under a TBG law (e.g. Fig. 3)."""

from __future__ import annotations

import argparse
import csv
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from hil import jsonout, laws
from hil.config.simulate import SimulationConfig, build_law, build_tbg, initial_error, load_simulation
from hil.errors import UserError
from hil.figures import check_plot_target
from hil.figures.fig3 import plot_fig3
from hil.models import disturbances as dist
from hil.offline.chains import check_step_count, simulate_chain
from hil.offline.condition import gain_condition
from hil.telemetry.offline import add_rerun_option, rerun_spec

Reference = Callable[[float], tuple[Any, Any]]  # t -> (e_ref, u_ff)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="simulate the chain (1) under a TBG law from a TOML config")
    p.add_argument("config", nargs="?", type=Path, help="TOML config (e.g. configs/third_order.toml)")
    p.add_argument("overrides", nargs="*", help="section.key=value, e.g. tbg.tau_s=4 simulation.method=rk4")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument(
        "--save", type=Path, help="write the trajectories (t, e_1..e_n, reference, u) to a CSV file"
    )
    p.add_argument("--plot", type=Path, help="write a figure (states against references, the input) as PNG")
    add_rerun_option(p)
    p.set_defaults(func=run)


def _finite(x: float) -> float | None:
    return None if not math.isfinite(x) else float(x)


def _is_override(arg: Path | None) -> bool:
    """`tbg-hil simulate tbg.tau_s=4`: a first argument with '=' that is no existing file is an override
    of the defaults. An over-long one (past the OS's 255-byte file names) cannot be a file either."""
    if arg is None or "=" not in str(arg):
        return False
    try:
        return not arg.exists()
    except OSError:  # ENAMETOOLONG and the like
        return True


def _check_work(cfg: SimulationConfig, args: argparse.Namespace, where: str) -> None:
    """Checked before the run, so that it fails at once: the step limit (hil.offline.chains.MAX_STEPS), a
    finite disturbance over the horizon and the figure's prerequisites."""
    sim, t_i = cfg.simulation, cfg.tbg.t_i
    check_step_count(sim.t_end - t_i, sim.dt, where, "simulation.dt", "simulation.t_end - tbg.t_i")
    try:
        dist.check_finite(dist.from_spec(sim.disturbance), t_i, sim.t_end)
    except UserError as exc:
        raise UserError(f"{where}: simulation.disturbance: {exc}") from None
    if args.plot:
        check_plot_target(args.plot, "--plot", directory=False)


def run(args: argparse.Namespace) -> int:
    from hil.config.arm import has_arm_table

    if has_arm_table(args.config):  # an [arm] table: the URDF arm of Fig. 2 (hil/offline/arm.py)
        from hil.commands.arm import run_arm

        return run_arm(args)
    config, overrides = args.config, list(args.overrides)
    if _is_override(config):
        config, overrides = None, [str(config), *overrides]
    cfg = load_simulation(config, overrides)
    _check_work(cfg, args, str(config or "<defaults>"))
    law = build_law(cfg)
    ref = reference_of(cfg, law)
    sim = cfg.simulation
    rerun = rerun_spec(args.rerun)  # before the run: a typo fails at once
    # The CSV, the figure and the Rerun plots share one trajectory, every 10 ms.
    store = max(1, round(1e-2 / sim.dt)) if (args.save or args.plot or rerun) else 0
    res = simulate_chain(
        law,
        np.array(sim.x0),
        sim.t_end,
        dt=sim.dt,
        method=sim.method,
        disturbance=dist.from_spec(sim.disturbance),
        t0=cfg.tbg.t_i,
        eps=sim.eps,
        store_every=store,
    )
    summary = {
        "order": cfg.system.order,
        "law": cfg.controller.law,
        "tau_s": cfg.tbg.tau_s,
        "t_f": cfg.tbg.t_i + cfg.tbg.tau_s,
        "settling_time": _finite(res.settling_time[0]),
        "max_abs_u": float(res.max_abs_u[0]),
        "final_error": float(res.final_error[0]),
        "error_at_tf": None if res.error_at_tf is None else float(res.error_at_tf[0]),
        "eps": sim.eps,
        "method": sim.method,
        "dt": sim.dt,
    }
    condition = gain_condition(cfg)
    if condition is not None:
        summary["gain_condition"] = condition
    if args.save:
        _save_csv(args.save, ref, res)
    if args.plot:
        t, e, u = res.t, res.e[:, 0, :], res.u[:, 0]  # type: ignore[union-attr]
        plot_fig3(args.plot, t, e, _references(ref, t)[0], u, summary)
    if args.json:
        print(jsonout.dumps(summary))
    else:
        st = summary["settling_time"]
        head = f"order-{summary['order']} chain, {summary['law']} law, tau_s = {summary['tau_s']} s"
        print(f"{head} ({sim.method}, dt = {sim.dt} s)")
        print(f"  settling time (||e|| < {sim.eps} to the end): {'never' if st is None else f'{st:.4f} s'}")
        etf = summary["error_at_tf"]
        at_tf = "n/a (the run ends before t_f)" if etf is None else f"{etf:.3e}"
        print(f"  ||e(t_f)|| = {at_tf}, final ||e|| = {summary['final_error']:.3e}")
        print(f"  max |u| = {summary['max_abs_u']:.4g}")
        if condition is not None:
            print("\n".join(_condition_lines(condition)))
    if rerun:  # last: `serve` keeps the process alive until Ctrl-C, after the results are out
        sys.stdout.flush()
        _rerun(rerun, ref, res, summary)
    return 0


def reference_of(cfg: SimulationConfig, law: Any) -> Reference:
    """t -> (e_ref, u_ff): the law's own reference if its registry entry declares one, else (a TBG law
    without one, Lemma 3.1's) the TBG's H(t) e_i and K_t(t) e_i, (8)-(9)."""
    if laws.get(cfg.controller.law).reference:
        return law.reference
    tbg, e_i = build_tbg(cfg), initial_error(cfg)
    return lambda t: tbg.reference(t, e_i)


def _fmt_e(x: float | None) -> str:
    return "n/a (the run ends before t_f)" if x is None else f"{x:.2e}"


def _condition_lines(c: dict) -> list[str]:
    """Theorem 3.3's gain condition and the residuals after t_f (hil.offline.condition)."""
    ok = "meets" if c["levant"] else ("FAILS (k2 <= M)" if not c["k2_above_M"] else "fails")
    r = c["run"]
    lines = [
        f"  gains: M = max |rho'| = {c['M']:.4g}; k1 = {c['k1']:g}, k2 = {c['k2']:g} {ok} Levant's condition "
        f"(k2 > M, k1^2 >= 4 M (k2 + M)/(k2 - M); they cover M up to {c['covers_M_up_to']:.3g})",
        f"  after t_f: max |s| = {_fmt_e(r['max_abs_s_after_tf'])}, final ||e|| = {r['final_error']:.2e}",
    ]
    if "corrected" in c:
        f = c["corrected"]
        lines.append(
            f"  corrected, k2 = {f['k2']:g} > M: max |s| = {_fmt_e(f['max_abs_s_after_tf'])}, "
            f"final ||e|| = {f['final_error']:.2e}"
        )
    return lines


def _references(
    reference: Callable[[float], tuple[Any, Any]], t: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    ref = [reference(float(tt)) for tt in t]
    return np.array([r[0] for r in ref]).reshape(len(t), -1), np.array([r[1] for r in ref]).reshape(len(t))


def _rerun(spec: object, reference: Any, res: object, summary: dict) -> None:
    """The stored trajectory (the CSV's rows) as Rerun plots on `sim_time`."""
    from hil.telemetry.offline import finish, log_simulation, open_rerun

    t, e, u = res.t, res.e[:, 0, :], res.u[:, 0]  # type: ignore[attr-defined]
    e_ref, u_ff = _references(reference, t)
    lines = [f"**TBG {summary['law']} law**, order {summary['order']}, tau_s = {summary['tau_s']} s", ""]
    lines += [f"- {k}: {v}" for k, v in summary.items()]
    sink = open_rerun(spec, "tbg-hil-simulate")
    try:
        log_simulation(sink, t, e, e_ref, u, u_ff, "\n".join(lines))
    finally:
        finish(sink)


def _save_csv(path: Path, reference: Any, res: object) -> None:
    t, e, u = res.t, res.e[:, 0, :], res.u[:, 0]  # type: ignore[attr-defined]
    n = e.shape[1]
    e_ref, u_ff = _references(reference, t)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t", *[f"e{j + 1}" for j in range(n)], *[f"e{j + 1}_ref" for j in range(n)], "u", "u_ff"])
        for row in zip(t, e, e_ref, u, u_ff, strict=True):
            w.writerow(
                [
                    f"{row[0]:.6g}",
                    *[f"{v:.10g}" for v in row[1]],
                    *[f"{v:.10g}" for v in row[2]],
                    f"{row[3]:.10g}",
                    f"{row[4]:.10g}",
                ]
            )
