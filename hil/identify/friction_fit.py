"""Which friction model the data support: the main fit's Coulomb-viscous model (hil.identify.fit) or a
richer one (Stribeck and directional load-dependent, hil.models.gear_friction) fitted on the main fit's
rigid body, each judged on held-out data.

The richer fit holds the rigid body (RIGID: J, b, k_e, m g l, a, mount) at the main fit's estimates and
frees only the Coulomb level and the richer terms. Fitted together with the rigid body, the Stribeck and
load terms trade against the viscous term and the inertia (on tests/e2e/test_identify.py's plant under
--anchor mass the drag came out 19 % low, where the main fit, whose intervals hil.identify.covariance
checks, is within 5 %). So identify's rigid body is always the main fit's, and the fragment's friction is
fitted to that rigid body: the file is one consistent model whichever friction it carries. The price: on
a plant with motor-side load friction (K_lm) the main fit takes the lost drive as a heavier joint (J and m
g l up by about 1 / (1 - K_lm) under the motor anchor), which the richer terms cannot undo.

Both models are scored with one simulator, so that the friction terms are the only difference: the joint
model of hil.identify.fit with the friction as a budget applied by clipping the stopping torque (BAM's
integration, arXiv 2410.08650; facts/actuator-models.md), semi-implicit Euler at a quarter of the loop
period:

    tau_m = a (d V - k_e dq)  (0 with the bridge open),   tau_e = -m g l sin(q - mount)
    D = a k_e (driven) + b,   tau_stop = (J / h - D / 2) dq + a d V + tau_e
    friction = -clip(tau_stop, -tau_fm, tau_fm),   dq <- (tau_stop + friction) / (J / h + D / 2),   q += h dq

(the damping at the step's mean speed: trapezoidal, second order in it; a stopping torque within the
budget ends the step at rest exactly)

A joint whose stopping torque is within the budget stops exactly (no tanh creep), so every sample counts,
the stuck ones included (the main fit leaves them out): sticking at the ramps' reversals and the
breakaway steps is what the Stribeck and load terms are identified from.

Which terms, and why (what a position/velocity reading in PWM mode can tell apart):
- K_c and K_cs with omega_s: the budget at rest (breakaway steps, the ramps' reversals) against the one in
  motion (swings, rotations); alpha, the decay's shape, is not fitted but chosen from ALPHAS (1, 2) on the
  held-out data: fitted freely it trades against omega_s (and, with the rigid body free, against the
  viscous term: alpha 0.52 at its bound and intervals of +-500 % on tests/e2e/test_identify.py's plant);
  BAM's fits have 0.84 (MX-64) and 1.14 (MX-106), and 8.7 for the XL330, whose near-step decay 2 stands
  closer to than 1;
- K_lm, K_lms (motor side): in PWM mode tau_m is known from the duty, the supply and the speed, and the
  gearbox takes a fraction of it when driving (K_lm |tau_m| against the motion) that it gives back when
  braking: driving and braking legs (prbs, ramps, duty 0 shorts) tell the two apart. With the rigid body
  held, whose J and m g l already took the drive lost when driving, the fit's K_lm is what the braking
  legs show beyond that, not the gearbox's own coefficient;
- K_le, K_les (load side): with the bridge open tau_m = 0, so the free swings' friction is K_c + K_le |m g
  l sin q|: a decay whose friction grows with the angle;
- not BAM's quadratic terms: at bench torques K_q tau^2 is ~0.01 N m, only while the torques oppose, and
  the fit finds no direction in the data that the linear terms do not already explain.

Held-out validation: the records are cut into windows of WINDOW samples, taken alternately for the fit
and for validation (so both sets span every leg kind; at most MAX_WINDOWS each, evenly spread). The richer
fit is multiple shooting on its windows (each window's initial state fitted with the friction terms). On
the held-out windows both models' globals are frozen and only each window's initial state (two numbers
per WINDOW samples, a nuisance both models get alike) is fitted; their position RMS is the held-out
error. The richer model is chosen only when its held-out RMS is lower than the Coulomb-viscous one's by
MARGIN (relative) and by at least a tenth of an encoder tick.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.sparse import csr_matrix

from hil.identify.covariance import cluster_jackknife, student_scale
from hil.identify.experiments import Trace
from hil.identify.fit import TICK, ModelFit, Segments, make_segments

__all__ = [
    "RIGID",
    "FrictionChoice",
    "choose_friction",
    "cv_model",
    "fit_friction",
    "held_out_rms",
    "simulate",
    "split",
    "windows",
]

KINDS = ("breakaway", "prbs", "swing", "rotation", "ramp")
RIGID = ("J", "b", "k_e", "mgl", "a", "mount")  # held at the main fit's values in the richer fit
RICH = ("stribeck", "stribeck_velocity", "load_motor", "load_external", "load_motor_stribeck",
        "load_external_stribeck")  # fmt: skip
ALPHAS = (1.0, 2.0)  # the Stribeck exponents tried; the held-out data pick one (module docstring)
N_SUB = 4  # Euler substeps per loop period
WINDOW = 250  # samples per window
MAX_WINDOWS = 40  # per set (fit, held out)
MARGIN = 0.10  # the richer model must lower the held-out RMS by this fraction
ABS_MARGIN = 0.1 * TICK  # ... and by at least this [rad]
CV_ZERO = {"stribeck": 0.0, "stribeck_velocity": 1.0, "stribeck_exponent": 1.0, "load_motor": 0.0,
           "load_external": 0.0, "load_motor_stribeck": 0.0, "load_external_stribeck": 0.0}  # fmt: skip


def windows(traces: Sequence[Trace], truncated: bool, period: float, length: int = WINDOW) -> Segments:
    """Consecutive windows of `length` samples (the last of a leg at least length / 4, padded with zero
    weight) of every leg of KINDS, the stuck samples included; a window ends at a missed read or a gap of
    more than 20 periods (hil.identify.fit.make_segments)."""
    return make_segments(traces, truncated, period, length, max(20, length // 4), KINDS, keep_rest=True)


def split(seg: Segments) -> tuple[Segments, Segments]:
    """(fit, held out): alternate windows, the first to the fit."""

    def take(idx: np.ndarray) -> Segments:
        cols = [getattr(seg, n)[idx] for n in ("duty", "volts", "theta", "omega", "w_theta", "w_omega", "dt")]
        return Segments(*cols, origin=tuple(seg.origin[i] for i in idx))

    n = seg.duty.shape[0]
    if n < 2:
        raise ValueError("too little data to hold any out: record a longer sequence")
    fit, held = np.arange(0, n, 2), np.arange(1, n, 2)
    # at most MAX_WINDOWS each, evenly spread over the sequence: the fits' cost stays bounded (about a
    # minute of CPU) however long the legs ran, and every leg kind stays in both sets
    fit = fit[np.unique(np.linspace(0, fit.size - 1, min(fit.size, MAX_WINDOWS)).round().astype(int))]
    held = held[np.unique(np.linspace(0, held.size - 1, min(held.size, MAX_WINDOWS)).round().astype(int))]
    return take(fit), take(held)


def _budget(p: dict, tau_m: np.ndarray, tau_e: np.ndarray, om: np.ndarray) -> np.ndarray:
    """tau_fm of hil.models.gear_friction, vectorized (alpha p["stribeck_exponent"], 1 or 2)."""
    x = np.abs(om) / p["stribeck_velocity"]
    alpha = p["stribeck_exponent"]  # an array in the batched Jacobian, where every global is one
    s = np.exp(-x) if np.all(alpha == 1.0) else np.exp(-(x**alpha))
    return (
        p["coulomb"]
        + s * (p["stribeck"] + np.abs(p["load_external_stribeck"] * tau_e - p["load_motor_stribeck"] * tau_m))
        + np.abs(p["load_external"] * tau_e - p["load_motor"] * tau_m)
    )


def _run(
    p: dict, duty: np.ndarray, volts: np.ndarray, dt: np.ndarray, th0: np.ndarray, om0: np.ndarray, n_sub: int
) -> tuple[np.ndarray, np.ndarray]:
    """The integration behind `simulate`; p's values may be arrays (one per window: the batched
    Jacobian)."""
    open_ = np.isnan(duty)
    a = np.reshape(p["a"], (-1, 1))
    u = np.where(open_, 0.0, a * np.nan_to_num(duty) * volts)
    kb = np.where(open_, 0.0, a * np.reshape(p["k_e"], (-1, 1)))
    j, b, mgl, mount = p["J"], p["b"], p["mgl"], p["mount"]
    rich = any(np.any(np.asarray(p[n]) != 0.0) for n in RICH if n != "stribeck_velocity")
    fc = p["coulomb"]
    n_s, n_l = duty.shape
    th_out, om_out = np.empty((n_s, n_l)), np.empty((n_s, n_l))
    th, om = th0.astype(float).copy(), om0.astype(float).copy()
    sin, clip = np.sin, np.clip
    for k in range(n_l):
        th_out[:, k], om_out[:, k] = th, om
        uk, kbk, h = u[:, k], kb[:, k], dt[:, k] / n_sub
        jh = j / h
        half_d = 0.5 * (kbk + b)
        for _ in range(n_sub):
            # the damping (back-EMF and viscous) at the step's mean speed (trapezoidal: explicit damping
            # would bias the fitted b by the back-EMF's h/2 share), the budget clipping what would stop it
            tau_e = -mgl * sin(th - mount)
            fm = _budget(p, uk - kbk * om, tau_e, om) if rich else fc
            stop = (jh - half_d) * om + uk + tau_e
            om = (stop - clip(stop, -fm, fm)) / (jh + half_d)
            th = th + h * om
    return th_out, om_out


def simulate(
    p: dict[str, float], seg: Segments, th0: np.ndarray, om0: np.ndarray, n_sub: int = N_SUB
) -> tuple[np.ndarray, np.ndarray]:
    """(theta, omega) (S, L) at the sample times from (th0, om0): `n_sub` clipped semi-implicit Euler
    steps per sample interval (module docstring), the sample's duty held over it."""
    return _run(p, seg.duty, seg.volts, seg.dt, th0, om0, n_sub)


