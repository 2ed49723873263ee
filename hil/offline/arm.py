"""The closed loop of the paper's Sec. IV.A.2 (Fig. 2), integrated offline.

Plant (26): B(q) q'' + C(q, q') q' + g(q) = u, by ABA on the URDF model. Controller (27):
u = B(q) v + C(q, q') q' + g(q), the same model, so that q'' = v and the arm splits into n decoupled
double integrators; v stacks n copies of law (10) (Theorem 3.2), v_j = K_t(t) e_ij - K_f (e_j - H(t) e_ij)
with e_j = [q_j - q_j^d, q_j'] and e_ij = [q_j(t_i) - q_j^d, 0], one TBG (Prop. 3.4 or 3.5) shared by all
joints. The law acts on the batch e of shape (n, 2) (hil.laws.control's (..., n) convention).

Integration: scipy's adaptive RK45 (the paper used Matlab's ode45) with output every `dt_out`, split at
t_i and t_f, where the law's reference switches (the TBG is only finitely smooth there).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

from hil import laws
from hil.config.arm import ArmConfig, check_against_model
from hil.errors import ConfigError, UserError
from hil.laws.control import Law
from hil.laws.tbg import TBG
from hil.models.rigid_body import RigidBodyModel

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ArmRun:
    """A simulated run on the output grid t (T,): joint trajectories (T, n), the auxiliary control v and
    the torque u of (27) recomputed at each output time, and the per-joint figures of `summary`."""

    t: FloatArray
    q: FloatArray
    qd: FloatArray
    v: FloatArray
    u: FloatArray
    q_d: FloatArray
    g_d: FloatArray  # g(q_d): the torque that holds the arm at the target
    t_f: float
    eps: float
    joint_names: tuple[str, ...]
    n_rhs: int  # right-hand-side evaluations of the integrator

    @property
    def e(self) -> FloatArray:
        return self.q - self.q_d

    def index_at(self, t: float) -> int:
        return int(np.argmin(np.abs(self.t - t)))

    def settling_time(self) -> FloatArray:
        """Per joint: the first output time from which |q_j - q_j^d| < eps to the end (NaN: never)."""
        bad = np.abs(self.e) >= self.eps  # (T, n)
        out = np.full(bad.shape[1], np.nan)
        for j in range(bad.shape[1]):
            idx = np.flatnonzero(bad[:, j])
            if idx.size == 0:
                out[j] = self.t[0]
            elif idx[-1] + 1 < self.t.size:
                out[j] = self.t[idx[-1] + 1]
        return out


def build_tbg(cfg: ArmConfig) -> TBG:
    """The [tbg] table's TBG for one joint's chain (n = 2) from t_i to t_f."""
    return cfg.tbg.build(2, cfg.spec.tau_s, cfg.spec.t_i, cfg.where)


def build_law(cfg: ArmConfig, q_i: FloatArray, q_d: FloatArray) -> Law:
    """The registered law of [controller] (Theorem 3.2's "linear" by default) for the batch of n joints,
    built by its registry entry for e_i = [q_i - q_d, 0] (arm at rest), one chain of order 2 per joint."""
    entry = laws.get(cfg.law, cfg.where, use="arm")
    params = cfg.law_params.get(entry.name) or laws.default_params(entry)
    e_i = np.stack([q_i - q_d, np.zeros_like(q_i)], axis=1)
    try:
        return entry.build(params, laws.LawContext(2, build_tbg(cfg), e_i))
    except ValueError as exc:
        raise ConfigError(cfg.where, "controller.law", cfg.law, str(exc)) from None


def simulate_arm(cfg: ArmConfig, model: RigidBodyModel | None = None) -> ArmRun:
    """Integrate the closed loop (26)-(27) from rest at q_i over [0, t_end]."""
    model = model if model is not None else RigidBodyModel(cfg.urdf_path, gravity=cfg.spec.gravity)
    check_against_model(cfg, model)
    s, n = cfg.spec, model.n
    q_i, q_d = np.array(s.q_i), np.array(s.q_d)
    law = build_law(cfg, q_i, q_d)
    calls = 0

    def control(t: float, q: FloatArray, qd: FloatArray) -> tuple[FloatArray, FloatArray]:
        v = law.step(t, np.stack([q - q_d, qd], axis=1))
        return v, model.computed_torque(q, qd, v)

    def rhs(t: float, x: FloatArray) -> FloatArray:
        nonlocal calls
        calls += 1
        q, qd = x[:n], x[n:]
        _, u = control(t, q, qd)
        return np.concatenate([qd, model.forward_dynamics(q, qd, u)])

    t_out = np.round(np.arange(0.0, s.t_end + 0.5 * s.dt_out, s.dt_out) / s.dt_out) * s.dt_out
    t_out[-1] = min(t_out[-1], s.t_end)
    breaks = sorted({0.0, s.t_i, s.t_f, s.t_end})
    x = np.concatenate([q_i, np.zeros(n)])
    ts, xs = [np.array([0.0])], [x[None, :]]
    for a, b in itertools.pairwise(breaks):
        inside = t_out[(t_out > a) & (t_out < b)]
        sol = solve_ivp(rhs, (a, b), x, method="RK45", t_eval=[*inside, b], rtol=s.rtol, atol=s.atol)
        if not sol.success:
            raise UserError(f"{cfg.where}: the integration failed on [{a}, {b}] s ({sol.message})")
        x = sol.y[:, -1]
        ts.append(sol.t)  # the grid's points inside, then b (t_i, t_f, t_end: on the grid or extra)
        xs.append(sol.y.T)
    t, X = np.concatenate(ts), np.concatenate(xs)
    q, qd = X[:, :n], X[:, n:]
    vu = [control(float(tk), q[k], qd[k]) for k, tk in enumerate(t)]
    return ArmRun(
        t=t,
        q=q,
        qd=qd,
        v=np.array([a for a, _ in vu]),
        u=np.array([b for _, b in vu]),
        q_d=q_d,
        g_d=model.g(q_d),
        t_f=s.t_f,
        eps=s.eps,
        joint_names=model.joints.names,
        n_rhs=calls,
    )


def summary(run: ArmRun) -> dict:
    """Per joint: error and velocity at t_f, settling time (|e_j| < eps to the end), max |u_j|, u_j at
    the end beside g_j(q_d); and the worst of each over the joints."""
    k_f, st = run.index_at(run.t_f), run.settling_time()
    joints = []
    for j, name in enumerate(run.joint_names):
        joints.append(
            {
                "joint": name,
                "error_at_tf": float(run.e[k_f, j]),
                "velocity_at_tf": float(run.qd[k_f, j]),
                "settling_time": None if np.isnan(st[j]) else round(float(st[j]), 9),
                "max_abs_u": float(np.abs(run.u[:, j]).max()),
                "u_end": float(run.u[-1, j]),
                "g_qd": float(run.g_d[j]),
            }
        )
    return {
        "t_f": run.t_f,
        "t_end": float(run.t[-1]),
        "eps": run.eps,
        "max_abs_error_at_tf": float(np.abs(run.e[k_f]).max()),
        "max_abs_velocity_at_tf": float(np.abs(run.qd[k_f]).max()),
        "max_abs_u_end_minus_g_qd": float(np.abs(run.u[-1] - run.g_d).max()),
        "rhs_evaluations": run.n_rhs,
        "joints": joints,
    }
