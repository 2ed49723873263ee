"""Do identify's 95 % intervals cover the truth? (issue 24, item 3)

    python tools/identify_coverage.py                 # 24 truths, the model's family; ~6 min idle
    python tools/identify_coverage.py --truths 6      # fewer
    python tools/identify_coverage.py --mismatch      # and a second row: the plant with Stribeck friction

Each truth is an emulated plant drawn from a fixed seed (numpy's default_rng(seed)): pendulum mass, link
length, drag, Coulomb and viscous gear friction, k_e, k_t, R and the reflected rotor inertia within
plausible ranges for an MX-28T pendulum (TRUTH_RANGES), the mount angle within +-0.05 rad. The emulator's
measurement is the servo's own: Present Position rounded to the 4096-tick grid, Present Velocity truncated
toward zero to 0.229 rpm units (the emulator adds no other noise, so the quantization is the noise; it
differs from truth to truth because the trajectories do).

The main study keeps the plant inside identify's model family (hil.identify.fit): Coulomb + viscous
friction, no Stribeck peak (stiction = 0), and backlash explicitly 0 (emulator.plant.friction.backlash=0:
the MX-28's default plant may switch backlash on). The known quantities are given to the config as a
user would measure them: the link length (model.length) and the anchor, k_t and R of [motor] (the default
`--anchor motor`: the torque scale is assumed, unobservable; the study gives it right, so it tests the
intervals of what is observable). `--mismatch` adds a Stribeck peak (stiction 1.3-1.8 x Coulomb) and shows
the bias a model error brings, which no interval is meant to cover.

Each truth runs `tbg-hil identify CONFIG --emulator --virtual-time --json --out FILE` (in process, through
the real driver and dynamixel-sdk against the emulator) and then `tbg-hil run --virtual-time --params FILE`
on the same plant: every file identify writes must be one `run` accepts. The truth is mapped to identify's
reported keys here, independently of hil.identify.report (expected_keys): J = J_rotor 193^2 + m l^2 and
b = b_gear + k l^2 at the joint; mass = m g_plant / g_model (the gravity torque the model needs);
rotor_inertia = J - mass l^2; damping = (b - friction_viscous_config) / l^2, or, when identify reports the
joint's whole viscous term as friction_viscous (damping constrained to 0), that term b.

Prints one row per truth (per key: the error in half-widths, |z| <= 1 is inside) and the coverage per key,
and writes docs/identify_coverage.png (the errors in half-widths, truth by truth).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import json
import math
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hil.cli import main as cli_main  # noqa: E402
from hil.clock import VirtualClock  # noqa: E402
from hil.config.app import load_config  # noqa: E402
from hil.identify.report import estimates, toml_fragment, warnings  # noqa: E402
from hil.identify.session import IdentifyOptions, identify  # noqa: E402

CONFIG = ROOT / "configs" / "pendulum.toml"
GEAR_RATIO = 193.0  # MX-28 (facts/dynamixel-mx28.md)
G_PLANT = 9.81  # the emulator's gravity, set explicitly below
G_MODEL = 9.80665  # configs/pendulum.toml [model] gravity
FV_CONFIG = 0.005  # configs/pendulum.toml [motor] friction_viscous, kept by identify
TRUTH_RANGES = {  # uniform draws
    "mass": (0.06, 0.18),  # [kg] bob
    "length": (0.15, 0.24),  # [m] link (measured: given to [model] too)
    "damping": (0.02, 0.20),  # [kg/s] drag at the bob
    "coulomb": (0.01, 0.06),  # [N m] gear Coulomb friction
    "viscous": (0.001, 0.010),  # [N m s/rad] gear viscous friction
    "k_e": (1.85, 2.35),  # [V s/rad]
    "k_t": (1.6, 2.0),  # [N m/A] (the anchor: given to [motor] too)
    "R": (7.5, 9.8),  # [ohm] (the anchor: given to [motor] too)
    "rotor_inertia": (6.0e-8, 1.2e-7),  # [kg m^2] motor side
    "mount": (-0.05, 0.05),  # [rad]
}
CHECKED = (
    "motor.k_e",
    "motor.friction_coulomb",
    "motor.friction_viscous",
    "model.mass",
    "model.damping",
    "model.rotor_inertia",
    "model.mount_angle",
)
SHORT = {
    "motor.k_e": "k_e",
    "motor.friction_coulomb": "coulomb",
    "motor.friction_viscous": "visc",
    "model.mass": "mass",
    "model.damping": "damping",
    "model.rotor_inertia": "J_rotor",
    "model.mount_angle": "mount",
}


def draw_truth(seed: int, mismatch: bool = False) -> dict[str, float]:
    """One emulated plant from `seed` (TRUTH_RANGES); with `mismatch`, a Stribeck peak as well."""
    rng = np.random.default_rng(seed)
    truth = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in TRUTH_RANGES.items()}
    truth["stiction"] = truth["coulomb"] * float(rng.uniform(1.3, 1.8)) if mismatch else 0.0
    return truth


def overrides(truth: dict[str, float]) -> list[str]:
    """The command line's overrides: the emulator's true plant, and what a user measures (length, k_t, R)."""
    t = truth
    return [
        f"emulator.plant.pendulum.mass={t['mass']!r}",
        f"emulator.plant.pendulum.length={t['length']!r}",
        f"emulator.plant.pendulum.damping={t['damping']!r}",
        f"emulator.plant.pendulum.gravity={G_PLANT!r}",
        f"emulator.plant.pendulum.mount_angle={t['mount']!r}",
        f"emulator.theta0={t['mount']!r}",
        f"emulator.plant.friction.coulomb={t['coulomb']!r}",
        f"emulator.plant.friction.viscous={t['viscous']!r}",
        f"emulator.plant.friction.stiction={t['stiction']!r}",
        "emulator.plant.friction.backlash=0",
        f"emulator.plant.motor.k_e={t['k_e']!r}",
        f"emulator.plant.motor.k_t={t['k_t']!r}",
        f"emulator.plant.motor.resistance={t['R']!r}",
        f"emulator.plant.motor.rotor_inertia={t['rotor_inertia']!r}",
        f"model.length={t['length']!r}",
        f"motor.k_t={t['k_t']!r}",
        f"motor.R={t['R']!r}",
        "experiment.realtime=false",
    ]


def expected_keys(truth: dict[str, float], drag_free: bool) -> dict[str, float]:
    """The truth in identify's reported keys (module docstring), computed here from the plant alone."""
    t, l = truth, truth["length"]
    j_joint = t["rotor_inertia"] * GEAR_RATIO**2 + t["mass"] * l**2
    b_joint = t["viscous"] + t["damping"] * l**2
    mass = t["mass"] * G_PLANT / G_MODEL
    return {
        "motor.k_e": t["k_e"],
        "motor.friction_coulomb": t["coulomb"],
        "motor.friction_viscous": b_joint if drag_free else FV_CONFIG,
        "model.mass": mass,
        "model.damping": 0.0 if drag_free else (b_joint - FV_CONFIG) / l**2,
        "model.rotor_inertia": j_joint - mass * l**2,
        "model.mount_angle": t["mount"],
    }


