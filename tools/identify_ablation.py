"""Where does identify's common bias come from? An ablation over emulated truths (issue 24, item 3).

    python tools/identify_ablation.py --seeds 0 1 2 3 4 5 100 101 102 103 --save ablation.json
    python tools/identify_ablation.py --merge ablation.json       # the table again, no runs

Each truth (tools/identify_coverage.py's draw_truth and overrides) runs identify's experiment sequence
against the emulator in virtual time, as `tbg-hil identify --emulator --virtual-time` does. A patch of
the emulator's present-value refresh (`sim_backend.servo.refresh_present`, tool-only) records the true
(theta, omega) at every read, and a patch of `EmulatedServo.write` and `write_or_register` the physics
time and Goal PWM of every write. The same recorded run is then refitted (`hil.identify.fit.fit_model`,
the session's own guess and fixed set) with one difference between the fit and the servo removed at a
time:

- measurement: Present Velocity as read (truncated; the fit corrects by LSB/2) / exact / rounded /
  truncated without the correction; Present Position as read (rounded) / exact;
- emulator (`--smooth`, a second run per truth): the exact stick-slip friction (`sim_backend.stepper`)
  replaced by the fit's tanh(omega / (LSB/2)) Coulomb friction, integrated by RK4 at the emulator's step;
- timing (recorded, not refitted): every sample's read and its Goal PWM write at the same physics time
  (lock step, `wire_timing=False`), so the fit's zero-order hold starts where the servo's does;
- supply and duty: the trace holds the Goal PWM as written (integer / 885) and the Present Input
  Voltage (0.1 V; the emulator's supply is 12.0 V exactly): checked against the emulator.

Errors per fitted global (J, b, k_e, coulomb, mgl, mount; J and b at the joint), against the truth
computed here: in % of the truth and in half-widths of the shipped fit's 95 % interval (the same
yardstick for every variant). Means and their standard errors over the truths.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

import identify_coverage as cov  # noqa: E402

import hil.identify.fit as fit_mod  # noqa: E402
import hil.identify.session as session_mod  # noqa: E402
import sim_backend.physics as physics_mod  # noqa: E402
import sim_backend.servo as servo_mod  # noqa: E402
from hil.clock import VirtualClock  # noqa: E402
from hil.config.app import load_config  # noqa: E402
from hil.identify.session import IdentifyOptions, identify  # noqa: E402

KEYS = ("J", "b", "k_e", "coulomb", "mgl", "mount")
EPS_OLD = 0.5 * fit_mod.LSB  # the old fit's sign smoothing [rad/s]
Z95 = 1.959963984540054
LSB = fit_mod.LSB
TICK = fit_mod.TICK


def truth_globals(t: dict[str, float]) -> dict[str, float]:
    """The truth in the fit's globals, at the joint (the emulator's gravity: mgl is a torque)."""
    l = t["length"]
    return {
        "J": t["rotor_inertia"] * cov.GEAR_RATIO**2 + t["mass"] * l**2,
        "b": t["viscous"] + t["damping"] * l**2,
        "k_e": t["k_e"],
        "coulomb": t["coulomb"],
        "mgl": t["mass"] * cov.G_PLANT * l,
        "mount": t["mount"],
    }


def smooth_stepper(c: Any) -> Any:
    """The rigid joint with the fit's friction: c tanh(omega / (LSB / 2)), RK4 (the ablation's (b))."""
    inv_eps, fc, cb, mgl, mount, inv_j = 1.0 / EPS_OLD, c.fc, c.b, c.mgl, c.mount, c.inv_j
    tanh, sin = math.tanh, math.sin

    def step(th: float, om: float, h: float, u: float, kb: float) -> tuple[float, float]:
        b = kb + cb

        def acc(x: float, w: float) -> float:
            return (u - b * w - fc * tanh(w * inv_eps) - mgl * sin(x - mount)) * inv_j

        hh = 0.5 * h
        a1 = acc(th, om)
        a2 = acc(th + hh * om, om + hh * a1)
        a3 = acc(th + hh * (om + hh * a1), om + hh * a2)
        a4 = acc(th + h * (om + hh * a2), om + h * a3)
        v2, v3, v4 = om + hh * a1, om + hh * a2, om + h * a3
        return th + h / 6.0 * (om + 2 * v2 + 2 * v3 + v4), om + h / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)

    return step


def old_simulate(
    p: dict[str, float], seg: Any, th0: np.ndarray, om0: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The fit's simulate before this study (commit 5a1fdfa): Coulomb friction c tanh(dq / (LSB / 2)),
    one RK4 step per sample (`--old-fit` patches it into hil.identify.fit)."""
    open_ = np.isnan(seg.duty)
    u = np.where(open_, 0.0, p["a"] * np.nan_to_num(seg.duty) * seg.volts)
    damp = np.where(open_, 0.0, p["a"] * p["k_e"]) + p["b"]
    inv_j, c, mgl, mount = 1.0 / p["J"], p["coulomb"], p["mgl"], p["mount"]
    n_s, n_l = seg.duty.shape
    th_out, om_out = np.empty((n_s, n_l)), np.empty((n_s, n_l))
    th, om = th0.astype(float).copy(), om0.astype(float).copy()
    for k in range(n_l):
        th_out[:, k], om_out[:, k] = th, om
        uk, dk, h = u[:, k], damp[:, k], seg.dt[:, k]

        def acc(x: np.ndarray, w: np.ndarray, uk: np.ndarray = uk, dk: np.ndarray = dk) -> np.ndarray:
            return (uk - dk * w - c * np.tanh(w / EPS_OLD) - mgl * np.sin(x - mount)) * inv_j

        hh = 0.5 * h
        v2 = om + hh * (a1 := acc(th, om))
        v3 = om + hh * (a2 := acc(th + hh * om, v2))
        v4 = om + h * (a3 := acc(th + hh * v2, v3))
        a4 = acc(th + h * v3, v4)
        th = th + h / 6.0 * (om + 2.0 * v2 + 2.0 * v3 + v4)
        om = om + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return th_out, om_out


