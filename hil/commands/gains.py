"""`tbg-hil gains`: super-twisting gains k1, k2 from the bound M of the planned move (docs/gains.md).

M bounds |rho'|, the slope of the matched disturbance of Theorem 3.3, over the config's move (tau_s, the
TBG, theta_d, the start: worst of e_1 = +-pi at rest unless --e0) and over the corners of the stated
model uncertainty (hil.controllers.disturbance_bound); k1, k2 meet Levant's condition for (1 + margin) M
(hil.laws.gains). Also checks the config's own [controller] k1, k2 against that M.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from hil.config.app import AppConfig, load_config
from hil.controllers.disturbance_bound import CORNER_NAMES, MotorNominal, SlopeBound, Uncertainty, slope_bound
from hil.errors import UserError
from hil.laws.gains import covered_bound, design_gains, levant_condition
from hil.wiring.experiment import motor_model


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("gains", help="super-twisting k1, k2 from the disturbance-slope bound M of the move")
    p.add_argument("config", type=Path, help="run config (TOML), e.g. configs/pendulum.toml")
    p.add_argument("overrides", nargs="*", help="section.key=value, e.g. experiment.tau_s=2")
    p.add_argument(
        "--uncertainty",
        default="",
        help="+- fractions per parameter, e.g. k_t=0.12,k_e=0.12,R=0.12,mass=0.2 (defaults: "
        + ", ".join(f"{f.name}={f.default}" for f in dataclasses.fields(Uncertainty))
        + ")",
    )
    p.add_argument("--margin", type=float, default=0.2, help="design for (1 + margin) M (default 0.2)")
    p.add_argument("--ratio", type=float, default=2.0, help="k2 = ratio (1 + margin) M, > 1 (default 2)")
    p.add_argument("--e0", help="start error e_i = q0 - theta_d, dq0 (default: the worst of +-pi, 0)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def parse_uncertainty(text: str) -> Uncertainty:
    """'k_t=0.12,mass=0.2' -> Uncertainty (the others at their defaults)."""
    known = {f.name for f in dataclasses.fields(Uncertainty)}
    values: dict[str, float] = {}
    for item in filter(None, (x.strip() for x in text.split(","))):
        name, sep, value = item.partition("=")
        if not sep or name.strip() not in known:
            raise UserError(
                f"--uncertainty {item!r}: give name=fraction with name one of {', '.join(sorted(known))}"
            )
        try:
            values[name.strip()] = float(value)
        except ValueError:
            raise UserError(f"--uncertainty {item!r}: {value!r} is not a number") from None
    try:
        return Uncertainty(**values)
    except ValueError as exc:
        raise UserError(f"--uncertainty: {exc}") from None


def _starts(arg: str | None) -> list[np.ndarray]:
    if arg is None:
        return [np.array([-math.pi, 0.0]), np.array([math.pi, 0.0])]
    try:
        e = np.array([float(v) for v in arg.replace(",", " ").split()])
    except ValueError:
        raise UserError(f"--e0 = {arg!r}: give two numbers, e.g. --e0 -3.14,0") from None
    if e.size != 2:
        raise UserError(f"--e0 = {arg!r}: give two numbers, q0 - theta_d [rad] and dq0 [rad/s]")
    return [e]


def compute(args: argparse.Namespace) -> dict[str, Any]:
    cfg = load_config(args.config, list(args.overrides))
    return design_for(cfg, parse_uncertainty(args.uncertainty), args.margin, args.ratio, args.e0)


def design_for(
    cfg: AppConfig,
    unc: Uncertainty | None = None,
    margin: float = 0.2,
    ratio: float = 2.0,
    e0: str | None = None,
) -> dict[str, Any]:
    """The bound M of the config's move and the gains for it (the command's JSON object)."""
    unc = unc if unc is not None else Uncertainty()
    if cfg.arm:
        raise UserError(
            f"{cfg.source}: [arm] describes a multi-joint arm; `gains` bounds the single pendulum joint of "
            "[model] only (use a pendulum config, e.g. configs/pendulum.toml)"
        )
    # The constants the run uses: the servo model's row under [motor]'s keys (a config may omit k_t).
    m = motor_model(cfg)
    motor = MotorNominal(m.k_t, m.k_e, m.R, m.friction_coulomb, m.friction_viscous)
    tau_s, theta_d = cfg.experiment.tau_s, cfg.experiment.theta_d
    tbg = cfg.tbg.build(2, tau_s, 0.0, cfg.source)
    bounds: list[tuple[SlopeBound, np.ndarray]] = [
        (slope_bound(cfg.model, motor, unc, tbg, e_i, theta_d), e_i) for e_i in _starts(e0)
    ]
    bound, e_i = max(bounds, key=lambda b: b[0].M)
    try:
        g = design_gains(bound.M, margin, ratio)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    st = cfg.law_params["super_twisting"]
    return {
        "tau_s": tau_s,
        "theta_d": theta_d,
        "e_i": e_i.tolist(),
        "uncertainty": dataclasses.asdict(unc),
        "M": bound.M,
        "M_at_t": bound.t_at,
        "M_corner": dict(zip(CORNER_NAMES, bound.corner, strict=True)),
        "coulomb_step": bound.coulomb_step,
        "margin": g.margin,
        "ratio": g.ratio,
        "design_bound": g.design_bound,
        "k1": g.k1,
        "k2": g.k2,
        "config_gains": {
            "k1": st.k1,
            "k2": st.k2,
            "covers_M_up_to": covered_bound(st.k1, st.k2),
            "meets_condition": levant_condition(st.k1, st.k2, bound.M),
            "meets_with_margin": levant_condition(st.k1, st.k2, g.design_bound),
        },
    }


def run(args: argparse.Namespace) -> int:
    out = compute(args)
    if args.json:
        print(json.dumps(out))
        return 0
    c = out["config_gains"]
    print(f"move: e_i = {out['e_i']}, tau_s = {out['tau_s']} s, to theta_d = {out['theta_d']:.4f} rad")
    print("uncertainty (+- fraction): " + ", ".join(f"{k} {v:g}" for k, v in out["uncertainty"].items()))
    print(f"M = max |rho'| = {out['M']:.4g} rad/s^3 at t_i + {out['M_at_t']:.3f} s, corner {out['M_corner']}")
    print(f"Coulomb mismatch: rho steps by up to {out['coulomb_step']:.3g} rad/s^2 where dq_ref changes sign")
    print(
        f"Levant (k2 > M, k1^2 >= 4 M (k2 + M) / (k2 - M)) for M_d = (1 + {out['margin']:g}) M = "
        f"{out['design_bound']:.4g}: k2 = {out['ratio']:g} M_d = {out['k2']:.4g}, k1 = {out['k1']:.4g}"
    )
    verdict = "FAILS"
    if c["meets_condition"]:
        verdict = "meets" if c["meets_with_margin"] else "meets without margin"
    print(
        f"config k1 = {c['k1']:g}, k2 = {c['k2']:g}: cover M up to {c['covers_M_up_to']:.4g}; {verdict} "
        "the condition"
    )
    return 0
