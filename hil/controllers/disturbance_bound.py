"""The bound M on the slope of the matched disturbance rho of Theorem 3.3 for a planned pendulum move.

The controller computes tau = J v + b dq + m g l sin q + tau_f(dq_ref) (paper (27) with the friction
feed-forward, hil.models.pendulum) and the driver turns tau into a duty with its motor model (k_t, k_e, R:
duty V = tau R / k_t + k_e dq). A true motor k_t', k_e', R' then gives the torque

    tau' = alpha tau + beta dq,   alpha = k_t' R / (k_t R'),   beta = k_t' (k_e - k_e') / R',

and the true pendulum J' ddq = tau' - b' dq - m' g l sin q - tau_f'(dq). With the law's output u the chain
is ddq = u + rho (paper (13)); on the planned motion (s = 0: q, dq, ddq those of the reference) that gives

    rho = [(alpha J - J') ddq + (alpha (b + b_f) + beta - b' - b_f') dq + (alpha G - G') sin q
           + alpha c sign(dq) - c' sign(dq)] / (alpha J),                     G = m g l,

    rho' = [(alpha J - J') dddq + (alpha (b + b_f) + beta - b' - b_f') ddq + (alpha G - G') cos q dq]
           / (alpha J).

Per time, rho' is affine in each of 1/k_t', R', k_e', m', k', b_f' separately (multi-affine), so its
extremes over a box of parameters lie at the box's corners: `slope_bound` evaluates all 2^6 corners on a
time grid of the reference. Assumptions (docs/gains.md): the bound is taken on the planned motion (the
reaching phase off it is not covered); the Coulomb mismatch (c' vs c) steps rho wherever dq_ref changes
sign (at t_i and t_f of a rest-to-rest move) and has no bounded slope there: it is reported separately as
`coulomb_step`; length, gravity and rotor inertia are taken as known unless given an uncertainty.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import NDArray

from hil.laws.tbg import TBG
from hil.models.pendulum import PendulumParams

FloatArray = NDArray[np.float64]

CORNER_NAMES = ("k_t", "k_e", "R", "mass", "damping", "viscous", "rotor_inertia")
"""The parameters whose corners `slope_bound` enumerates (the Coulomb level enters only `coulomb_step`)."""


@dataclass(frozen=True, slots=True)
class MotorNominal:
    """The driver's motor model at the joint: k_t [N m/A], k_e [V s/rad], R [ohm], gear friction c [N m]
    and b_f [N m s/rad] (the config's [motor])."""

    k_t: float = 1.79
    k_e: float = 2.08
    R: float = 8.6
    coulomb: float = 0.03
    viscous: float = 0.005


@dataclass(frozen=True, slots=True)
class Uncertainty:
    """The true plant's +- fraction around the model, per parameter (0.12 = +-12 %). Defaults: the corners
    of tools/motor_grid.py (motor +-12 %, friction +-15 %, bob mass and drag +-20 %)."""

    k_t: float = 0.12
    k_e: float = 0.12
    R: float = 0.12
    coulomb: float = 0.15
    viscous: float = 0.15
    mass: float = 0.20
    damping: float = 0.20
    rotor_inertia: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            x = getattr(self, f.name)
            if not 0.0 <= x < 1.0:
                raise ValueError(f"uncertainty {f.name} = {x!r}: give a fraction 0 <= x < 1 (0.12 = +-12 %)")


@dataclass(frozen=True, slots=True)
class SlopeBound:
    """M = max |rho'| over the move and the corners; where (t [s] from t_i) and at which corner (the sign
    of each parameter's deviation, in `Uncertainty`'s field order); the Coulomb step of rho."""

    M: float
    t_at: float
    corner: tuple[int, ...]
    coulomb_step: float
    samples: int


def reference_derivatives(tbg: TBG, e_i: FloatArray, t: FloatArray) -> FloatArray:
    """q - theta_d, dq, ddq and dddq of the planned reference H(t) e_i (n = 2), shape (4, len(t)):
    the TBG's derivatives 0..2 and the jerk from its polynomial, differentiated once more."""
    P0, P1 = tbg.profile(e_i)  # rows: derivatives 0..n in t, ascending powers of s
    s = (np.asarray(t, dtype=float) - tbg.t_i) / tbg.tau_s
    m = np.arange(P0.shape[-1], dtype=float)
    jerk0 = (P0[-1, 1:] * m[1:]) / tbg.tau_s  # d/dt of the last row, in powers s^0..s^(S-1)
    jerk1 = (P1[-1, 1:] * m[1:]) / tbg.tau_s
    first = s <= 0.5
    out = np.empty((4, s.size))
    for j in range(3):
        out[j] = np.where(first, np.polyval(P0[j][::-1], s), np.polyval(P1[j][::-1], s - 1.0))
    out[3] = np.where(first, np.polyval(jerk0[::-1], s), np.polyval(jerk1[::-1], s - 1.0))
    return out


def slope_bound(
    model: PendulumParams,
    motor: MotorNominal,
    unc: Uncertainty,
    tbg: TBG,
    e_i: FloatArray,
    theta_d: float,
    samples: int = 2001,
) -> SlopeBound:
    """M for the move from e_i to theta_d along `tbg` (module docstring), at every corner of `unc`."""
    t = np.linspace(tbg.t_i, tbg.t_f, samples)
    e, dq, ddq, dddq = reference_derivatives(tbg, np.asarray(e_i, dtype=float), t)
    q = theta_d + e
    J, b, G, bf = model.inertia, model.viscous, model.gravity_torque, motor.viscous
    best: tuple[float, float, tuple[int, ...]] = (-1.0, 0.0, ())
    for signs in itertools.product((1, -1), repeat=len(CORNER_NAMES)):
        d = {n: 1.0 + sg * getattr(unc, n) for sg, n in zip(signs, CORNER_NAMES, strict=True)}
        kt, ke, R = motor.k_t * d["k_t"], motor.k_e * d["k_e"], motor.R * d["R"]
        alpha = kt * motor.R / (motor.k_t * R)
        beta = kt * (motor.k_e - ke) / R
        m_t = model.mass * d["mass"]
        J_t = m_t * model.length**2 + model.rotor_inertia * d["rotor_inertia"]
        G_t = m_t * model.gravity * model.length
        b_t = model.viscous * d["damping"] + bf * d["viscous"]
        slope = (alpha * J - J_t) * dddq + (alpha * (b + bf) + beta - b_t) * ddq
        slope = (slope + (alpha * G - G_t) * np.cos(q) * dq) / (alpha * J)
        k = int(np.argmax(np.abs(slope)))
        if abs(slope[k]) > best[0]:
            best = (float(abs(slope[k])), float(t[k] - tbg.t_i), signs)
    # rho's step where dq_ref changes sign: 2 |alpha c - c'| / (alpha J), worst over the corners
    alphas = [(1 + a * unc.k_t) / (1 + r * unc.R) for a in (1, -1) for r in (1, -1)]
    c, dc = motor.coulomb, unc.coulomb
    step = max(2.0 * abs(a * c - c * (1 + sc * dc)) / (a * model.inertia) for a in alphas for sc in (1, -1))
    return SlopeBound(best[0], best[1], best[2], step, samples)
