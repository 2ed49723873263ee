"""The fits: the velocity reading's rounding, the joint model by least squares, the breakaway torque.

Model (drivers/motor_model.py and hil/models/pendulum.py, at the joint; a = k_t / R):

    J ddq = a (d V - k_e dq) - b dq - c sign(dq) - m g l sin(q - mount)       (driven at duty d)
    J ddq =                  - b dq - c sign(dq) - m g l sin(q - mount)       (torque off: bridge open)

What the servo can observe: only ratios to J (a/J, a k_e/J, b/J, c/J, m g l/J) -- the whole equation can
be multiplied by a constant without changing any reading (the MX-28 has no current sensor). One torque
scale must therefore come from outside: the datasheet's stall torque a = k_t / R ("motor" anchor, the
default) or the pendulum mass weighed on a scale ("mass" anchor, m g l with l from the config). k_t and R
only ever appear as k_t / R and k_t k_e / R, so k_t is kept from the config and R follows. b is the
joint's whole viscous damping: the gearbox's viscous friction and the pendulum's drag k l^2 act on the
same speed and cannot be told apart at the joint.

The fit is output error with multiple shooting: the records are cut into short segments, each simulated
(RK4 at the loop period, duty held over each period, the Coulomb friction's reversals and sticking
resolved inside the step as the gears have them) from its own
fitted initial state, against Present Position (quantization tick / sqrt 12) and Present Velocity
(corrected for truncation when the velocity check says so; LSB / sqrt 12). Confidence intervals: the
delete-one-segment jackknife over the segments, with Student's t (hil.identify.covariance: the
quantization error is not white, so the classic s^2 (J^T J)^-1 was 2-5 x too narrow, and a segment that
carries much of a parameter's information hides part of its error in its own residual); s^2, the
residual variance per degree of freedom, is kept as the check that the quantization explains the
residual.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.optimize import least_squares
from scipy.sparse import lil_matrix

from drivers.control_table import RAD_PER_TICK, RAD_S_PER_P2_VEL
from hil.identify.covariance import cluster_jackknife, student_scale
from hil.identify.experiments import BreakawayStep, Trace

LSB = RAD_S_PER_P2_VEL
TICK = RAD_PER_TICK
SIGMA_THETA = TICK / math.sqrt(12.0)
SIGMA_OMEGA = LSB / math.sqrt(12.0)
FIT_KINDS = ("prbs", "swing", "rotation")
GLOBALS = ("J", "b", "k_e", "coulomb", "mgl", "a", "mount")


@dataclass(frozen=True, slots=True)
class VelocityCheck:
    """Present Velocity against the change of Present Position over monotonic runs: the mean offset of
    the reading toward zero in LSB (truncation: about -0.5, rounding: about 0), the runs and seconds used."""

    offset_lsb: float
    truncated: bool
    runs: int
    seconds: float


def velocity_check(traces: Sequence[Trace], period: float, min_run_s: float = 0.5) -> VelocityCheck:
    """Over every run of at least `min_run_s` with the reading of one sign and |reading| >= 2 LSB, compare
    the trapezoid integral of the reading with the position change (exact to one tick): a reading that
    truncates toward zero falls short by LSB / 2 on average over speeds that span many LSBs."""
    num, den, runs = 0.0, 0.0, 0
    n_min = max(2, int(min_run_s / period))
    for tr in traces:
        v, th = tr.dtheta, tr.theta
        good = np.isfinite(v) & np.isfinite(th) & (np.abs(v) >= 2 * LSB)
        sign = np.sign(v)
        k = 0
        while k < v.size:
            if not good[k]:
                k += 1
                continue
            j = k
            while j + 1 < v.size and good[j + 1] and sign[j + 1] == sign[k]:
                j += 1
            if j - k + 1 >= n_min:
                dt = np.diff(tr.t[k : j + 1])  # the actual sample times: a late cycle is a longer step
                integral = float(np.sum(0.5 * (v[k:j] + v[k + 1 : j + 1]) * dt))
                shortfall = (integral - float(th[j] - th[k])) * float(sign[k])  # < 0: reads low
                num += shortfall
                den += float(tr.t[j] - tr.t[k])
                runs += 1
            k = j + 1
    if den == 0.0:
        return VelocityCheck(math.nan, True, 0, 0.0)
    offset = num / den / LSB
    return VelocityCheck(offset, abs(offset + 0.5) < abs(offset), runs, den)


@dataclass(frozen=True, slots=True, eq=False)
class Segments:
    """Equal-length windows (S, L) of the records: duty (NaN: open), volts, measured angle and corrected
    speed, their weights (0: not fitted), the step to the next sample [s], and where each window came
    from (trace index, first sample)."""

    duty: np.ndarray
    volts: np.ndarray
    theta: np.ndarray
    omega: np.ndarray
    w_theta: np.ndarray
    w_omega: np.ndarray
    dt: np.ndarray
    origin: tuple[tuple[int, int], ...]


def _at_rest(v: np.ndarray, th: np.ndarray, half: int = 15) -> np.ndarray:
    """Samples inside a stretch of zero speed readings and at most one tick of motion (stuck: stiction
    acts there, which the model does not have)."""
    n = v.size
    rest = np.zeros(n, dtype=bool)
    zero = np.nan_to_num(v, nan=1.0) == 0.0
    for k in range(n):
        a, b = max(0, k - half), min(n, k + half + 1)
        w = th[a:b]
        w = w[np.isfinite(w)]
        rest[k] = bool(zero[a:b].all()) and w.size > 0 and float(w.max() - w.min()) <= 1.5 * TICK
    return rest


def corrected_speed(v: np.ndarray, truncated: bool) -> tuple[np.ndarray, np.ndarray]:
    """The speed a reading stands for and its standard deviation: a truncated reading r != 0 means the
    speed lies in [r, r + LSB) away from zero (centre r + LSB/2); r = 0 means (-LSB, LSB)."""
    if not truncated:
        return v.copy(), np.full(v.shape, SIGMA_OMEGA)
    out = v + np.sign(v) * 0.5 * LSB
    sd = np.where(v == 0.0, LSB / math.sqrt(3.0), SIGMA_OMEGA)
    return out, sd


def make_segments(
    traces: Sequence[Trace],
    truncated: bool,
    period: float,
    length: int = 250,
    min_len: int = 40,
    kinds: Sequence[str] = FIT_KINDS,
    keep_rest: bool = False,
) -> Segments:
    """Windows of up to `length` fitted samples of the legs of `kinds`; a window ends at rest (unless
    `keep_rest`: hil.identify.friction_fit fits the stuck samples too), at a missed read and at a gap of
    more than 20 periods. Shorter gaps (overruns skip deadlines) are steps of their own length: the duty
    written at a sample is held until the next one. Padded with zero weight to `length`."""
    rows: list[tuple[np.ndarray, ...]] = []
    origin: list[tuple[int, int]] = []
    for i, tr in enumerate(traces):
        if tr.kind not in kinds or tr.t.size < min_len:
            continue
        ok = np.isfinite(tr.theta)
        ok &= np.isfinite(tr.dtheta) if keep_rest else ~_at_rest(tr.dtheta, tr.theta)
        steps = np.append(np.diff(tr.t), period)
        on_time = steps < 20.0 * period
        volts = _ffill(tr.voltage)
        om, sd = corrected_speed(np.nan_to_num(tr.dtheta), truncated)
        k = 0
        while k < ok.size:
            if not ok[k]:
                k += 1
                continue
            j = k
            while j + 1 < ok.size and ok[j + 1] and on_time[j] and j + 1 - k < length:
                j += 1
            n = j - k + 1
            if n >= min_len:
                sl = slice(k, j + 1)
                pad = length - n
                rows.append(
                    (
                        np.pad(tr.duty[sl], (0, pad), mode="edge"),
                        np.pad(volts[sl], (0, pad), mode="edge"),
                        np.pad(tr.theta[sl], (0, pad), mode="edge"),
                        np.pad(om[sl], (0, pad), mode="edge"),
                        np.pad(np.full(n, 1.0 / SIGMA_THETA), (0, pad)),
                        np.pad(1.0 / sd[sl], (0, pad)),
                        np.pad(steps[sl], (0, pad), constant_values=period),
                    )
                )
                origin.append((i, k))
            k = j + 1
    if not rows:
        what = "data to fit the friction on: no leg of " + ", ".join(kinds) if keep_rest else "moving data"
        raise ValueError(f"no {what} to fit: the joint never moved (check power and the duty bound)")
    cols = [np.stack([r[c] for r in rows]) for c in range(7)]
    return Segments(*cols, origin=tuple(origin))


def _ffill(x: np.ndarray) -> np.ndarray:
    out = x.copy()
    last = next((float(v) for v in out if np.isfinite(v)), 12.0)
    for k, v in enumerate(out):
        if np.isfinite(v):
            last = float(v)
        else:
            out[k] = last
    return out


def _rk4(x: float, w: float, h: float, uf: float, dk: float, mgl: float) -> tuple[float, float]:
    """One classical RK4 step of ddx = uf - dk dx - mgl sin(x), everything per unit inertia and uf (drive
    plus friction) held: the scalar step of the few segments that stop inside a step."""
    hh = 0.5 * h
    a1 = uf - dk * w - mgl * math.sin(x)
    v2 = w + hh * a1
    a2 = uf - dk * v2 - mgl * math.sin(x + hh * w)
    v3 = w + hh * a2
    a3 = uf - dk * v3 - mgl * math.sin(x + hh * v2)
    v4 = w + h * a3
    a4 = uf - dk * v4 - mgl * math.sin(x + h * v3)
    h6 = h / 6.0
    return x + h6 * (w + 2.0 * v2 + 2.0 * v3 + v4), w + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)


def _turn(x: float, w: float, h: float, u: float, dk: float, c: float, mgl: float) -> tuple[float, float]:
    """A step in which the joint stops (its Euler-predicted end speed changes sign) or starts at rest:
    RK4 up to the stop, then from rest, stuck while the net torque is within the Coulomb friction c, else
    sliding toward it (sim_backend.stepper's rule, BAM's clipping of the stopping torque)."""
    if w != 0.0:
        f = -c if w > 0.0 else c
        a1 = u + f - dk * w - mgl * math.sin(x)
        frac = min(1.0, max(0.0, -w / (h * a1))) if a1 != 0.0 else 1.0
        x, _ = _rk4(x, w, frac * h, u + f, dk, mgl)
        h *= 1.0 - frac
    net = u - mgl * math.sin(x)
    if abs(net) <= c or h <= 0.0:
        return x, 0.0
    return _rk4(x, 0.0, h, u + (-c if net > 0.0 else c), dk, mgl)


def simulate(
    p: dict[str, float], seg: Segments, th0: np.ndarray, om0: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(theta, omega) (S, L) at the sample times from (th0, om0): one RK4 step per sample interval, the
    sample's duty held over it, and the Coulomb friction as the servo's gears have it, exactly: -c sign(dq)
    held over a step, and a step in which the speed would change sign split at the (Euler-predicted)
    stop, the rest of it from rest (stuck while |net torque| <= c), as sim_backend.stepper does.

    Not a smoothed sign: c tanh(dq / (LSB / 2)) at the loop period, as before, has less friction than the
    gears through every reversal, and the fit made up for it with a larger Coulomb level and a smaller
    viscous slope on every truth, even from exact readings (docs/identify_coverage.md, the ablation)."""
    open_ = np.isnan(seg.duty)
    inv_j = 1.0 / p["J"]
    # per unit inertia, in x = theta - mount: one multiplication and one subtraction less per stage
    u = np.where(open_, 0.0, p["a"] * inv_j * np.nan_to_num(seg.duty) * seg.volts)
    damp = (np.where(open_, 0.0, p["a"] * p["k_e"]) + p["b"]) * inv_j
    c, mgl, mount = p["coulomb"] * inv_j, p["mgl"] * inv_j, p["mount"]
    n_s, n_l = seg.duty.shape
    th_out, om_out = np.empty((n_s, n_l)), np.empty((n_s, n_l))
    x, om = th0.astype(float) - mount, om0.astype(float).copy()
    sin, sign = np.sin, np.sign
    for k in range(n_l):
        th_out[:, k], om_out[:, k] = x + mount, om
        uk, dk, h = u[:, k], damp[:, k], seg.dt[:, k]
        s = sign(om)
        uf = uk - c * s
        a1 = uf - dk * om - mgl * sin(x)
        turn = (om + h * a1) * s <= 0.0  # stops inside the step, or is at rest
        hh = 0.5 * h
        v2 = om + hh * a1
        a2 = uf - dk * v2 - mgl * sin(x + hh * om)
        v3 = om + hh * a2
        a3 = uf - dk * v3 - mgl * sin(x + hh * v2)
        v4 = om + h * a3
        a4 = uf - dk * v4 - mgl * sin(x + h * v3)
        h6 = h / 6.0
        x_n = x + h6 * (om + 2.0 * v2 + 2.0 * v3 + v4)
        om_n = om + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        if turn.any():
            for i in np.flatnonzero(turn).tolist():  # a few segments: scalar steps are cheaper
                x_n[i], om_n[i] = _turn(
                    float(x[i]), float(om[i]), float(h[i]), float(uk[i]), float(dk[i]), c, mgl
                )
        x, om = x_n, om_n
    return th_out, om_out


