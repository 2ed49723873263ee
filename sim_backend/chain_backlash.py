"""Backlash in a URDF chain: each joint with play is two bodies, as the single joint (sim_backend.physics).

For joint k with play b_k > 0 the gear side is the reflected rotor J_m,k = rotor_inertia_k gear_ratio_k^2
(moved out of the link side's mass matrix: pinocchio's armature of that joint is 0), driven by the motor
and the gear friction, and the link side is the URDF body, driven across the play by the contact torque
tau_c,k of `sim_backend.stepper.contact_torque` (zero for |gear_k - q_k| < b_k / 2, a stiff damped spring
gear_stiffness, gear_damping beyond it that only pushes):

    (B(q) + diag(J_m,rigid)) q'' + C(q, q') q' + g(q) = tau,  tau_k = tau_c,k (play), tau_m,k - tau_f,k(q_k')
    J_m,k gear_k''                                    = tau_m,k - tau_f,k(gear_k') - tau_c,k   (play)

tau_m,k = k_t (d_k V_k - k_e gear_k') / R: the back-EMF, and so the current, follow the gear (motor) side's
speed; the friction of a joint with play acts on its gear side (its smoothed Coulomb-Stribeck level plus
viscous, as the rigid chain's). Present Position and Present Velocity are the link's (the encoder reads the
output shaft, as on the MX-28 and the X series). A joint held on its rest (rest_until_armed) keeps link and
gear still.

Integration: RK4 on (q, q', gear, gear') with the duties held, each grid step in `substeps` equal RK4 steps,
so that each keeps the single joint's bound on the contact, step * (c + sqrt(k)) * (1 / mu) <= 1.4
(`PhysicsParams`; mu the two sides' reduced inertia). In a chain the link side's inertia at joint k depends
on the pose and on the other joints (the articulated inertia 1 / (B^-1)_kk); with several contacts at once
the bound taken is the sum over the joints with play, the trace of diag(c) A and diag(k) A with
A = B^-1 + diag(1 / J_m) (A_kk = (B^-1)_kk + 1 / J_m,k, its largest over poses sampled within the URDF's
joint limits), which is no less than the largest eigenvalue of the contacts' linearization.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from sim_backend.stepper import Coefficients

__all__ = ["BacklashRun", "contact_substeps"]

_MAX_STEP_STIFFNESS = 1.4  # as sim_backend.plant: half RK4's real-axis stability limit
_POSES = 256  # poses sampled for the link side's largest inverse inertia


def contact_substeps(model: Any, play: Sequence[bool], coefs: Sequence[Coefficients], h: float) -> int:
    """RK4 steps per grid step of `h` for the contacts of the joints with play (module docstring); `model`
    carries the rigid joints' armature (0 on the joints with play), coefs[k].inv_jm is 1 / J_m,k."""
    idx = [k for k, p in enumerate(play) if p]
    if not idx:
        return 1
    import pinocchio as pin

    data = model.createData()
    lo = np.maximum(np.asarray(model.lowerPositionLimit, dtype=float), -math.pi)
    hi = np.minimum(np.asarray(model.upperPositionLimit, dtype=float), math.pi)
    hi = np.maximum(hi, lo)
    poses = np.random.default_rng(0).uniform(lo, hi, size=(_POSES, model.nq))
    worst = np.zeros(model.nq)
    for q in (*poses, lo, hi, 0.5 * (lo + hi)):
        worst = np.maximum(worst, np.diag(pin.computeMinverse(model, data, q)))
    inv_mu = [float(worst[k]) + coefs[k].inv_jm for k in idx]
    damping = sum(coefs[k].cg * a for k, a in zip(idx, inv_mu, strict=True))
    stiffness = sum(coefs[k].kg * a for k, a in zip(idx, inv_mu, strict=True))
    bound = h * (damping + math.sqrt(stiffness))
    return max(1, math.ceil(bound / _MAX_STEP_STIFFNESS))