def _cli(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli_main(argv)
    return code, out.getvalue(), err.getvalue()


def errors_in_half_widths(ests: list[Any], truth: dict[str, float]) -> dict[str, float | None]:
    """Per CHECKED key: (estimate - truth) / reported 95 % half-width; None where nothing is estimated."""
    got = {e.key: e for e in ests}
    drag_free = got["model.damping"].constrained
    want = expected_keys(truth, drag_free)
    z: dict[str, float | None] = {}
    for key in CHECKED:
        e = got[key]
        if e.fixed or e.constrained:
            z[key] = None
            continue
        diff = e.value - want[key]
        diff = math.remainder(diff, 2 * math.pi) if key == "model.mount_angle" else diff
        z[key] = diff / e.half_width if e.half_width > 0 else math.inf
    return z


def run_truth(seed: int, mismatch: bool, workdir: Path) -> dict[str, Any]:
    """identify on one truth (the Python API of `tbg-hil identify --emulator --virtual-time`: the same
    session and report), the errors in half-widths with the shipped covariance and with the classic
    s^2 (J^T J)^-1 of the same fit, then `tbg-hil run --virtual-time --params FILE` on the file written."""
    truth = draw_truth(seed, mismatch)
    cfg = load_config(CONFIG, overrides(truth))
    result = identify(cfg, IdentifyOptions(emulator=True, virtual_time=True), clock=VirtualClock())
    if result.model_fit is None:
        return {"seed": seed, "error": f"identify: {result.reason.value}: {result.detail}"}
    ests = estimates(cfg, result, "motor")
    fit = result.model_fit
    old = dataclasses.replace(result, model_fit=dataclasses.replace(fit, cov=fit.cov_iid))
    params = workdir / f"truth{seed}{'m' if mismatch else ''}.toml"
    params.write_text(toml_fragment(cfg, result, ests, warnings(ests, result)), encoding="utf-8")
    run_code, run_out, run_err = _cli(
        ["run", str(CONFIG), "--virtual-time", "--json", "--params", str(params), *overrides(truth)]
    )
    run_reason = json.loads(run_out.splitlines()[-1])["exit_reason"] if run_out.strip() else run_err.strip()
    mass = next(e for e in ests if e.key == "model.mass")
    return {
        "seed": seed,
        "truth": truth,
        "z": errors_in_half_widths(ests, truth),
        "z_iid": errors_in_half_widths(estimates(cfg, old, "motor"), truth),
        "torque_scale_labelled": "unobservable" in mass.source,
        "variance_ratio": fit.s2,
        "run_exit": run_code,
        "run_reason": run_reason,
    }


def coverage(rows: list[dict[str, Any]], field: str = "z") -> dict[str, tuple[int, int]]:
    """Per key and over all: (intervals holding the truth, intervals checked)."""
    out = {}
    for key in CHECKED:
        zs = [r[field][key] for r in rows if field in r and r[field][key] is not None]
        out[key] = (sum(abs(v) <= 1.0 for v in zs), len(zs))
    out["all"] = (sum(v[0] for v in out.values()), sum(v[1] for v in out.values()))
    return out


def print_table(rows: list[dict[str, Any]], title: str, field: str = "z") -> None:
    print(f"\n{title}: (estimate - truth) / 95 % half-width; |z| <= 1: the truth is inside the interval")
    print("seed " + " ".join(f"{SHORT[k]:>8s}" for k in CHECKED) + "     s2  run --params")
    for r in rows:
        if "error" in r:
            print(f"{r['seed']:4d} {r['error']}")
            continue
        z = r[field]
        cells = " ".join("       -" if z[k] is None else f"{z[k]:+8.2f}" for k in CHECKED)
        print(f"{r['seed']:4d} {cells} {r['variance_ratio']:6.2f}  {r['run_exit']} {r['run_reason']}")
    cov = coverage(rows, field)
    print("in   " + " ".join(f"{f'{a}/{n}':>8s}" for a, n in (cov[k] for k in CHECKED)), end="")
    a, n = cov["all"]
    print(f"   all: {a}/{n} = {100 * a / max(n, 1):.0f} %")


SERIES = {  # label -> (study, field, colour, marker)
    "the classic s^2 (J^T J)^-1": ("model family", "z_iid", "tab:gray", "x"),
    "segment jackknife, Student t (shipped)": ("model family", "z", "tab:blue", "o"),
    "jackknife, Stribeck plant (model error)": ("mismatch", "z", "tab:red", "^"),
}


def plot(results: dict[str, list[dict[str, Any]]], path: Path) -> None:
    """The errors in half-widths, key by key, one dot per truth, per series."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9.5, 4.8))
    series = [(label, *spec) for label, spec in SERIES.items() if spec[0] in results]
    keys = [
        k
        for k in CHECKED
        if any(r.get("z", {}).get(k) is not None for rows in results.values() for r in rows)
    ]
    for j, (label, study, field, color, mark) in enumerate(series):
        rows = results[study]
        for i, key in enumerate(keys):
            zs = [r[field][key] for r in rows if field in r and r[field][key] is not None]
            offset = (j - (len(series) - 1) / 2) * 0.25
            x = i + offset + np.linspace(-0.07, 0.07, max(len(zs), 1))[: len(zs)]
            ax.scatter(x, np.clip(zs, -6, 6), s=14, color=color, marker=mark, alpha=0.8)
        a, n = coverage(rows, field)["all"]
        ax.scatter([], [], color=color, marker=mark, label=f"{label}: {a}/{n} inside ({100 * a / n:.0f} %)")
    ax.axhspan(-1, 1, color="tab:green", alpha=0.12, label="inside the reported 95 % interval")
    ax.set_xticks(range(len(keys)), [SHORT[k] for k in keys])
    ax.set_ylabel("(estimate - truth) / 95 % half-width (clipped at +-6)")
    ax.set_ylim(-6.5, 6.5)
    n_truths = " + ".join(str(len(results[study])) for study in dict.fromkeys(s[1] for s in series))
    ax.set_title(f"tbg-hil identify: do the 95 % intervals hold the truth? {n_truths} emulated truths")
    ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--truths", type=int, default=24, help="how many truths (seeds 0..N-1; default 24)")
    ap.add_argument("--first", type=int, default=0, help="the first seed (default 0)")
    ap.add_argument("--mismatch", action="store_true", help="a second row: the plant with a Stribeck peak")
    ap.add_argument("--save", type=Path, help="write the per-truth results as JSON here")
    ap.add_argument("--figure", type=Path, default=ROOT / "docs" / "identify_coverage.png")
    ap.add_argument("--merge", type=Path, nargs="+", help="no runs: tables and figure from --save files")
    ap.add_argument("--no-family", action="store_true", help="only the --mismatch row")
    args = ap.parse_args()
    t0 = time.monotonic()
    results: dict[str, list[dict[str, Any]]] = {}
    for path in args.merge or []:
        results.update(json.loads(path.read_text()))
    studies = [] if args.no_family or args.merge else [("model family", False)]
    studies += [("mismatch", True)] if args.mismatch and not args.merge else []
    with tempfile.TemporaryDirectory() as tmp:
        for label, mismatch in studies:
            rows = []
            for seed in range(args.first, args.first + args.truths):
                rows.append(run_truth(seed, mismatch, Path(tmp)))
                print(
                    f"  {label}: truth {seed} done ({time.monotonic() - t0:.0f} s)",
                    file=sys.stderr,
                    flush=True,
                )
            results[label] = rows
    if "model family" in results:
        print_table(results["model family"], "model family: the classic s^2 (J^T J)^-1", "z_iid")
        print_table(results["model family"], "model family: the segment jackknife with Student t (shipped)")
    if "mismatch" in results:
        print_table(results["mismatch"], "Stribeck plant (outside the model): the segment jackknife")
    every = [r for rows in results.values() for r in rows if "error" not in r]
    refused = [r["seed"] for r in every if r["run_exit"] == 2]
    unlabelled = [r["seed"] for r in every if not r["torque_scale_labelled"]]
    print(f"\nrun --params refused {len(refused)} of the {len(every)} files identify wrote {refused or ''}")
    n = len(every)
    print(f"torque-scaled values not labelled unobservable: {len(unlabelled)} of {n} {unlabelled or ''}")
    if args.save is not None:
        args.save.write_text(json.dumps(results, indent=1))
    if "model family" in results:
        plot(results, args.figure)
    print(f"figure: {args.figure}\nwall time {time.monotonic() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