@dataclass(frozen=True, slots=True, eq=False)
class ModelFit:
    """The fitted joint model: every global parameter (fixed ones included, with zero variance), the
    covariance of the free ones (`free` order; hil.identify.covariance: the segment jackknife times
    (t_0.975,G-1 / z_0.975)^2, so that +-1.96 sd is the t interval), residual RMS per channel, the
    residual variance per degree of freedom (1 = the quantization explains the residual), the segments
    with their fitted initial states (for the figures), and the classic s^2 (J^T J)^-1 that `cov`
    replaced (for tools/identify_coverage.py's before and after)."""

    params: dict[str, float]
    free: tuple[str, ...]
    cov: np.ndarray
    rms_theta: float
    rms_omega: float
    s2: float
    n_residuals: int
    segments: Segments
    th0: np.ndarray
    om0: np.ndarray
    cov_iid: np.ndarray

    def sd(self, name: str) -> float:
        if name not in self.free:
            return 0.0
        i = self.free.index(name)
        return float(math.sqrt(max(self.cov[i, i], 0.0)))


def fit_model(
    traces: Sequence[Trace], truncated: bool, guess: dict[str, float], fixed: Sequence[str], period: float
) -> ModelFit:
    """Least squares of `GLOBALS` minus `fixed` (taken from `guess`) plus every segment's initial state."""
    seg = make_segments(traces, truncated, period)
    free = tuple(n for n in GLOBALS if n not in fixed)
    n_g, n_s, n_l = len(free), seg.duty.shape[0], seg.duty.shape[1]

    def unpack(z: np.ndarray) -> tuple[dict[str, float], np.ndarray, np.ndarray]:
        p = dict(guess)
        p.update({n: float(z[i]) for i, n in enumerate(free)})
        return p, z[n_g : n_g + n_s], z[n_g + n_s :]

    def residuals(z: np.ndarray) -> np.ndarray:
        p, th0, om0 = unpack(z)
        th, om = simulate(p, seg, th0, om0)
        r_th = (th - seg.theta) * seg.w_theta
        r_om = (om - seg.omega) * seg.w_omega
        return np.concatenate([r_th.ravel(), r_om.ravel()])

    sparsity = lil_matrix((2 * n_s * n_l, n_g + 2 * n_s), dtype=int)
    sparsity[:, :n_g] = 1
    for s in range(n_s):
        rows = np.r_[s * n_l : (s + 1) * n_l, n_s * n_l + s * n_l : n_s * n_l + (s + 1) * n_l]
        sparsity[rows, n_g + s] = 1
        sparsity[rows, n_g + n_s + s] = 1
    z0 = np.concatenate([[guess[n] for n in free], seg.theta[:, 0], seg.omega[:, 0]])
    lo = np.full(z0.size, -np.inf)
    for i, n in enumerate(free):
        if n != "mount":
            lo[i] = 0.0 if n in ("b", "coulomb") else 1e-9
    z0 = np.maximum(z0, lo + 1e-12)
    res = least_squares(
        residuals, z0, jac_sparsity=sparsity, bounds=(lo, np.inf), x_scale="jac", method="trf"
    )
    n_res = int(np.count_nonzero(seg.w_theta) + np.count_nonzero(seg.w_omega))
    dof = max(1, n_res - z0.size)
    s2 = float(2.0 * res.cost / dof)
    cluster = np.tile(np.repeat(np.arange(n_s), n_l), 2)  # the residual rows' segments (both channels)
    # the segment jackknife, scaled so that report's +-1.96 sd is Student's t with n_s - 1 dof
    cov = cluster_jackknife(res.jac, res.fun, cluster, n_g) * student_scale(n_s)
    jac = sparse.csr_matrix(res.jac)
    cov_iid = s2 * np.linalg.pinv((jac.T @ jac).toarray())[:n_g, :n_g]
    p, th0, om0 = unpack(res.x)
    th, om = simulate(p, seg, th0, om0)
    m_th, m_om = seg.w_theta > 0, seg.w_omega > 0
    rms_th = float(np.sqrt(np.mean((th - seg.theta)[m_th] ** 2)))
    rms_om = float(np.sqrt(np.mean((om - seg.omega)[m_om] ** 2)))
    return ModelFit(p, free, cov, rms_th, rms_om, s2, n_res, seg, th0.copy(), om0.copy(), cov_iid)