class BacklashRun:
    """ChainPlant's dynamics with play on some joint (module docstring), on the plant's own coefficients."""

    n: int
    held: list[bool]
    model: Any
    data: Any
    play_joints: list[int]
    substeps: int
    _pin: Any
    _coef: list[Coefficients]
    _kt: np.ndarray
    _ke: np.ndarray
    _inv_r: np.ndarray
    _r: np.ndarray
    _kb: np.ndarray
    _visc: np.ndarray
    _fc: np.ndarray
    _fs: np.ndarray
    _inv_eps: np.ndarray
    _inv_vs: np.ndarray
    _v: np.ndarray
    _t_amb: np.ndarray
    _r_th: np.ndarray

    def _reduced(self, free: list[int], q: list[float]) -> tuple[Any, Any]:
        """The model with the held joints locked: ChainPlant's."""
        raise NotImplementedError

    def _drive_terms(self, d: list[float | None], drv: list[bool]) -> tuple[tuple, tuple]:
        """Per joint, as lists for the float loops: (k_t d V / R, the back-EMF slope while driven plus the
        viscous friction, k_e, 1 / R, the bridge voltage d V) and the friction's (Coulomb, Stribeck
        excess, 1 / smoothing speed, 1 / Stribeck speed): the rigid and the split integrators' set-up."""
        rng = range(self.n)
        dv = [0.0 if dj is None else dj * v for dj, v in zip(d, self._v.tolist(), strict=True)]
        kt, inv_r, ke = self._kt.tolist(), self._inv_r.tolist(), self._ke.tolist()
        u = [kt[j] * inv_r[j] * dv[j] for j in rng]
        b = [(self._kb[j] if drv[j] else 0.0) + self._visc[j] for j in rng]
        friction = tuple(a.tolist() for a in (self._fc, self._fs, self._inv_eps, self._inv_vs))
        return (u, b, ke, inv_r, dv), friction

    def _run_backlash(self, x: tuple, n: int, h: float, decay: np.ndarray, d: list[float | None]) -> tuple:
        """n grid steps of (q, q', temperature, gear, gear') with the duties d held (ChainPlant._run's, with
        the joints with play split in two, module docstring); each grid step's thermal update is exact at the
        step's starting current, which follows the motor side's speed."""
        rng = range(self.n)
        q, w, temp, tg, wg = (a.tolist() for a in x)
        drv = [dj is not None for dj in d]
        held = self.held = [hj and not dr for hj, dr in zip(self.held, drv, strict=True)]  # a duty frees it
        dec = decay.tolist()
        t_amb = self._t_amb.tolist()
        if all(held):  # still on its stand: no motion, every winding cold (bridges open)
            for _ in range(n):
                temp = [temp[j] * dec[j] + (1.0 - dec[j]) * t_amb[j] for j in rng]
            return x[0], np.zeros(self.n), np.array(temp), x[3], np.zeros(self.n)
        (u, b, ke, inv_r, dv), (fc, fs, inv_eps, inv_vs) = self._drive_terms(d, drv)
        stribeck = any(fs)
        play = self.play_joints  # the joints with play
        gear = [j in play for j in rng]
        moving = [j for j in play if not held[j]]  # their gear sides that turn (a held joint's stays still)
        rigid = [j for j in rng if not gear[j]]
        coefs = self._coef
        hb = [c.hb for c in coefs]
        inv_jm = [c.inv_jm for c in coefs]
        aba, array, tanh, exp = self._pin.aba, np.array, math.tanh, math.exp
        free = None if not any(held) else [j for j in rng if not held[j]]
        model, data = (self.model, self.data) if free is None else self._reduced(free, q)
        c0 = [(1.0 - dec[j]) * t_amb[j] for j in rng]
        c1 = [(1.0 - dec[j]) * self._r_th[j] * self._r[j] for j in rng]

        # per moving gear side, its constants in one tuple: the 4-joint OMX asks `acc` 40 000 times per
        # emulated second, and the attribute look-ups and the contact's call were a third of its cost
        gears = [
            (j, hb[j], coefs[j].kg, coefs[j].cg, inv_jm[j], u[j], b[j], fc[j], fs[j], inv_vs[j], inv_eps[j])
            for j in moving
        ]
        n_j = self.n

        def acc(q: list[float], w: list[float], tg: list[float], wg: list[float]) -> tuple[list, list]:
            tau = [0.0] * n_j
            ag = [0.0] * n_j
            for j in rigid:  # the friction on each motor side: the joint itself, or its gear (play)
                v = w[j]
                level = fc[j] + fs[j] * exp(-((v * inv_vs[j]) ** 2)) if stribeck else fc[j]
                tau[j] = u[j] - b[j] * v - level * tanh(v * inv_eps[j])
            for j, hb_j, kg, cg, inv_jm_j, u_j, b_j, fc_j, fs_j, inv_vs_j, inv_eps_j in gears:
                gap = tg[j] - q[j]
                v = wg[j]
                # stepper.contact_torque, inlined: 0 in the gap, beyond it a spring-damper that only pushes
                if gap > hb_j:
                    tc = kg * (gap - hb_j) + cg * (v - w[j])
                    if tc < 0.0:
                        tc = 0.0
                elif gap < -hb_j:
                    tc = kg * (gap + hb_j) + cg * (v - w[j])
                    if tc > 0.0:
                        tc = 0.0
                else:
                    tc = 0.0
                level = fc_j + fs_j * exp(-((v * inv_vs_j) ** 2)) if stribeck else fc_j
                tau[j] = tc
                ag[j] = (u_j - b_j * v - level * tanh(v * inv_eps_j) - tc) * inv_jm_j
            if free is None:
                return aba(model, data, array(q), array(w), array(tau)).tolist(), ag
            a = [0.0] * n_j  # the held joints: q' = q'' = 0
            af = aba(model, data, array([q[j] for j in free]), array([w[j] for j in free]),
                     array([tau[j] for j in free]))  # fmt: skip
            for j, aj in zip(free, af.tolist(), strict=True):
                a[j] = aj
            return a, ag

        sub = self.substeps
        hs = h / sub
        for _ in range(n):
            for j in rng:  # the copper loss at the step's start: the current follows the motor side
                if drv[j]:
                    i = (dv[j] - ke[j] * (wg[j] if gear[j] else w[j])) * inv_r[j]
                    temp[j] = temp[j] * dec[j] + c0[j] + c1[j] * i * i
                else:
                    temp[j] = temp[j] * dec[j] + c0[j]
            for _ in range(sub):
                q, w, tg, wg = _rk4(acc, q, w, tg, wg, hs)
        for j in rigid:  # a rigid joint's gear is its link
            tg[j], wg[j] = q[j], w[j]
        return np.array(q), np.array(w), np.array(temp), np.array(tg), np.array(wg)


