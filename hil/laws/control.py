"""Control laws on the error e of the integrator chain (1): Lemma 3.1, Theorem 3.2, Theorem 3.3.

Every law has `step(t, e) -> u` on arrays of shape (..., n) (one system at 1 kHz, or a batch of
thousands offline) and `reset()`. Stateful laws (the super-twisting integral v) keep their state in the
object; the integration step is dt = t - t_prev (0 on the first call). For t >= t_f the reference
H(t) e_i and the feed-forward K_t(t) e_i are zero (19), so every law regulates the origin there.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hil.laws.tbg import TBG

FloatArray = NDArray[np.float64]


class Law(Protocol):
    """u = step(t, e); e has shape (..., n), u shape (...). The one law interface (hil.laws.registry
    builds them; the run-time role that uses one is hil.controllers.base.Controller)."""

    def step(self, t: float, e: FloatArray) -> FloatArray: ...


class StatefulLaw(Law, Protocol):
    """A law with state (an integral, a warm start) that `reset()` clears: the baselines, the TBG laws."""

    def reset(self) -> None: ...


def chain_matrices(n: int) -> tuple[FloatArray, FloatArray]:
    """A and B of the integrator chain in the state-space form (2)."""
    A = np.eye(n, k=1)
    B = np.zeros((n, 1))
    B[-1, 0] = 1.0
    return A, B


def closed_loop_poles(K: ArrayLike) -> FloatArray:
    """Eigenvalues of A - B K for the chain of order len(K)."""
    K = np.atleast_1d(np.asarray(K, dtype=float))
    A, B = chain_matrices(K.size)
    return np.linalg.eigvals(A - B @ K[None, :])


def check_hurwitz(K: ArrayLike, name: str = "K_f") -> FloatArray:
    """Return K as an array if A - B K is Hurwitz (all eigenvalues with negative real part), else raise
    ValueError naming the gains, the offending eigenvalues and the fix."""
    K = np.atleast_1d(np.asarray(K, dtype=float))
    if K.size == 0:
        return K
    if not np.all(np.isfinite(K)):
        raise ValueError(f"{name} = {K.tolist()}: gains must be finite numbers")
    poles = closed_loop_poles(K)
    if np.max(poles.real) >= 0:
        raise ValueError(
            f"{name} = {K.tolist()} is not stabilizing: A - B {name} has eigenvalues "
            f"{np.round(poles, 4).tolist()}; for the chain all gains must be > 0 and the characteristic "
            f"polynomial s^n + {name}[n-1] s^(n-1) + ... + {name}[0] Hurwitz "
            f"(use gains_from_poles, e.g. poles [-1, -2] give [2, 3])"
        )
    return K


def gains_from_poles(poles: ArrayLike) -> FloatArray:
    """K with eig(A - B K) = poles for the chain of order len(poles): the characteristic polynomial
    s^n + a_{n-1} s^(n-1) + ... + a_0 gives K = [a_0, ..., a_{n-1}]. Complex poles need their conjugates."""
    p = np.atleast_1d(np.asarray(poles, dtype=complex))
    if p.size == 0:  # a chain of order 0 (Theorem 3.3's K_fr for n = 1)
        return np.zeros(0)
    coeffs = np.poly(p)  # [1, a_{n-1}, ..., a_0]
    if np.abs(coeffs.imag).max() > 1e-9 * max(1.0, np.abs(coeffs).max()):
        raise ValueError(f"poles {p.tolist()}: complex poles must come with their conjugates")
    return check_hurwitz(coeffs.real[1:][::-1].copy(), "K from poles")


@dataclass(frozen=True)
class Sampling:
    """How a discrete-time controller meets the plant, for the TBG laws' reference.

    The continuous laws sampled naively (u_k from K_t(t_k) e_i, H(t_k) e_i) lose O(dt ||e_i||): every
    step's defect scales with the initial condition, so a large e_i misses t_f by more than the
    tolerance. Evaluating each row of the reference where the discrete plant needs it removes the
    first-order term:

    - "zoh" (a digital controller, u held over [t_k, t_k + dt]; the hardware): the feed-forward at
      mid-step, K_t(t_k + dt/2) e_i, whose hold has the mean of the continuous input to O(dt^2);
    - "euler" (the forward-Euler chain e_{k+1} = e_k + dt (A e_k + B u_k), the paper's simulations):
      component j of H e_i at t_k + (j-1) dt/2 and the feed-forward at t_k + n dt/2. Euler's left sums
      then reproduce the TBG to O(dt^2), and the shifted reference is exactly 0 from t_f on.
    """

    dt: float
    plant: str = "zoh"

    def __post_init__(self) -> None:
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"sampling dt = {self.dt!r}: the sample time must be > 0 [s]")
        if self.plant not in ("zoh", "euler"):
            raise ValueError(f"sampling plant = {self.plant!r}: use 'zoh' or 'euler'")

    def shifts(self, n: int) -> FloatArray:
        """Time offset of each reference row (derivatives 0..n of the TBG)."""
        if self.plant == "euler":
            return np.arange(n + 1) * (self.dt / 2)
        out = np.zeros(n + 1)
        out[n] = self.dt / 2
        return out


class _Reference:
    """Precomputed H(t) e_i and K_t(t) e_i for a fixed e_i (shape (n,) or (B, n)).

    One evaluation is a (n+1, S+1) table times the powers of s: no per-step polynomial algebra, which
    keeps a 1 kHz step of Theorem 3.2 at a few microseconds. With a `Sampling`, row j is evaluated at
    t + shift_j instead (see `Sampling`)."""

    def __init__(self, tbg: TBG, e_i: ArrayLike, sampling: Sampling | None = None) -> None:
        self.tbg = tbg
        self.e_i = np.asarray(e_i, dtype=float)
        if self.e_i.shape[-1] != tbg.n:
            raise ValueError(
                f"e_i has {self.e_i.shape[-1]} entries per system, the TBG has order n = {tbg.n}"
            )
        self._P0, self._P1 = tbg.profile(self.e_i)  # (..., n+1, S+1) each
        self._m = np.arange(tbg.degree + 1, dtype=float)
        self._zero = np.zeros((*self.e_i.shape[:-1], tbg.n + 1))
        self.sampling = sampling
        self._shifts = None if sampling is None else sampling.shifts(tbg.n)

    def __call__(self, t: float) -> FloatArray:
        """[e_ref (n entries), u_ff] stacked on the last axis: shape (..., n+1)."""
        if self._shifts is None:
            return self._at(t)
        if self.sampling is not None and self.sampling.plant == "zoh":
            # two plain evaluations beat one per-row evaluation at 1 kHz
            r = self._at(t).copy()
            r[..., -1] = self._at(t + self._shifts[-1])[..., -1]
            return r
        return self._shifted(t)

    def _at(self, t: float) -> FloatArray:
        tbg = self.tbg
        if t >= tbg.t_f:
            return self._zero
        s = (t - tbg.t_i) / tbg.tau_s
        if s <= 0.5:
            return self._P0 @ (max(s, 0.0) ** self._m)
        return self._P1 @ ((s - 1.0) ** self._m)

    def _shifted(self, t: float) -> FloatArray:
        tbg = self.tbg
        ts = t + self._shifts
        if ts[0] >= tbg.t_f:
            return self._zero
        s = (ts - tbg.t_i) / tbg.tau_s  # one normalized time per row
        v0 = np.einsum("...jm,jm->...j", self._P0, np.maximum(s, 0.0)[:, None] ** self._m)
        v1 = np.einsum("...jm,jm->...j", self._P1, (s - 1.0)[:, None] ** self._m)
        return np.where(ts >= tbg.t_f, 0.0, np.where(s <= 0.5, v0, v1))


class _TrackingLaw:
    """What Theorems 3.2 and 3.3 share: the TBG reference H(t) e_i and feed-forward K_t(t) e_i."""

    def __init__(self, tbg: TBG, e_i: ArrayLike, sampling: Sampling | None = None) -> None:
        self.tbg = tbg
        self._ref = _Reference(tbg, e_i, sampling)

    @property
    def t_f(self) -> float:
        return self.tbg.t_f

    def reference(self, t: float) -> tuple[FloatArray, FloatArray]:
        """(H(t) e_i, K_t(t) e_i), rows shifted as the law's `Sampling` says."""
        r = self._ref(t)
        return r[..., :-1], r[..., -1]


class TBGLinear(_TrackingLaw):
    """Theorem 3.2, (10): u = K_t(t) e_i - K_f (e - H(t) e_i).

    The tracking error eps = e - H e_i obeys eps' = (A - B K_f) eps (11), so K_f must make A - B K_f
    Hurwitz (checked here). For t >= t_f the law is u = -K_f e. e_i may be a batch (B, n). `sampling`
    (optional) evaluates the reference where a discrete-time plant needs it (see `Sampling`).

    Integral action (`k_i` > 0, off by default: the paper's (10)): u = (10) - z, z' = k_i eps_1. The
    integral is one more integrator in front of the chain (2), so (11) becomes the chain of order n + 1
    with the gains [k_i, K_f]: they must be Hurwitz together (checked; for n = 2, K_f[1] K_f[0] > k_i).
    z absorbs a slowly varying matched disturbance rho (15) (a bob mass or k_t error in the computed
    torque) that (10) leaves as a tracking error rho / K_f[0]. It is frozen (kept, not integrated) once
    t >= t_f and |e_1| < hold_band: inside the play and the encoder's last count an integral only pushes
    the gear across its backlash (the hold of docs/gains.md). A saturated actuator stops z integrating
    outward (`windup`, as the super-twisting law's v).

    Why this law exists: in current mode the gear-load contact of a servo with play is a lightly damped
    mode that a torque source does not damp, and load-side velocity feedback (K_f[n-1], and the
    super-twisting term of (12), whose gain is unbounded at s = 0) excites it; position feedback does not.
    A stiff K_f[0] with a low K_f[1], plus z, tracks robustly there (docs/gains.md, current mode)."""

    def __init__(
        self,
        tbg: TBG,
        K_f: ArrayLike,
        e_i: ArrayLike,
        sampling: Sampling | None = None,
        k_i: float = 0.0,
        hold_band: float = 0.0,
    ) -> None:
        self.K_f = check_hurwitz(K_f, "K_f")
        if self.K_f.size != tbg.n:
            raise ValueError(f"K_f has {self.K_f.size} gains, the TBG has order n = {tbg.n}")
        if not (np.isfinite(k_i) and k_i >= 0):
            raise ValueError(f"k_i = {k_i!r}: the integral gain must be >= 0 [1/s^(n+1)] (0 = off)")
        if k_i > 0:
            self._check_integral(float(k_i))
        if not (np.isfinite(hold_band) and hold_band >= 0):
            raise ValueError(f"hold_band = {hold_band!r}: the hold band must be >= 0 [rad] (0 = off)")
        self.k_i, self.hold_band = float(k_i), float(hold_band)
        super().__init__(tbg, e_i, sampling)
        self.reset()

    def _check_integral(self, k_i: float) -> None:
        """ValueError unless [k_i, K_f] is Hurwitz (the chain of order n + 1), naming the bound for n = 2."""
        poles = closed_loop_poles(np.concatenate(([k_i], self.K_f)))
        if np.max(poles.real) < 0:
            return
        hint = f" (n = 2: k_i < K_f[0] K_f[1] = {self.K_f[0] * self.K_f[1]:g})" if self.K_f.size == 2 else ""
        raise ValueError(
            f"k_i = {k_i:g} with K_f = {self.K_f.tolist()}: the chain with the integral is not stabilizing, "
            f"[k_i, K_f] has closed-loop eigenvalues {np.round(poles, 3).tolist()}; lower k_i{hint} or "
            "raise K_f"
        )

    def step(self, t: float, e: FloatArray) -> FloatArray:
        r = self._ref(t)
        eps = e - r[..., :-1]
        if self.k_i > 0:
            self._integrate(t, e, eps)
        return r[..., -1] - eps @ self.K_f - self.z

    def _integrate(self, t: float, e: FloatArray, eps: FloatArray) -> None:
        """z += k_i eps_1 dt (explicit Euler, dt = t - t_prev), unless frozen in the hold band or wound up."""
        if self._t_prev is not None:
            dz = self.k_i * eps[..., 0] * (t - self._t_prev)
            # -z drives u: while the actuator saturates in direction `windup`, z may not grow against it
            dz = np.where(-np.sign(dz) * self.windup > 0, 0.0, dz)
            if t >= self.tbg.t_f:
                dz = np.where(np.abs(e[..., 0]) < self.hold_band, 0.0, dz)
            self.z = self.z + dz
        self._t_prev = t

    def reset(self) -> None:
        """Clear the integral z (the paper's (10) has no state)."""
        self.z: FloatArray | float = 0.0
        self._t_prev: float | None = None
        self.windup: FloatArray | float = 0.0


class TBGSuperTwisting(_TrackingLaw):
    """Theorem 3.3, (12): the super-twisting law on the sliding variable s = [K_fr, 1] eps:

        u = K_t(t) e_i - K_fr eps_{2:n} - k1 |s|^(1/2) sign(s) + v,   v' = -k2 sign(s),

    with eps = e - H(t) e_i. The reduced chain (16), eps_{n-1}' = -K_fr eps_{1:n-1}, must be Hurwitz
    (checked). For n = 1, K_fr is empty and s = eps. v is integrated by explicit Euler with
    dt = t - t_prev, from v = 0 (`reset`). Robust to a matched disturbance rho with bounded derivative
    for suitable k1, k2 (see the paper's (15) and its reference [19]; `hil.laws.gains` sizes them).

    Gains scheduled with the reference's demand (`floor` < 1): k2 sigma(t) and k1 sqrt(sigma(t)), with
    sigma(t) = max(floor, (|de_2,ref| / max |de_2,ref| + |u_ff| / max |u_ff|) / 2) over the planned move
    (sigma = floor from t_f on). The matched disturbance of a model error grows with the reference's speed
    and acceleration, and Levant's condition (hil.laws.gains) is homogeneous of degree one in (k1^2, k2, M):
    gains meeting it for the move's bound M meet it for sigma M, so the law keeps its margin where the
    demand is high and stops driving the integral at full rate into backlash and static friction where
    the reference comes to rest. The floor bounds what remains at rest (back-EMF and friction errors).

    The hold (`hold_band` > 0, `K_hold`): past t_f the reference is 0 and (15) keeps switching sign(s)
    at the sample rate; against backlash and static friction its integral v then pumps a limit cycle
    (the hold hunts). Once |e_1| < hold_band and |s| < S_0 hold_band (S_0 = K_fr[0], 1 for n = 1: the
    surface's own speed scale), the law hands over to Theorem 3.2's regulation u = v - K_hold e with
    v = 0: what v estimated in the move (errors of the back-EMF, inertia and viscous terms, all in
    proportion to the speed and acceleration) is gone at rest, and no integral acts in the band. The
    band is sized from what the sensor cannot resolve (half the backlash plus one encoder count): inside
    it static friction holds the joint and any further correction only pushes the gear across its play.
    A static model error (the gravity term off the upright target) is then held by K_hold's stiffness.
    The super-twisting law resumes, from v = 0, once |e_1| exceeds 2 hold_band (hysteresis: no toggling
    at the edge)."""

    def __init__(
        self,
        tbg: TBG,
        k1: float,
        k2: float,
        K_fr: ArrayLike,
        e_i: ArrayLike,
        sampling: Sampling | None = None,
        hold_band: float = 0.0,
        K_hold: ArrayLike | None = None,
        floor: float = 1.0,
    ) -> None:
        if not (k1 > 0 and k2 > 0):
            raise ValueError(f"k1 = {k1!r}, k2 = {k2!r}: the super-twisting gains must both be > 0")
        K_fr = np.atleast_1d(np.asarray(K_fr, dtype=float))
        if K_fr.size != tbg.n - 1:
            raise ValueError(
                f"K_fr has {K_fr.size} gains; for order n = {tbg.n} it needs n - 1 = {tbg.n - 1}"
            )
        self.K_fr = check_hurwitz(K_fr, "K_fr")
        self.k1, self.k2 = float(k1), float(k2)
        super().__init__(tbg, e_i, sampling)
        self._S = np.append(self.K_fr, 1.0)  # s = [K_fr, 1] eps
        if not (np.isfinite(hold_band) and hold_band >= 0):
            raise ValueError(f"hold_band = {hold_band!r}: the hold band must be >= 0 [rad] (0 = off)")
        self.hold_band = float(hold_band)
        if self.hold_band > 0:
            if K_hold is None:
                raise ValueError("hold_band > 0 needs K_hold, the gains of the hold's Theorem 3.2 regulation")
            self.K_hold = check_hurwitz(K_hold, "K_hold")
            if self.K_hold.size != tbg.n:
                raise ValueError(f"K_hold has {self.K_hold.size} gains, the TBG has order n = {tbg.n}")
        self._s_band = self.hold_band * float(self._S[0])
        if not 0.0 < floor <= 1.0:
            raise ValueError(f"floor = {floor!r}: the gain schedule's floor must be in (0, 1] (1 = off)")
        self.floor = float(floor)
        self._demand_scale = self._peak_demand(tbg, np.asarray(e_i, dtype=float)) if floor < 1.0 else None
        self.reset()

    @staticmethod
    def _peak_demand(tbg: TBG, e_i: FloatArray) -> tuple[FloatArray, FloatArray]:
        """max |e_n,ref| and max |u_ff| over the move (one vectorized evaluation, at segment start)."""
        ref, u_ff = tbg.reference(np.linspace(tbg.t_i, tbg.t_f, 513), e_i)
        tiny = np.finfo(float).tiny
        return np.maximum(np.abs(ref[..., -1]).max(axis=0), tiny), np.maximum(np.abs(u_ff).max(axis=0), tiny)

    def schedule(self, r: FloatArray) -> FloatArray | float:
        """sigma(t) from the reference row r = [H(t) e_i, K_t(t) e_i] (1 when the schedule is off)."""
        if self._demand_scale is None:
            return 1.0
        d_n, d_u = self._demand_scale
        return np.maximum(self.floor, 0.5 * (np.abs(r[..., -2]) / d_n + np.abs(r[..., -1]) / d_u))

    def reset(self) -> None:
        self.v: FloatArray | float = 0.0
        self._s_prev: FloatArray | float = 0.0
        self._t_prev: float | None = None
        self.windup: FloatArray | float = 0.0  # sign of a saturated output (anti-windup), 0: not saturated
        self._sigma: FloatArray | float = 1.0
        self.held: FloatArray | bool = False  # inside the hold band (see the class docstring)

    def step(self, t: float, e: FloatArray) -> FloatArray:
        if self._t_prev is not None:
            dv = -self.k2 * self._sigma * np.sign(self._s_prev) * (t - self._t_prev)
            # Anti-windup (conditional integration): while the actuator saturates in direction `windup`,
            # v may only move back toward the unsaturated range, never further into saturation.
            dv = np.where(np.sign(dv) * self.windup > 0, 0.0, dv)
            self.v = self.v + (np.where(self.held, 0.0, dv) if self.hold_band > 0 else dv)
        self._t_prev = t
        r = self._ref(t)
        eps = e - r[..., :-1]
        s = eps @ self._S
        self._s_prev = s
        self._sigma = self.schedule(r)
        k1 = self.k1 * np.sqrt(self._sigma) if self._demand_scale is not None else self.k1
        u = r[..., -1] - eps[..., 1:] @ self.K_fr - k1 * np.sqrt(np.abs(s)) * np.sign(s) + self.v
        if self.hold_band > 0 and t >= self.tbg.t_f:
            return self._hold(e, s, u)
        return u

    def _hold(self, e: FloatArray, s: FloatArray, u: FloatArray) -> FloatArray:
        """Past t_f: enter, keep or leave the hold band; inside it u = -K_hold e (v = 0, frozen)."""
        a = np.abs(e[..., 0])
        enter = (a < self.hold_band) & (np.abs(s) < self._s_band)
        self.held = enter | (self.held & (a <= 2.0 * self.hold_band))
        self.v = np.where(self.held, 0.0, self.v)
        return np.where(self.held, -(e @ self.K_hold), u)


class TBGLemma:
    """Lemma 3.1, (7): u = K(t) e with K(t) = K_t(t) H(t)^-1 (pure TBG feedback, no tracking gain).

    Fragile: H(t) -> 0 as t -> t_f (H(t_f) = 0 by (5)), so K(t) grows without bound and any error is
    amplified. This implementation switches to the regulation u = -K_f e once cond(H) exceeds `max_cond`
    or t >= t_f, and also wherever H is singular inside the interval (possible for Prop. 3.5 TBGs)."""

    def __init__(self, tbg: TBG, K_f: ArrayLike, max_cond: float = 1e6) -> None:
        self.tbg = tbg
        self.K_f = check_hurwitz(K_f, "K_f")
        if self.K_f.size != tbg.n:
            raise ValueError(f"K_f has {self.K_f.size} gains, the TBG has order n = {tbg.n}")
        self.max_cond = float(max_cond)

    @property
    def t_f(self) -> float:
        return self.tbg.t_f

    def gain(self, t: float) -> FloatArray | None:
        """K(t) of (7), or None where the law has switched to regulation."""
        if t >= self.tbg.t_f:
            return None
        d = self.tbg.derivatives(t)
        H = d[: self.tbg.n]
        if np.linalg.cond(H) > self.max_cond:
            return None
        return np.linalg.solve(H.T, d[self.tbg.n])  # K = K_t H^-1  <=>  H^T K^T = K_t^T

    def step(self, t: float, e: FloatArray) -> FloatArray:
        K = self.gain(t)
        return e @ K if K is not None else -(e @ self.K_f)

    def reset(self) -> None:
        """Lemma 3.1's law has no state."""