def record(seed: int, smooth: bool) -> dict[str, Any]:
    """One identification with the emulator's true state at every read and the Goal PWM write times."""
    truth = cov.draw_truth(seed)
    cfg = load_config(cov.CONFIG, cov.overrides(truth))
    true_at: dict[float, tuple[float, float]] = {}
    writes: list[tuple[float, int]] = []
    captured: dict[str, Any] = {}
    servo = servo_mod.EmulatedServo
    orig_refresh, orig_write, orig_wor = servo_mod.refresh_present, servo.write, servo.write_or_register
    orig_stepper = physics_mod.rigid_stepper

    def refresh(sv: Any, s: Any) -> None:
        true_at[s.t] = (s.theta, s.omega)
        orig_refresh(sv, s)

    def logged(method: Any) -> Any:
        def wrapper(self: Any, *args: Any) -> int:
            err = method(self, *args)
            on = bool(self.register("Torque Enable"))
            writes.append((self.physics.state.t, self.register("Goal PWM") if on else 0))
            return err

        return wrapper

    orig_fit = session_mod.fit_model

    def fit_spy(traces: Any, truncated: bool, guess: dict, fixed: Any, period: float) -> Any:
        captured.update(truncated=truncated, guess=dict(guess), fixed=tuple(fixed), period=period)
        return orig_fit(traces, truncated, guess, fixed, period)

    servo_mod.refresh_present = refresh
    servo.write, servo.write_or_register = logged(orig_write), logged(orig_wor)
    session_mod.fit_model = fit_spy
    if smooth:
        physics_mod.rigid_stepper = smooth_stepper
    try:
        result = identify(cfg, IdentifyOptions(emulator=True, virtual_time=True), clock=VirtualClock())
    finally:
        servo_mod.refresh_present = orig_refresh
        servo.write, servo.write_or_register = orig_write, orig_wor
        session_mod.fit_model = orig_fit
        physics_mod.rigid_stepper = orig_stepper
    assert result.model_fit is not None, result.detail
    return {"truth": truth, "result": result, "true_at": true_at, "writes": writes, **captured}