def _rk4(acc: Any, q: list[float], w: list[float], tg: list[float], wg: list[float], h: float) -> tuple:
    """One classical RK4 step of (q, q', gear, gear') with acc(q, q', gear, gear') -> (q'', gear'')."""
    rng = range(len(q))
    hh, h6 = 0.5 * h, h / 6.0
    a1, g1 = acc(q, w, tg, wg)
    w2 = [w[j] + hh * a1[j] for j in rng]
    v2 = [wg[j] + hh * g1[j] for j in rng]
    a2, g2 = acc([q[j] + hh * w[j] for j in rng], w2, [tg[j] + hh * wg[j] for j in rng], v2)
    w3 = [w[j] + hh * a2[j] for j in rng]
    v3 = [wg[j] + hh * g2[j] for j in rng]
    a3, g3 = acc([q[j] + hh * w2[j] for j in rng], w3, [tg[j] + hh * v2[j] for j in rng], v3)
    w4 = [w[j] + h * a3[j] for j in rng]
    v4 = [wg[j] + h * g3[j] for j in rng]
    a4, g4 = acc([q[j] + h * w3[j] for j in rng], w4, [tg[j] + h * v3[j] for j in rng], v4)
    return (
        [q[j] + h6 * (w[j] + 2.0 * w2[j] + 2.0 * w3[j] + w4[j]) for j in rng],
        [w[j] + h6 * (a1[j] + 2.0 * a2[j] + 2.0 * a3[j] + a4[j]) for j in rng],
        [tg[j] + h6 * (wg[j] + 2.0 * v2[j] + 2.0 * v3[j] + v4[j]) for j in rng],
        [wg[j] + h6 * (g1[j] + 2.0 * g2[j] + 2.0 * g3[j] + g4[j]) for j in rng],
    )