def _solve(
    seg: Segments, p0: dict[str, float], free: Sequence[str], lo: dict[str, float], hi: dict[str, float]
) -> tuple[dict[str, float], np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """Least squares of `free` and every window's initial state: (params, th0, om0, cov of free (the
    segment jackknife, Student's t), its classic s^2 (J^T J)^-1, s2).
    The Jacobian is forward differences, all columns in one batched integration (the windows stacked once
    per perturbed global, plus once for every initial angle and once for every initial speed: a window's
    initial state moves only its own rows)."""
    n_g, (n_s, n_l) = len(free), seg.duty.shape
    reps = n_g + 3
    tiled = [np.tile(x, (reps, 1)) for x in (seg.duty, seg.volts, seg.dt)]
    w_th, w_om = seg.w_theta, seg.w_omega

    def unpack(z: np.ndarray) -> tuple[dict, np.ndarray, np.ndarray]:
        p = dict(p0)
        p.update({n: float(z[i]) for i, n in enumerate(free)})
        return p, z[n_g : n_g + n_s], z[n_g + n_s :]

    def residuals(z: np.ndarray) -> np.ndarray:
        p, a, w = unpack(z)
        th, om = simulate(p, seg, a, w)
        return np.concatenate([((th - seg.theta) * w_th).ravel(), ((om - seg.omega) * w_om).ravel()])

    def jacobian(z: np.ndarray) -> np.ndarray:
        p, a, w = unpack(z)
        steps = np.array([1e-6 * max(abs(p[n]), 1e-4) for n in free] + [1e-7, 1e-6])
        batch = {n: np.full(reps * n_s, float(v)) if np.ndim(v) == 0 else v for n, v in p.items()}
        for i, n in enumerate(free):
            batch[n][(i + 1) * n_s : (i + 2) * n_s] += steps[i]
        th0, om0 = np.tile(a, reps), np.tile(w, reps)
        th0[(n_g + 1) * n_s : (n_g + 2) * n_s] += steps[n_g]
        om0[(n_g + 2) * n_s :] += steps[n_g + 1]
        th, om = _run(batch, *tiled, th0, om0, N_SUB)
        th, om = th.reshape(reps, n_s, n_l), om.reshape(reps, n_s, n_l)
        d_th = (th[1:] - th[0]) / steps[:, None, None] * w_th
        d_om = (om[1:] - om[0]) / steps[:, None, None] * w_om
        # sparse: the globals' columns are dense, each initial state's only its window's rows (lsmr then
        # solves the trust-region steps; a dense SVD of this shape costs seconds per iteration)
        n_r = n_s * n_l
        rows = np.arange(2 * n_r)
        win = np.tile(np.arange(n_r) // n_l, 2)
        data = [np.concatenate([d_th[i].ravel(), d_om[i].ravel()]) for i in range(n_g + 2)]
        r_idx = np.concatenate([np.repeat(rows, n_g), rows, rows])
        c_idx = np.concatenate([np.tile(np.arange(n_g), 2 * n_r), n_g + win, n_g + n_s + win])
        vals = np.concatenate(
            [np.stack(data[:n_g], axis=1).ravel() if n_g else np.empty(0), data[n_g], data[n_g + 1]]
        )
        return csr_matrix((vals, (r_idx, c_idx)), shape=(2 * n_r, n_g + 2 * n_s))

    z0 = np.concatenate([[p0[n] for n in free], seg.theta[:, 0], seg.omega[:, 0]])
    lo_v = np.concatenate([[lo.get(n, -np.inf) for n in free], np.full(2 * n_s, -np.inf)])
    hi_v = np.concatenate([[hi.get(n, np.inf) for n in free], np.full(2 * n_s, np.inf)])
    z0 = np.where(z0 <= lo_v, lo_v + 1e-9, np.where(z0 >= hi_v, hi_v - 1e-9, z0))  # strictly inside
    # ftol 1e-6: the cost's last 1e-6 moves the estimates far less than their intervals; a bounded number
    # of evaluations keeps identify's run time bounded on a slow host
    res = least_squares(residuals, z0, jac=jacobian, bounds=(lo_v, hi_v), x_scale="jac", tr_solver="lsmr",
                        ftol=1e-6, xtol=1e-6, max_nfev=120)  # fmt: skip
    n_res = int(np.count_nonzero(w_th) + np.count_nonzero(w_om))
    s2 = float(2.0 * res.cost / max(1, n_res - z0.size))
    cov_iid = s2 * np.linalg.pinv((res.jac.T @ res.jac).toarray())[:n_g, :n_g]
    # the segment jackknife with Student's t of hil.identify.covariance, as the main fit's: the residual is
    # the servo's quantization, correlated inside a window, and s^2 (J^T J)^-1 alone was 2-5x too narrow
    # (issue 24)
    cluster = np.tile(np.repeat(np.arange(n_s), n_l), 2)
    cov = cluster_jackknife(res.jac, res.fun, cluster, n_g) * student_scale(n_s) if n_g else cov_iid
    p, a, w = unpack(res.x)
    return p, a.copy(), w.copy(), cov, cov_iid, s2


def _rms(p: dict[str, float], seg: Segments, th0: np.ndarray, om0: np.ndarray) -> tuple[float, float]:
    th, om = simulate(p, seg, th0, om0)
    m_th, m_om = seg.w_theta > 0, seg.w_omega > 0
    return (
        float(np.sqrt(np.mean((th - seg.theta)[m_th] ** 2))),
        float(np.sqrt(np.mean((om - seg.omega)[m_om] ** 2))),
    )


LOWER = {"J": 1e-9, "b": 0.0, "k_e": 0.0, "coulomb": 0.0, "mgl": 1e-9, "a": 1e-9, "stribeck": 0.0,
         "stribeck_velocity": 0.05, "load_motor": 0.0, "load_external": 0.0, "load_motor_stribeck": 0.0,
         "load_external_stribeck": 0.0}  # fmt: skip
UPPER = {"stribeck_velocity": 20.0, "load_motor": 0.45, "load_external": 0.9, "load_motor_stribeck": 0.45,
         "load_external_stribeck": 0.9}  # fmt: skip
RICH_GUESS = {"stribeck": 0.5, "stribeck_velocity": 1.0, "load_motor": 0.05, "load_external": 0.02,
              "load_motor_stribeck": 0.05, "load_external_stribeck": 0.02}  # fmt: skip


def cv_model(main: dict[str, float]) -> dict[str, float]:
    """The main fit's Coulomb-viscous model in this module's terms: its rigid body (RIGID) and Coulomb
    level, the richer terms at 0."""
    return {**CV_ZERO, **{n: main[n] for n in (*RIGID, "coulomb")}}


def fit_friction(seg: Segments, rigid: dict[str, float], alpha: float = 1.0) -> ModelFit:
    """The richer budget with the Stribeck exponent `alpha`, fitted on `seg` by multiple shooting with the
    rigid body (RIGID) held at `rigid`, the main fit's estimates: only the Coulomb level and RICH are free,
    started from scale-free guesses (the Stribeck peak as a share of the main fit's Coulomb level). The
    covariance is the friction terms' given that rigid body."""
    p0 = {**cv_model(rigid), "stribeck_exponent": alpha}
    p0.update({n: RICH_GUESS[n] * (rigid["coulomb"] if n == "stribeck" else 1.0) for n in RICH})
    free = ("coulomb", *RICH)
    p, th0, om0, cov, cov_iid, s2 = _solve(seg, p0, free, LOWER, UPPER)
    rms_th, rms_om = _rms(p, seg, th0, om0)
    n_res = int(np.count_nonzero(seg.w_theta) + np.count_nonzero(seg.w_omega))
    return ModelFit(p, free, cov, rms_th, rms_om, s2, n_res, seg, th0, om0, cov_iid)


def held_out_rms(p: dict[str, float], seg: Segments) -> float:
    """Position RMS [rad] on held-out windows with the globals `p` frozen, each window's initial state
    fitted (module docstring)."""
    q, th0, om0, *_ = _solve(seg, p, (), LOWER, UPPER)
    return _rms(q, seg, th0, om0)[0]


@dataclass(frozen=True, slots=True, eq=False)
class FrictionChoice:
    """The Coulomb-viscous model (`cv`: the main fit's estimates, hil.identify.fit, the richer terms at 0)
    and the richer friction fitted on its rigid body, their held-out position RMS [rad] and the model the
    data support ("coulomb-viscous" or "stribeck-load"), with the windows used for each."""

    cv: dict[str, float]
    rich: ModelFit
    held_out_cv: float
    held_out_rich: float
    chosen: str
    n_fit: int
    n_held_out: int

    def verdict(self) -> str:
        """One line for the report: the numbers and the rule."""
        gain = 1.0 - self.held_out_rich / self.held_out_cv if self.held_out_cv > 0 else 0.0
        return (
            f"friction model: {self.chosen} (held-out position RMS {self.held_out_cv * 1e3:.3f} mrad "
            f"Coulomb-viscous, {self.held_out_rich * 1e3:.3f} mrad Stribeck + load, {100 * gain:+.1f} %; "
            f"the richer one needs -{100 * MARGIN:.0f} %; "
            f"{self.n_fit} windows fitted, {self.n_held_out} held out)"
        )


def choose_friction(
    traces: Sequence[Trace], truncated: bool, main: dict[str, float], period: float
) -> FrictionChoice:
    """The main fit's Coulomb-viscous model (`main`: its estimates, RIGID and the Coulomb level) against the
    richer friction on its rigid body (one fit per exponent in ALPHAS, on alternate windows), both scored
    on the others; pick by the margin rule."""
    fit_seg, held = split(windows(traces, truncated, period))
    cv = cv_model(main)
    r_cv = held_out_rms(cv, held)
    fits = [fit_friction(fit_seg, main, alpha=a) for a in ALPHAS]
    scores = [held_out_rms(f.params, held) for f in fits]
    k = min(range(len(fits)), key=scores.__getitem__)
    rich, r_rich = fits[k], scores[k]
    better = r_rich <= (1.0 - MARGIN) * r_cv and r_cv - r_rich >= ABS_MARGIN
    chosen = "stribeck-load" if better else "coulomb-viscous"
    return FrictionChoice(cv, rich, r_cv, r_rich, chosen, fit_seg.duty.shape[0], held.duty.shape[0])