def timing_check(rec: dict[str, Any]) -> dict[str, float]:
    """Per driven sample: the read's physics time against the trace's t, and the Goal PWM written then."""
    true_at, writes = rec["true_at"], rec["writes"]
    w_t = np.array([w[0] for w in writes])
    worst_read, worst_write, worst_duty, n = 0.0, 0.0, 0.0, 0
    for tr in rec["result"].record.traces:
        for t, d in zip(tr.t, tr.duty, strict=True):
            if not np.isfinite(d):
                continue
            worst_read = max(worst_read, 0.0 if t in true_at else math.inf)
            j = int(np.searchsorted(w_t, t, side="right")) - 1  # the last write up to t: the duty's
            worst_write = max(worst_write, abs(w_t[j] - t) if j >= 0 else math.inf)
            worst_duty = max(worst_duty, abs(writes[j][1] / 885.0 - d) if j >= 0 else math.inf)
            n += 1
    volts = np.concatenate([tr.voltage for tr in rec["result"].record.traces])
    volts = volts[np.isfinite(volts)]
    return {
        "driven_samples": n,
        "read_offset_s": worst_read,
        "write_offset_s": worst_write,
        "duty_diff": worst_duty,
        "volts_min": float(volts.min()),
        "volts_max": float(volts.max()),
    }


def _offset(rec: dict[str, Any]) -> float:
    """The reading's angle minus the emulator's (the driver's zero): the mean over every read."""
    dev = [th - rec["true_at"][t][0] for tr in rec["result"].record.traces
           for t, th in zip(tr.t, tr.theta, strict=True) if np.isfinite(th)]  # fmt: skip
    return TICK * round(float(np.mean(dev)) / TICK)  # whole ticks (turns): the rest is the rounding's


def variant_traces(rec: dict[str, Any], pos: str, vel: str) -> tuple[list[Any], bool]:
    """The recorded traces with Present Position / Velocity replaced (module docstring); `truncated` for
    the fit (whether it corrects the speed readings)."""
    true_at = rec["true_at"]
    out = []
    for tr in rec["result"].record.traces:
        ok = np.isfinite(tr.theta)
        th_true = np.array([true_at[t][0] if o else math.nan for t, o in zip(tr.t, ok, strict=True)])
        om_true = np.array([true_at[t][1] if o else math.nan for t, o in zip(tr.t, ok, strict=True)])
        # the servo's angle is the driver's (homing, mount): keep the reading's offset to the truth
        offset = rec.setdefault("offset", _offset(rec))
        theta = tr.theta if pos == "read" else th_true + offset
        dev = np.abs(tr.theta - th_true - offset)
        if np.nanmax(dev, initial=0.0) > (0.5 + 1e-6) * TICK:
            k = int(np.nanargmax(dev))
            raise AssertionError(
                f"{tr.name}: {k} {tr.t[k]} {tr.theta[k]} {th_true[k]} {offset} {dev[k] / TICK}"
            )
        assert np.nanmax(np.abs(tr.dtheta - om_true)) <= LSB, "velocity not the truth's"
        if vel == "read" or vel == "trunc_nocorr":
            dtheta = tr.dtheta
        elif vel == "exact":
            dtheta = om_true
        elif vel == "round":
            dtheta = np.round(om_true / LSB) * LSB
        else:
            raise ValueError(vel)
        out.append(dataclasses.replace(tr, theta=theta, dtheta=dtheta))
    return out, vel == "read"


VARIANTS = {  # label -> (position, velocity)
    "shipped: pos rounded, vel truncated + LSB/2 correction": ("read", "read"),
    "vel exact": ("read", "exact"),
    "vel rounded": ("read", "round"),
    "vel truncated, no correction": ("read", "trunc_nocorr"),
    "pos exact, vel exact": ("exact", "exact"),
    "pos exact, vel truncated + correction": ("exact", "read"),
}


FIT_NOW, FIT_OLD = "exact Coulomb (now)", "tanh(dq / (LSB/2)) (before)"


