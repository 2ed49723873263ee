"""`tbg-hil simulate CONFIG` when CONFIG has an `[arm]` table: the paper's Fig. 2 setup (Sec. IV.A.2).

Prints per joint the error and velocity at t_f, the settling time, max |u| and u at the end beside
g(q_d); `--json` prints the same as one object, `--plot DIR` writes DIR/fig2.png (or a .png path),
`--save FILE` a CSV (t, q, q', v, u per joint), `--rerun MODE` the arm in 3D beside the time series.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

from hil import jsonout
from hil.config.arm import load_arm
from hil.models.rigid_body import RigidBodyModel
from hil.offline.arm import ArmRun, simulate_arm, summary
from hil.telemetry.offline import rerun_spec


def run_arm(args: argparse.Namespace) -> int:
    cfg = load_arm(args.config, list(args.overrides))
    rerun = rerun_spec(args.rerun)  # before the run: a typo fails at once
    model = RigidBodyModel(cfg.urdf_path, gravity=cfg.spec.gravity)
    result = simulate_arm(cfg, model)
    info = summary(result)
    info["urdf"] = str(cfg.urdf_path)
    if args.save:
        save_csv(args.save, result)
    if args.plot:
        from hil.figures.fig2 import output_path, plot_fig2

        plot_fig2(output_path(args.plot), result, model)
    if args.json:
        print(jsonout.dumps(info))
    else:
        print(_text(info, cfg.tbg.kind))
    if rerun:  # last: `serve` keeps the process alive until Ctrl-C, after the results are out
        sys.stdout.flush()
        from hil.offline.arm_rerun import log_arm
        from hil.telemetry.offline import finish, open_rerun

        sink = open_rerun(rerun, "tbg-hil-simulate")
        try:
            log_arm(sink, result, model, _text(info, cfg.tbg.kind).replace("\n", "  \n"))
        finally:
            finish(sink)
    return 0


def _text(info: dict, tbg: str) -> str:
    lines = [
        f"{len(info['joints'])}-joint arm ({Path(info['urdf']).name}), computed torque (27) + TBG law (10), "
        f"{tbg} TBG, t_f = {info['t_f']:g} s (RK45, {info['rhs_evaluations']} evaluations)",
        f"  {'joint':6} {'e(t_f) [rad]':>13} {'qd(t_f)':>11} {'settling [s]':>12} {'max|u| [Nm]':>12} "
        f"{'u_end [Nm]':>12} {'g(q_d) [Nm]':>12}",
    ]
    for j in info["joints"]:
        st = "never" if j["settling_time"] is None else f"{j['settling_time']:.3f}"
        lines.append(
            f"  {j['joint']:6} {j['error_at_tf']:13.3e} {j['velocity_at_tf']:11.3e} {st:>12} "
            f"{j['max_abs_u']:12.4f} {j['u_end']:12.6f} {j['g_qd']:12.6f}"
        )
    lines.append(
        f"  max |e(t_f)| = {info['max_abs_error_at_tf']:.3e} rad, max |qd(t_f)| = "
        f"{info['max_abs_velocity_at_tf']:.3e} rad/s, max |u_end - g(q_d)| = "
        f"{info['max_abs_u_end_minus_g_qd']:.3e} N m; settling: |e_j| < {info['eps']:g} rad to the end"
    )
    return "\n".join(lines)


def save_csv(path: Path, run: ArmRun) -> None:
    names = run.joint_names
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t", *[f"{p}_{n}" for p in ("q", "qd", "v", "u") for n in names]])
        for k, t in enumerate(run.t):
            row = [*run.q[k], *run.qd[k], *run.v[k], *run.u[k]]
            w.writerow([f"{t:.6g}", *[f"{x:.12g}" for x in row]])
