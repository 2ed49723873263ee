"""One coupled plant for any fixed-base serial chain from a URDF, each joint behind its own emulated servo.

Rigid bodies: the URDF's links by pinocchio (Featherstone's Articulated Body Algorithm, `pin.aba`), the
equations of motion (26) of the paper with each joint's motor written out:

    (B(q) + diag(J_m)) q'' + C(q, q') q' + g(q) = tau_m - tau_f(q'),

J_m,k = rotor_inertia_k * gear_ratio_k^2 the reflected rotor of joint k (pinocchio's armature; the rotors'
gyroscopic coupling, of order J_rotor N, is neglected as in sim_backend.coupled), tau_m,k = k_t (d_k V_k -
k_e q_k') / R with the bridge driven at duty d_k (0 when open), tau_f,k the gear friction of joint k: its
Coulomb-Stribeck level smoothed by tanh(q_k' / smoothing_velocity) plus viscous, as in sim_backend.coupled
(exact sticking is the single joint's; a chain of sticking joints is a complementarity problem). Each joint
has its own `PhysicsParams` (motor, friction, thermal node, step: the first joint's step is the grid's).

Integration: fixed-step classical RK4 on (q, q') with the duties held per grid step, on the grid protocol of
sim_backend.grid_plant, shared with sim_backend.coupled (a duty written between grid points acts from
that instant; a request between grid points reports a partial step without committing it): whichever
servo's packet brings the plant to the clock's now, every joint advances together, each joint's duty asked
of its own servo's firmware once per grid step. The two-link closed form of sim_backend.coupled is this
plant's test oracle on arm2.

`ChainParams.mass_scale` scales each moving link's mass and inertia (same geometry and centre of mass: a
denser or lighter part), so that a run can put the true plant off the controller's URDF (the robustness
check of Theorem 3.3). The encoder and velocity quantization, the control table and the servo ID are each
servo's own (sim_backend.servo).

Backlash: a joint whose play (`ChainParams.backlash`, else its `friction.backlash`) is > 0 is two bodies, as
the single joint: the gear side its reflected rotor J_m (moved out of the link's mass matrix), driven by the
motor and the gear friction, the link side the URDF body, driven across the play by the contact torque
(sim_backend.chain_backlash). Its Present Position and Velocity are the link's; its current and back-EMF
follow the gear side's speed. With no play anywhere the plant is the rigid one above, on its own code path.

`ChainParams.rest_until_armed`: each joint rests in its power-up pose, held still (a real arm sits on its
stand, or in the user's hand, when it is switched on), until its own bridge first drives (its servo took
torque: duty not None); from then on gravity and its motor alone. While some joints are held and others
free, the free ones move by the reduced equations B_ff q_f'' = tau_f - (C q' + g)_f (ABA on pinocchio's
reduced model, the held joints locked: q' = q'' = 0). Without it a pose that is not an equilibrium falls at
once with every bridge open: the emulator has no table and no contacts, so an OMX switched on in its home
pose swung through its base to hang near q_2 = pi before a client had armed it (issue 27); and while a
client arms its servos one at a time, the joints not yet armed fell freely.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sim_backend.chain_backlash import BacklashRun, contact_substeps
from sim_backend.grid_plant import GridPlant, PlantJoint
from sim_backend.physics import PhysicsParams, PhysicsState, new_state
from sim_backend.stepper import Coefficients

__all__ = ["ChainParams", "ChainPlant", "load_chain_model"]

_MAX_STEP_STIFFNESS = 1.4  # as sim_backend.plant: half RK4's real-axis stability limit


@dataclass(frozen=True)
class ChainParams:
    """`[emulator.chain]`: the TRUE arm. urdf: an absolute path (hil.config.chain resolves names and relative
    paths); gravity [m/s^2] along the URDF world's -z; mass_scale: one factor per moving joint's child link
    (mass and rotational inertia; () = all 1); theta0: each joint's angle at power-up [rad] (() = the
    `[emulator] theta0` for every joint); mount: each servo's angle at the URDF's q = 0 [rad] (() = 0; a
    real OMX reads 2048 ticks = pi there): the servo reports q + mount; rest_until_armed: each joint is
    held in its power-up pose until its own servo first drives (module docstring); backlash: each joint's
    gear play [rad] (() = each joint's `friction.backlash`; 0 = rigid), the two-inertia joint of
    sim_backend.chain_backlash."""

    urdf: str
    gravity: float = field(default=9.80665, metadata={"lo": 0.0, "unit": "m/s^2"})
    mass_scale: tuple[float, ...] = ()
    theta0: tuple[float, ...] = ()
    mount: tuple[float, ...] = ()
    rest_until_armed: bool = False
    backlash: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if any(not (math.isfinite(b) and b >= 0.0) for b in self.backlash):
            raise ValueError(f"backlash: give each joint's play >= 0 [rad], got {list(self.backlash)}")
        if any(not (math.isfinite(s) and s > 0.0) for s in self.mass_scale):
            raise ValueError(f"mass_scale: give factors > 0, got {list(self.mass_scale)}")


def load_chain_model(p: ChainParams) -> Any:
    """The pinocchio model of `p.urdf` with gravity and `mass_scale` applied (armature still 0)."""
    import pinocchio as pin

    path = Path(p.urdf)
    if not path.is_file():
        raise ValueError(f"urdf: no such file {path}")
    model = pin.buildModelFromUrdf(str(path))
    if model.nq != model.nv or model.nq == 0:
        raise ValueError(f"urdf: {path.name} has nq = {model.nq}, nv = {model.nv}: single-DoF joints only")
    model.gravity.linear = np.array([0.0, 0.0, -float(p.gravity)])
    if p.backlash and len(p.backlash) != model.nq:
        raise ValueError(f"backlash: give {model.nq} plays [rad], one per joint of {path.name}")
    if p.mass_scale:
        if len(p.mass_scale) != model.nq:
            raise ValueError(f"mass_scale: give {model.nq} factors, one per joint of {path.name}")
        for k, s in enumerate(p.mass_scale, start=1):
            inertia = model.inertias[k]
            model.inertias[k] = pin.Inertia(s * inertia.mass, inertia.lever, s * inertia.inertia)
    return model


class ChainPlant(GridPlant, BacklashRun):
    """The N-joint plant (module docstring); `joint(k)` is servo k's physics (the ServoPhysics API)."""

    def __init__(
        self, chain: ChainParams, params: Sequence[PhysicsParams], t0: float = 0.0, theta0: float = 0.0
    ) -> None:
        import pinocchio as pin

        self._pin = pin
        self.chain = chain
        self.model = load_chain_model(chain)
        n = self.n = int(self.model.nq)
        if len(params) != n:
            raise ValueError(
                f"ids: {Path(chain.urdf).name} has {n} joints: give {n} servo IDs, one per joint"
            )
        for p in params:
            if not p.friction.coulomb_viscous_only:
                raise ValueError(
                    "plant: a URDF chain's friction is Coulomb-viscous (coulomb, stiction, viscous); set the "
                    "load_*, quadratic_* terms to 0 and stribeck_exponent to 2"
                )
        self.params = tuple(params)
        play = self._play = self._plays(chain, params)
        self.play_joints = [j for j in range(n) if play[j] > 0.0]
        # a joint with play carries its rotor on its gear side, not in the link's mass matrix
        jm = [0.0 if b > 0.0 else p.motor.reflected_inertia for p, b in zip(params, play, strict=True)]
        self.model.armature = np.array(jm, dtype=float)
        self.data = self.model.createData()
        self._setup_coefficients()
        self.substeps = contact_substeps(self.model, [b > 0.0 for b in play], self._coef, self._h)
        self._mount = np.array(chain.mount if chain.mount else [0.0] * n, dtype=float)
        theta = np.array(chain.theta0 if chain.theta0 else [theta0] * n, dtype=float)
        if theta.shape != (n,) or self._mount.shape != (n,):
            raise ValueError(f"theta0: give {n} angles (and mount {n}), one per joint")
        q0 = theta - self._mount
        self._init_grid(n, self._h, self._decay)
        self.joints = tuple(ChainJoint(self, k) for k in range(n))
        temps = np.array([p.ambient_temperature for p in params])
        self.held = [bool(chain.rest_until_armed)] * n  # joint j still on its rest (until it drives)
        self._reduced_models: dict[tuple[int, ...], tuple[Any, Any]] = {}
        x0 = (q0, np.zeros(n), temps)
        self._anchor(float(t0), (*x0, q0.copy(), np.zeros(n)) if self.play_joints else x0)

    @staticmethod
    def _plays(chain: ChainParams, params: Sequence[PhysicsParams]) -> list[float]:
        """Each joint's gear play: `chain.backlash`, else its friction's; a play needs a rotor to act on."""
        if chain.backlash and len(chain.backlash) != len(params):
            raise ValueError(f"backlash: give {len(params)} plays, one per joint [rad]")
        play = list(chain.backlash) if chain.backlash else [p.friction.backlash for p in params]
        for k, (p, b) in enumerate(zip(params, play, strict=True)):
            if b > 0.0 and p.motor.reflected_inertia <= 0.0:
                raise ValueError(
                    f"backlash: joint {k + 1} has play {b} rad but no rotor on its gear side: give "
                    "motor.rotor_inertia > 0, or a play of 0"
                )
        return [float(b) for b in play]

    def _setup_coefficients(self) -> None:
        cs = self._coef = [Coefficients(p) for p in self.params]
        for c, b in zip(cs, self._play, strict=True):
            c.hb = 0.5 * b  # the play of ChainParams.backlash where given (contact_torque's half gap)

        def arr(name: str) -> np.ndarray:
            return np.array([getattr(c, name) for c in cs], dtype=float)

        self._kt, self._ke, self._inv_r, self._r = arr("kt"), arr("ke"), arr("inv_r"), arr("r")
        self._kb, self._visc, self._fc, self._fs = arr("kb"), arr("visc"), arr("fc"), arr("fs_extra")
        self._inv_eps, self._inv_vs = arr("inv_eps"), arr("inv_vs")
        self._v = np.array([p.motor.supply_voltage for p in self.params])
        p0 = self.params[0]
        self._h = p0.step
        self._tau_th = np.array([p.thermal_time_constant for p in self.params])
        self._decay = np.exp(-self._h / self._tau_th)
        self._t_amb = np.array([p.ambient_temperature for p in self.params])
        self._r_th = np.array([p.thermal_resistance for p in self.params])
        floor = max(min(p.motor.reflected_inertia for p in self.params), 1e-12)  # the gear sides
        peak = np.array([p.friction.peak / p.friction.smoothing_velocity for p in self.params])
        slope = self._kb + self._visc + peak
        if self._h * float(slope.max()) / floor > _MAX_STEP_STIFFNESS:
            raise ValueError(
                "plant: step * friction slope / rotor inertia is too stiff for RK4: raise "
                "motor.rotor_inertia or friction.smoothing_velocity, or lower step"
            )

    # -- the dynamics behind the grid protocol (sim_backend.grid_plant) ---------------------------------
    def joint_params(self, k: int) -> PhysicsParams:
        return self.params[k]

    def _split_decay(self, dt: float) -> np.ndarray:
        return np.exp(-dt / self._tau_th)

    def _run(self, x: tuple, n: int, h: float, decay: np.ndarray, d: list[float | None]) -> tuple:
        """n RK4 steps of (q, q') with the duties d held, each with the exact thermal update (with play on
        some joint: sim_backend.chain_backlash).

        The per-joint arithmetic is on Python floats (a 4-vector costs numpy ~1 us per operation, more
        than the arithmetic): only pinocchio's ABA sees arrays."""
        if self.play_joints:
            return self._run_backlash(x, n, h, decay, d)
        rng = range(self.n)
        q, w, temp = x[0].tolist(), x[1].tolist(), x[2].tolist()
        drv = [dj is not None for dj in d]
        held = self.held = [h and not dr for h, dr in zip(self.held, drv, strict=True)]  # a duty frees it
        if all(held):  # still on its stand: no motion, every winding cold (bridges open)
            dec = decay.tolist()
            for _ in range(n):
                temp = [temp[j] * dec[j] + (1.0 - dec[j]) * self._t_amb[j] for j in rng]
            return x[0], np.zeros(self.n), np.array(temp)
        (u, b, ke, inv_r, dv), (fc, fs, inv_eps, inv_vs) = self._drive_terms(d, drv)
        stribeck = any(fs)
        aba, model, data, array = self._pin.aba, self.model, self.data, np.array
        tanh, exp = math.tanh, math.exp
        # thermal: temp' = temp decay + (1 - decay) (T_amb + R_th R i^2), i from the step's start speed
        dec = decay.tolist()
        c0 = [(1.0 - dec[j]) * self._t_amb[j] for j in rng]
        c1 = [(1.0 - dec[j]) * self._r_th[j] * self._r[j] for j in rng]

        def acc(q: list[float], w: list[float]) -> list[float]:
            if stribeck:
                tau = [
                    u[j]
                    - b[j] * w[j]
                    - (fc[j] + fs[j] * exp(-((w[j] * inv_vs[j]) ** 2))) * tanh(w[j] * inv_eps[j])
                    for j in rng
                ]
            else:
                tau = [u[j] - b[j] * w[j] - fc[j] * tanh(w[j] * inv_eps[j]) for j in rng]
            if free is None:
                return aba(model, data, array(q), array(w), array(tau)).tolist()
            a = [0.0] * self.n  # the held joints: q' = q'' = 0
            af = aba(red, red_data, array([q[j] for j in free]), array([w[j] for j in free]),
                     array([tau[j] for j in free]))  # fmt: skip
            for j, aj in zip(free, af.tolist(), strict=True):
                a[j] = aj
            return a

        free = None if not any(held) else [j for j in rng if not held[j]]
        red, red_data = (None, None) if free is None else self._reduced(free, q)
        hh, h6 = 0.5 * h, h / 6.0
        for _ in range(n):
            a1 = acc(q, w)
            w2 = [w[j] + hh * a1[j] for j in rng]
            a2 = acc([q[j] + hh * w[j] for j in rng], w2)
            w3 = [w[j] + hh * a2[j] for j in rng]
            a3 = acc([q[j] + hh * w2[j] for j in rng], w3)
            w4 = [w[j] + h * a3[j] for j in rng]
            a4 = acc([q[j] + h * w3[j] for j in rng], w4)
            for j in rng:
                if drv[j]:
                    i = (dv[j] - ke[j] * w[j]) * inv_r[j]
                    temp[j] = temp[j] * dec[j] + c0[j] + c1[j] * i * i
                else:
                    temp[j] = temp[j] * dec[j] + c0[j]
            q = [q[j] + h6 * (w[j] + 2.0 * w2[j] + 2.0 * w3[j] + w4[j]) for j in rng]
            w = [w[j] + h6 * (a1[j] + 2.0 * a2[j] + 2.0 * a3[j] + a4[j]) for j in rng]
        return np.array(q), np.array(w), np.array(temp)

    def _reduced(self, free: list[int], q: list[float]) -> tuple[Any, Any]:
        """The chain with every joint but `free` locked at its angle in `q` (pinocchio's reduced model, so
        that ABA gives B_ff q_f'' = tau_f - (C q' + g)_f exactly), cached until the held set changes."""
        key = tuple(free)
        if key not in self._reduced_models:
            pin = self._pin
            locked = [j + 1 for j in range(self.n) if j not in free]  # pinocchio's joint 0 is the universe
            red = pin.buildReducedModel(self.model, locked, np.array(q))
            red.armature = self.model.armature[free]
            red.gravity = self.model.gravity
            self._reduced_models = {key: (red, red.createData())}  # only the current held set is kept
        return self._reduced_models[key]

    # -- state ------------------------------------------------------------------------------------------
    def _joint_state(self, j: int, t: float, x: tuple, d: list[float | None]) -> PhysicsState:
        q, w, temp = x[:3]
        dj, om = d[j], float(w[j])
        motor = float(x[4][j]) if self._play[j] > 0.0 else om  # the back-EMF follows the motor side
        i = 0.0 if dj is None else (dj * self._v[j] - self._ke[j] * motor) * self._inv_r[j]
        return new_state(
            t,
            float(q[j] + self._mount[j]),
            om,
            float(i),
            float(self._kt[j] * i),
            float(self._v[j]),
            float(temp[j]),
            motor,  # the current loop's back-EMF (sim_backend.current_mode) follows the gear side too
        )

    def positions(self) -> tuple[np.ndarray, np.ndarray]:
        """(q, q') of every joint in URDF coordinates at the last time advanced to (copies)."""
        return self._x_last[0].copy(), self._x_last[1].copy()

    def gears(self) -> tuple[np.ndarray, np.ndarray]:
        """(gear angle, gear speed) of every joint in URDF coordinates at the last time advanced to: the
        gear side of a joint with play, the link itself (q, q') of a rigid one (copies)."""
        if not self.play_joints:
            return self.positions()
        return self._x_last[3].copy(), self._x_last[4].copy()

    def set_state(self, j: int, theta: float, omega: float) -> None:
        """Joint j's link at (theta, omega), its gear with it (the play centred): ServoPhysics.set_state."""
        x = [a.copy() for a in self._x_last]
        x[0][j], x[1][j] = float(theta) - self._mount[j], float(omega)
        if self.play_joints:
            x[3][j], x[4][j] = x[0][j], x[1][j]
        self._reduced_models = {}  # a held joint may have moved
        self._anchor(self._t_last, tuple(x))

    def set_supply_voltage(self, j: int, v: float) -> None:
        if not (math.isfinite(v) and v >= 0.0):
            raise ValueError(f"supply voltage {v!r}: use a finite value >= 0")
        self._v = self._v.copy()
        self._v[j] = float(v)
        self._anchor(self._t_last, self._x_last)


class ChainJoint(PlantJoint):
    """Joint k of a ChainPlant: the PlantJoint with its gear side's angle (servo frame, mount added)."""

    @property
    def gear_angle(self) -> float:
        plant: ChainPlant = self.plant  # type: ignore[assignment]
        return float(plant.gears()[0][self.k] + plant._mount[self.k])