@dataclass(frozen=True, slots=True)
class Stiction:
    """The breakaway (static friction) torque [N m]: the largest friction any bisection step showed, with
    half the torque step of the bisection's last bracket as its resolution; NaN if nothing moved."""

    value: float
    half_width: float


def stiction(steps: Sequence[BreakawayStep], p: dict[str, float]) -> Stiction:
    """Per step, the friction torque at its end, where the joint is at rest or creeping quasi-statically
    (the driven bridge's damping a k_e makes it overdamped): a d V - m g l sin(theta_end - mount) toward
    the duty, minus (a k_e + b) times the speed there (the back-EMF brakes a creeping joint too). Stuck
    steps met at most the static friction, moving ones the friction at their small speed: the largest is
    the best estimate of the peak."""
    if not any(s.moved for s in steps):
        return Stiction(math.nan, math.nan)
    damping = p["a"] * p["k_e"] + p["b"]
    best, res = -math.inf, math.inf
    duties = sorted(abs(s.duty) for s in steps)
    for s in steps:
        sign = math.copysign(1.0, s.duty)
        push = sign * (p["a"] * s.duty * s.voltage - p["mgl"] * math.sin(s.theta_end - p["mount"]))
        best = max(best, push - damping * max(s.speed_end, 0.0))
    for lo, hi in itertools.pairwise(duties):
        if hi > lo:
            res = min(res, hi - lo)
    volts = steps[0].voltage
    return Stiction(best, 0.5 * p["a"] * volts * (res if math.isfinite(res) else duties[0]))