def run_seed(seed: int, smooth: bool, variants: list[str], fit: str = FIT_NOW) -> dict[str, Any]:
    t0 = time.process_time()
    rec = record(seed, smooth)
    want = truth_globals(rec["truth"])
    shipped = rec["result"].model_fit
    hw = {k: Z95 * shipped.sd(k) for k in KEYS}
    row: dict[str, Any] = {
        "seed": seed,
        "smooth": smooth,
        "fit": fit,
        "timing": timing_check(rec),
        "fits": {},
    }
    for label in variants:
        pos, vel = VARIANTS[label]
        if pos == "read" and vel == "read":
            mf = shipped
        else:
            traces, truncated = variant_traces(rec, pos, vel)
            mf = fit_mod.fit_model(traces, truncated, rec["guess"], rec["fixed"], rec["period"])
        diff = {k: mf.params[k] - want[k] for k in KEYS}
        diff["mount"] = math.remainder(diff["mount"], 2.0 * math.pi)  # the servo's angle: turns apart
        row["fits"][label] = {
            k: {
                "rel": diff[k] / abs(want[k]) if k != "mount" else math.nan,
                "abs": diff[k],
                "z": diff[k] / hw[k],
            }
            for k in KEYS
        }
    row["cpu_s"] = time.process_time() - t0
    return row


def _z(cell: dict[str, float], key: str) -> float:
    """The error in half-widths (the mount's across whole turns, also for rows saved before that)."""
    if key != "mount" or cell["z"] == 0.0:
        return cell["z"]
    hw = cell["abs"] / cell["z"]
    return math.remainder(cell["abs"], 2.0 * math.pi) / hw


def table(rows: list[dict[str, Any]]) -> str:
    """Mean signed error per key (+- its standard error over the truths), per variant and emulator."""
    lines = []
    for fit, smooth in [(f, s) for f in (FIT_OLD, FIT_NOW) for s in (False, True)]:
        sel = [r for r in rows if r["smooth"] == smooth and r.get("fit", FIT_OLD) == fit]
        if not sel:
            continue
        labels = list(dict.fromkeys(lab for r in sel for lab in r["fits"]))
        emu = "tanh friction (fit's)" if smooth else "exact stick-slip (shipped)"
        seeds = [r["seed"] for r in sel]
        lines.append(f"\nfit friction: {fit}; emulator friction: {emu}; {len(sel)} truths {seeds}")
        lines.append("| data fitted | " + " | ".join(KEYS) + " |")
        lines.append("|---|" + "---|" * len(KEYS))
        for lab in labels:
            cells = []
            for k in KEYS:
                z = np.array([_z(r["fits"][lab][k], k) for r in sel if lab in r["fits"]])
                rel = np.array([r["fits"][lab][k]["rel"] for r in sel if lab in r["fits"]])
                se = z.std(ddof=1) / math.sqrt(z.size) if z.size > 1 else math.nan
                cell = f"{z.mean():+.2f} ± {se:.2f}"
                if k != "mount":
                    cell += f" ({100 * rel.mean():+.3f} %)"
                cells.append(cell)
            lines.append(f"| {lab} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4, 5, 100, 101, 102, 103])
    ap.add_argument("--smooth", action="store_true", help="also the emulator with the fit's tanh friction")
    ap.add_argument("--only-smooth", action="store_true", help="only the tanh-friction emulator")
    ap.add_argument("--variants", nargs="+", type=int, help="indices into VARIANTS (default all)")
    ap.add_argument("--old-fit", action="store_true", help="the fit's tanh friction (before this study)")
    ap.add_argument("--save", type=Path)
    ap.add_argument("--merge", type=Path, nargs="+")
    args = ap.parse_args()
    rows: list[dict[str, Any]] = []
    for path in args.merge or []:
        rows += json.loads(path.read_text())
    labels = list(VARIANTS)
    if args.variants:
        labels = [labels[i] for i in args.variants]
    t0 = time.monotonic()
    if args.old_fit:
        fit_mod.simulate = old_simulate
    modes = [] if args.merge else ([True] if args.only_smooth else [False] + ([True] if args.smooth else []))
    for smooth in modes:
        for seed in args.seeds:
            fit = FIT_OLD if args.old_fit else FIT_NOW
            row = run_seed(seed, smooth, labels if not smooth else labels[:2], fit)
            rows.append(row)
            print(f"  seed {seed} smooth={smooth}: {row['cpu_s']:.0f} s CPU, {row['timing']}", flush=True)
            if args.save:
                args.save.write_text(json.dumps(rows, indent=1))
    print(table(rows))
    print(f"wall time {time.monotonic() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
